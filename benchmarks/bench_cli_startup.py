"""Start-up of the ``pygen`` command: wall time against ``python -c pass`` in the same run.

Run as ``python benchmarks/bench_cli_startup.py [--repeat N]`` (prints; not a test: the
suite never asserts wall-clock time). Each command runs ``--repeat`` times in a fresh
interpreter (``python -m pygen.cli ...``, the ``pygen`` script's entry point) and the
median is printed with its ratio to the median of ``python -c pass``, measured
interleaved with them so that machine load moves both alike. ``--version`` and
``--help`` import no numerical module (``pygen.cli.main`` loads only the sub-command
asked for), so they should stay within a few times bare Python; ``design`` and
``build --target host`` pay for numpy, scipy, slycot and python-control and do the work.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _seconds(cmd: list[str], env: dict[str, str]) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT, env=env)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="runs per command (median; default 5)")
    args = parser.parse_args()
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    pygen = [sys.executable, "-m", "pygen.cli"]
    with tempfile.TemporaryDirectory(prefix="pygen-bench-startup-") as tmp:
        cases = {
            "pygen --version": [*pygen, "--version"],
            "pygen --help": [*pygen, "--help"],
            "pygen design": [*pygen, "design"],
            "pygen build --target host": [*pygen, "build", "--target", "host", "--out", str(Path(tmp) / "build")],
        }
        baseline: list[float] = []
        times: dict[str, list[float]] = {name: [] for name in cases}
        for _ in range(args.repeat):
            for name, cmd in cases.items():
                baseline.append(_seconds([sys.executable, "-c", "pass"], env))
                times[name].append(_seconds(cmd, env))
    base = statistics.median(baseline)
    print(f"python -c pass                {base * 1e3:9.1f} ms  (median of {len(baseline)}, interleaved)")
    print(f"{'command':<29} {'median':>9}     {'x python -c pass':>16}")
    for name, values in times.items():
        med = statistics.median(values)
        print(f"{name:<29} {med * 1e3:9.1f} ms  {med / base:16.1f}")


if __name__ == "__main__":
    main()
