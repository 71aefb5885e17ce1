"""``pygen bench``: the realisation table, measured on the emulated targets.

Parses the sample times, targets and ``--keep``/``--qemu``, runs
:func:`pygen.analysis.bench.measure` per sample time and prints
:func:`pygen.analysis.bench.format_table` (or ``--json``). What each column
means: :mod:`pygen.analysis.bench`. A sample time whose paper scenario has more than
:data:`pygen.analysis.bench.MAX_STEPS` steps is refused before any work; the stages of the
run (minutes) are printed on stderr as they start, and again every few seconds.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from host_sim.scenarios import get_scenario, scenario_steps
from pygen.analysis.bench import DEFAULT_DTS, MAX_QEMU_STEPS, MAX_STEPS, format_table, measure
from pygen.cli.arguments import add_json, add_work_dir, bounded_steps, choice, seconds
from pygen.cli.progress import StageLog
from pygen.core.errors import ConfigError, shown
from pygen.core.output_dir import prepare_output_dir, write_output_dir
from pygen.core.targets import FIRMWARE_TARGETS

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of ``pygen bench``."""
    p.add_argument("--dt", metavar="SECONDS", action="append", default=None,
                   help="controller period; repeat for several (default: 0.01 and 0.001)")
    p.add_argument("--target", action="append", default=None,
                   help=f"one of {', '.join(FIRMWARE_TARGETS)}; repeat for several (default: all)")
    add_json(p)
    add_work_dir(p, "--keep", "keep the objects and PIL images in DIR (as pygen build --out keeps its output)")
    p.add_argument("--qemu", metavar="STEPS", type=int, default=0,
                   help="also count the default's instructions under QEMU on STEPS steps and compare")


def run(args: argparse.Namespace) -> int:
    """Check the arguments, measure every sample time, print the tables."""
    dts = [seconds("--dt", text) for text in args.dt] if args.dt else list(DEFAULT_DTS)
    paper = get_scenario("paper")  # the scenario whose inputs every realisation is fed
    for dt in dts:
        bounded_steps("--dt", dt, paper.name, paper.duration, scenario_steps(paper, dt), MAX_STEPS, "pygen bench")
    targets = tuple(choice(t, FIRMWARE_TARGETS, "target", flag="--target") for t in args.target or FIRMWARE_TARGETS)
    start = time.perf_counter()
    if not 0 <= args.qemu <= MAX_QEMU_STEPS:
        raise ConfigError(f"--qemu: expected a number of steps in [0, {MAX_QEMU_STEPS}], got {shown(args.qemu)}")
    # --keep follows pygen build --out: checked before any work, only pygen's own files replaced
    keep = prepare_output_dir(args.keep, "bench", force=args.force) if args.keep is not None else None
    results: list = []

    def measure_all(directory: Path | None) -> None:
        results.extend(measure(dt, targets, directory, qemu_steps=args.qemu, log=log) for dt in dts)

    with StageLog("bench") as log:
        if keep is not None:
            write_output_dir(keep, measure_all)
        else:
            measure_all(None)
    if args.json:
        print(json.dumps({"results": results}, indent=1))
        return 0
    for res in results:
        print(format_table(res))
        print()
    print(f"pygen bench: {len(results)} sample time(s), {time.perf_counter() - start:.1f} s")
    return 0
