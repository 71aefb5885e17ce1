"""One way to build and run a libFuzzer harness from ``tests/fuzz`` against generated C.

Every fuzz test compiles its harness with clang's sanitizers, runs a fixed seed with a
bounded time, fails on any sanitizer report, and reads the counts the harness prints
after a marker (``pygen-fuzz vectors N resets M``, ...).
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

FUZZ_DIR = Path(__file__).parent / "fuzz"
SANITIZERS = "fuzzer,address,undefined"


def run_harness(work: Path, harness: str, files: dict[str, str], defines: list[str], *, runs: int, marker: str,
                seed: int = 1, sanitizers: str = SANITIZERS, extra_flags: tuple[str, ...] = (),
                libs: tuple[str, ...] = (), counts: int = 2, seeds: tuple[bytes, ...] = (),
                max_time: int = 300) -> list[int]:
    """Write ``files`` (the generated C) into ``work``, build ``harness`` with ``defines`` and
    run ``runs`` inputs (from a corpus of ``seeds``, if given); return the first ``counts`` integers the harness printed after the
    last ``marker``, labels between them (``"<marker>N label M"`` gives ``[N, M]``)."""
    clang = shutil.which("clang")
    if clang is None:
        pytest.fail("clang missing: scripts/setup installs clang and libclang-rt-14-dev for this test")
    for name, text in files.items():
        (work / name).write_text(text)
    shutil.copy(FUZZ_DIR / harness, work / harness)
    exe = work / "fuzz"
    subprocess.run(
        [clang, "-g", "-O1", "-ffp-contract=off", f"-fsanitize={sanitizers}", *extra_flags,
         "-fno-sanitize-recover=all", f"-I{work}", '-DPYGEN_HEADER="hinf.h"', *defines,
         str(work / harness), str(work / "hinf.c"), "-o", str(exe), *libs],
        check=True, capture_output=True,
    )
    corpus = work / "corpus"
    corpus.mkdir()
    for i, seed_input in enumerate(seeds):
        (corpus / f"seed{i}").write_bytes(seed_input)
    r = subprocess.run([str(exe), f"-seed={seed}", f"-runs={runs}", "-max_len=4801", "-len_control=0",
                        f"-max_total_time={max_time}", "-print_final_stats=1", str(corpus)],
                       capture_output=True, text=True, timeout=max_time + 300)
    log = r.stdout + r.stderr
    assert r.returncode == 0, log[-3000:]
    assert "AddressSanitizer" not in log and "runtime error" not in log, log[-3000:]
    assert marker in log, log[-3000:]
    words = log.split(marker)[-1].split()
    return [int(words[2 * i]) for i in range(counts)]


def float_list(values) -> str:
    """A C initialiser for float32 ``values`` (``1.0f, -2.5f``)."""
    return ", ".join(f"{v!r}f" for v in np.float32(values).tolist())
