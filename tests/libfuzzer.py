"""One way to build and run a libFuzzer harness from ``tests/fuzz`` against generated C.

Every fuzz test compiles its harness with clang's sanitizers, runs a fixed seed with a
bounded time, fails on any sanitizer report, and reads the counts the harness prints
after a marker (``pygen-fuzz vectors N resets M``, ...).

With ``PYGEN_FUZZ_LOGS=DIR`` in the environment each run's libFuzzer log is kept in ``DIR``
(one file per test); ``python tests/libfuzzer.py DIR`` then prints, per log, the input at
which edge coverage (``cov``) and features (``ft``) last grew: how the run counts of the
fuzz tests were chosen.
"""
from __future__ import annotations

import os
import re
import shutil
import sys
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
    if os.environ.get("PYGEN_FUZZ_LOGS"):
        test = os.environ.get("PYTEST_CURRENT_TEST", harness).split(" ")[0]
        name = re.sub(r"[^A-Za-z0-9_.-]+", "_", test)
        Path(os.environ["PYGEN_FUZZ_LOGS"], f"{name}.log").write_text(log)
    assert r.returncode == 0, log[-3000:]
    assert "AddressSanitizer" not in log and "runtime error" not in log, log[-3000:]
    assert marker in log, log[-3000:]
    words = log.split(marker)[-1].split()
    return [int(words[2 * i]) for i in range(counts)]


def seed_inputs(floats: int, magnitudes: tuple[float, ...], *, set_output: bool = False,
                records: int = 400) -> tuple[bytes, ...]:
    """A starting corpus that reaches every branch of a ``tests/fuzz`` harness whose input is a
    lead byte then records of ``floats`` 4-byte entries (the lead byte picks which entries are
    replaced, the first byte of an entry picks the special value):

    - lead byte 0 (no entry replaced): ``records`` records at each of ``magnitudes``, constant
      and with alternating signs, so that a state runs into its limits and back;
    - lead byte 0xFF (every entry replaced): the selector byte runs through 0..255, so every
      special value reaches every entry in every pass;
    - with ``set_output`` (``fuzz_step.c``): lead 0xF0 and records marked 0x5A whose next three
      bytes put the target below, inside, above the limits or at a special value, between
      records of ordinary steps.

    Without it libFuzzer finds the set-output branch only by chance (about one input in 4,000),
    so a short run would leave it out; with it the coverage is complete from the first inputs."""
    records = min(records, 4800 // (4 * floats))  # run_harness's -max_len=4801
    seeds = []
    for m in magnitudes:
        for alternate in (False, True):
            rows = [[m * (-1.0) ** ((k + j) * alternate) for j in range(floats)] for k in range(records)]
            seeds.append(b"\x00" + np.float32(rows).tobytes())
    special = bytearray([0xFF])
    for k in range(records):
        for j in range(floats):
            special += bytes([(k + 3 * j) % 256, k % 7, 0, 0x3F])
    seeds.append(bytes(special))
    if set_output:
        out = bytearray([0xF0])
        for k in range(records):
            if k % 4 == 0:
                b = (0, 64, 127, 190, 254, 255)[(k // 4) % 6]
                out += bytes([0x5A, b, (b + 64) % 256, 255 - b, k % 14]) + bytes(4 * floats - 5)
            else:
                out += np.float32([magnitudes[0] * (-1.0) ** j for j in range(floats)]).tobytes()
        seeds.append(bytes(out))
    return tuple(seeds)


def float_list(values) -> str:
    """A C initialiser for float32 ``values`` (``1.0f, -2.5f``)."""
    return ", ".join(f"{v!r}f" for v in np.float32(values).tolist())



def coverage_growth(log: str) -> dict[str, int]:
    """From a libFuzzer log: the inputs run, the final ``cov`` and ``ft``, and the input count
    at which each last grew (libFuzzer prints ``#N NEW cov: C ft: F`` on every new feature)."""
    events = [(int(n), int(c), int(f)) for n, c, f in re.findall(r"^#(\d+)\s+\w+\s+cov: (\d+) ft: (\d+)", log, re.M)]
    if not events:
        return {}
    last_cov = next(n for n, c, _ in events if c == events[-1][1])
    last_ft = next(n for n, _, f in events if f == events[-1][2])
    return {"runs": events[-1][0], "cov": events[-1][1], "ft": events[-1][2], "cov_last_grew": last_cov,
            "ft_last_grew": last_ft}


if __name__ == "__main__":
    print(f"{'log':<90} {'runs':>7} {'cov':>5} {'cov@':>7} {'ft':>6} {'ft@':>7}")
    for path in sorted(Path(sys.argv[1]).glob("*.log")):
        g = coverage_growth(path.read_text())
        if g:
            print(f"{path.stem:<90} {g['runs']:>7} {g['cov']:>5} {g['cov_last_grew']:>7} {g['ft']:>6} {g['ft_last_grew']:>7}")
