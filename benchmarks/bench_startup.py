"""Start-up of the ``pygen`` command: wall and CPU time against ``python -c pass`` in the same run.

Run as ``python benchmarks/bench_startup.py [--repeat N]`` (prints; not a test: the suite never
asserts wall-clock time). Each command runs ``--repeat`` times in a fresh interpreter
(``python -m pygen.cli ...``, the ``pygen`` script's entry point), interleaved with
``python -c pass`` so that machine load moves both alike. Printed per command: the median wall
time, its difference from and ratio to the median of ``python -c pass``, the median CPU time
(user + system of the child; less sensitive to a shared machine than wall time), and the
target the command is held to (``pygen --version``/``--help`` 0.5 s, ``pygen design`` 2 s,
``pygen build --target host`` 3 s, on an idle machine). The load average before and after is
printed too: on a loaded machine the wall times are upper bounds. ``--version`` and
``--help`` import no numerical module (``pygen.cli.main`` loads only the sub-command asked
for); ``design`` and ``build --target host`` import numpy, scipy and slycot (not
python-control, scipy.signal or matplotlib: ``pygen.design.sampling``) and do the work.
Last, where ``pygen design``'s time goes: the import of its command module, and each design
stage (``run_design(log=...)``), measured in one fresh interpreter.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The wall time each command is held to on an idle machine [s].
TARGETS = {"pygen --version": 0.5, "pygen --help": 0.5, "pygen design": 2.0, "pygen build --target host": 3.0}


# Times the import of pygen design's module, then each stage of the default design (a stage ends
# when the next starts), then the summary; prints them as one JSON object.
_STAGES = """
import json, time
t0 = time.perf_counter()
import pygen.cli.design
from pygen.core.config import load_config
from pygen.design.pipeline import run_design
from pygen.design.summary import format_summary
marks = [("import pygen.cli.design", t0), ("load_config", time.perf_counter())]
cfg = load_config()
marks.append(("the design", time.perf_counter()))
try:
    d = run_design(cfg, log=lambda stage: marks.append((stage, time.perf_counter())))
    del marks[2]  # its stages stand for it
except TypeError:  # a pygen from before run_design's log: the design as one stage
    d = run_design(cfg)
marks.append(("summary", time.perf_counter()))
format_summary(d)
marks.append(("end", time.perf_counter()))
print(json.dumps({name: marks[i + 1][1] - t for i, (name, t) in enumerate(marks[:-1])}))
"""


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(cmd: list[str], env: dict[str, str]) -> tuple[float, float, str]:
    """Wall seconds, CPU seconds of the child, its stdout."""
    cpu = _children_cpu()
    start = time.perf_counter()
    r = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=env["PYTHONPATH"], env=env)
    return time.perf_counter() - start, _children_cpu() - cpu, r.stdout


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="runs per command (median; default 5)")
    parser.add_argument("--root", type=Path, default=ROOT,
                        help="the checkout whose pygen is timed (default: this one; e.g. an older commit's "
                             "git archive, to compare)")
    args = parser.parse_args()
    env = dict(os.environ, PYTHONPATH=str(args.root), OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    pygen = [sys.executable, "-m", "pygen.cli"]
    load_before = _load()
    with tempfile.TemporaryDirectory(prefix="pygen-bench-startup-") as tmp:
        cases = {
            "pygen --version": [*pygen, "--version"],
            "pygen --help": [*pygen, "--help"],
            "pygen design": [*pygen, "design"],
            "pygen build --target host": [*pygen, "build", "--target", "host", "--out", str(Path(tmp) / "build")],
        }
        base_wall: list[float] = []
        base_cpu: list[float] = []
        wall: dict[str, list[float]] = {name: [] for name in cases}
        cpu: dict[str, list[float]] = {name: [] for name in cases}
        for _ in range(args.repeat):
            for name, cmd in cases.items():
                w, c, _ = _run([sys.executable, "-c", "pass"], env)
                base_wall.append(w)
                base_cpu.append(c)
                w, c, _ = _run(cmd, env)
                wall[name].append(w)
                cpu[name].append(c)
        stages = json.loads(_run([sys.executable, "-c", _STAGES], env)[2])
    base, base_c = statistics.median(base_wall), statistics.median(base_cpu)
    print(f"pygen of {args.root}; load average before {load_before}, after {_load()} (1, 5, 15 min; "
          f"{os.cpu_count()} cores)")
    print(f"{'command':<27} {'wall':>9} {'- python':>9} {'x python':>8} {'cpu':>9}  {'target':>6}")
    print(f"{'python -c pass':<27} {base * 1e3:6.0f} ms {'':>9} {'':>8} {base_c * 1e3:6.0f} ms"
          f"  (median of {len(base_wall)}, interleaved)")
    for name, values in wall.items():
        med, med_c = statistics.median(values), statistics.median(cpu[name])
        verdict = "met" if med <= TARGETS[name] else "MISSED"
        print(f"{name:<27} {med * 1e3:6.0f} ms {(med - base) * 1e3:6.0f} ms {med / base:7.1f}x {med_c * 1e3:6.0f} ms"
              f"  {TARGETS[name]:4.1f} s {verdict}")
    print("pygen design, in one interpreter: " + ", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in stages.items()))


if __name__ == "__main__":
    main()
