"""Wall-clock time of ``pygen design``, as ratios against Python start-up in the same run.

Run as ``python benchmarks/bench_design.py`` (prints; not a test: the suite never
asserts wall-clock time, because a loaded machine makes any bound fail). For
each weights preset and formulation it times the console command (median of
``--repeat`` runs, Python start-up and imports included) and the in-process
:func:`pygen.design.pipeline.run_design`, against the start-up baseline
``python -c "import pygen.cli.design"`` (start-up and every import ``pygen design``
makes, no design; ``pygen --version`` imports none of them) measured the same way in
the same run.
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from pygen.core.config import config_from_dict  # noqa: E402
from pygen.design.pipeline import run_design  # noqa: E402

CASES = [(p, f) for p in ("paper", "authors-code") for f in ("paper", "disturbance")]


def _median_seconds(cmd: list[str], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per measurement (median)")
    args = parser.parse_args()
    startup = _median_seconds([sys.executable, "-c", "import pygen.cli.design"], args.repeat)
    print(f"baseline: import pygen.cli.design  {startup:.2f} s (median of {args.repeat})")
    print(f"{'weights':<13} {'formulation':<12} {'pygen design':>12} {'x start-up':>10} {'run_design':>10}")
    with tempfile.TemporaryDirectory() as tmp:
        for preset, form in CASES:
            cfg = Path(tmp) / f"{preset}-{form}.toml"
            cfg.write_text(f'[weights]\npreset = "{preset}"\n[synthesis]\nformulation = "{form}"\n')
            cli = _median_seconds([sys.executable, "-m", "pygen.cli.main", "design", "--config", str(cfg)], args.repeat)
            start = time.perf_counter()
            run_design(config_from_dict({"weights": {"preset": preset}, "synthesis": {"formulation": form}}))
            inside = time.perf_counter() - start
            print(f"{preset:<13} {form:<12} {cli:>10.2f} s {cli / startup:>10.2f} {inside:>8.2f} s")


if __name__ == "__main__":
    main()
