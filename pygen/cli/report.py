"""``pygen report``: reproduce the paper's figures and tables, LQR comparison, robustness.

Writes PNG figures, ``report.md``, ``report.html`` and ``report.json`` into
``--out`` (default ``report``). Everything goes to a temporary directory beside
``--out`` first and is renamed into place only when the whole report
succeeded (:mod:`pygen.core.output_dir`), so a failed run never leaves a
half-written report, and only files pygen wrote are ever replaced. The Monte Carlo runs on dask.distributed
(a LocalCluster of ``--jobs`` worker processes on 127.0.0.1, or the cluster of ``--scheduler ADDRESS``) and
prints a progress bar when stderr is a terminal; each section's name goes to stderr as it starts, and
again every few seconds while it lasts; the elapsed time is printed at the end. ``--vehicle-mc N``
sets the samples of section 8's quadrotor Monte Carlo (default 10,000, the size issue 13 asks for),
``--mujoco-mc N`` those of section 9's MuJoCo Monte Carlo (default 1,000).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import TextIO

from pygen.analysis.report import FIGURES, build_report, write_report
from pygen.analysis.cluster import connect_scheduler
from pygen.cli.arguments import add_config, add_out, seed, whole, whole_number
from pygen.cli.progress import StageLog
from pygen.core.config import load_config
from pygen.core.errors import ConfigError, shown
from pygen.core.output_dir import prepare_output_dir, write_output_dir

__all__ = ["add_arguments", "run", "ProgressBar", "DEFAULT_MC", "DEFAULT_VEHICLE_MC"]

DEFAULT_MC = 200
#: The quadrotor campaign of section 8 at the size issue 13 asks for (about 70 s on two idle cores).
DEFAULT_VEHICLE_MC = 10_000
#: The MuJoCo campaign of section 9 (issue 23 asks for at least 1,000 samples; about 0.4 s of CPU each).
DEFAULT_MUJOCO_MC = 1_000


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of ``pygen report`` (values are checked in :func:`run`, so bad input is one line and exit 2)."""
    add_config(p)
    add_out(p, "report")
    p.add_argument("--mc", default=str(DEFAULT_MC), metavar="N",
                   help=f"Monte Carlo samples per controller (default: {DEFAULT_MC})")
    p.add_argument("--vehicle-mc", default=str(DEFAULT_VEHICLE_MC), metavar="N",
                   help=f"samples of the quadrotor Monte Carlo (section 8; default: {DEFAULT_VEHICLE_MC})")
    p.add_argument("--mujoco-mc", default=str(DEFAULT_MUJOCO_MC), metavar="N",
                   help=f"samples of the MuJoCo Monte Carlo (section 9; default: {DEFAULT_MUJOCO_MC})")
    p.add_argument("--seed", default="0", metavar="S", help="Monte Carlo seed (default: 0)")
    p.add_argument("--jobs", default=None, metavar="J",
                   help="Monte Carlo worker processes of the local dask cluster (default: the machine's cores; "
                        "not with --scheduler)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the Monte Carlo on the existing dask cluster of this scheduler (e.g. tcp://host:8786; "
                        "not with --jobs)")


# Upper bounds: a Monte Carlo of a million samples per controller takes days, and more worker
# processes than this only thrash.
_MAX_MC = 1_000_000
_MAX_JOBS = 256

#: Per Monte Carlo flag: the controllers each sample flies, and the CPU seconds one flight costs,
#: for the estimate a refusal gives (``python benchmarks/bench_monte_carlo.py N ideal`` and
#: ``... N quadrotor`` print "one sample in-process"; docs/measured.md and docs/mujoco.md quote them).
_SAMPLE_COST = {"--mc": (2, 0.022), "--vehicle-mc": (1, 0.0073), "--mujoco-mc": (1, 0.4)}


def _cpu_time(seconds: float) -> str:
    """``seconds`` of CPU as a person reads a long time (s, min, h or days)."""
    for unit, size in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= 2 * size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.3g} s"


def _samples(flag: str, text: str) -> int:
    """A Monte Carlo size in [1, 1,000,000]; a larger one is refused with what it would cost."""
    n = whole_number(flag, text)
    if not 1 <= n <= _MAX_MC:
        controllers, cpu = _SAMPLE_COST[flag]
        cost = (f"; at {cpu * 1e3:.3g} ms of CPU a flight of {controllers} controller(s) that is about "
                f"{_cpu_time(n * controllers * cpu)} of CPU" if n > _MAX_MC else "")
        raise ConfigError(f"{flag}: must be in [1, {_MAX_MC}], got {shown(n)}{cost}")
    return n


class ProgressBar:
    """``label [#####.....] done/total`` on one stderr line, redrawn in place."""

    def __init__(self, label: str, stream: TextIO = sys.stderr, width: int = 30) -> None:
        self.label, self.stream, self.width = label, stream, width
        self._last = -1

    def __call__(self, done: int, total: int) -> None:
        """Redraw for ``done`` of ``total`` (only when the bar moved, and at the ends)."""
        filled = int(self.width * done / total) if total else self.width
        if filled == self._last and done not in (0, total):
            return
        self._last = filled
        bar = "#" * filled + "." * (self.width - filled)
        self.stream.write(f"\r  {self.label} [{bar}] {done}/{total}")
        if done >= total:
            self.stream.write("\n")
            self._last = -1
        self.stream.flush()


def run(args: argparse.Namespace) -> int:
    """Check the arguments and the output directory, build and write the report, list the files."""
    start = time.perf_counter()
    mc = _samples("--mc", args.mc)
    vehicle_mc = _samples("--vehicle-mc", args.vehicle_mc)
    mujoco_mc = _samples("--mujoco-mc", args.mujoco_mc)
    mc_seed = seed("--seed", args.seed)
    jobs = whole("--jobs", args.jobs, 1, _MAX_JOBS) if args.jobs is not None else min(os.cpu_count() or 1, _MAX_JOBS)
    if args.jobs is not None and args.scheduler is not None:
        raise ConfigError("--jobs and --scheduler exclude each other: --jobs sizes the local cluster, "
                          "the cluster of --scheduler has its own workers; give one of them")
    if args.scheduler is not None:
        connect_scheduler(args.scheduler).close()  # refused now, not after minutes of work
    target = prepare_output_dir(args.out, "report", force=args.force)  # now, not after minutes of work
    cfg = load_config(args.config)
    out = Path(args.out)
    written: list[str] = []

    def fill(tmp: Path) -> None:
        bar = ProgressBar("monte carlo") if sys.stderr.isatty() else None  # no bar in logs and pipes
        report = build_report(cfg, tmp, mc=mc, seed=mc_seed, jobs=jobs, log=log, progress=bar, scheduler=args.scheduler,
                              vehicle_mc=vehicle_mc, mujoco_mc=mujoco_mc)
        written.extend(report.figures)
        written.extend(write_report(report, tmp))

    with StageLog("report") as log:  # each section as it starts, and again every 5 s while it lasts
        write_output_dir(target, fill)
    missing = [f for f in FIGURES if f not in written]
    print(f"pygen report: wrote {len(written)} files to {out}")
    for name in written:
        print(f"  {out / name}")
    if missing:
        print(f"  (not drawn: {', '.join(missing)})")
    print(f"  elapsed     {time.perf_counter() - start:.1f} s")
    return 0
