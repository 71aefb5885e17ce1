"""``pygen fil``: firmware in the loop.

Builds each firmware image as ``pygen build`` does (plus the few changes an emulator
needs, printed per target), boots it -- QEMU ``netduinoplus2`` for cortex-m4f, QEMU
``mps2-an385`` for the relinked cortex-m3 objects, unicorn with LPC2148 register models
for lpc2148 -- and flies a scenario against the host nonlinear plant, the plant following
the firmware's tick count. The link is MAVLink 2 on both transports (``mavlink``: the shipped
UART driver; ``semihosting``: the same frames through semihosting files, deterministic), every
byte packed and parsed on the host by pymavlink. Per target it prints the steps run, the force bits that differ
from the host C controller fed the same inputs, the boot time to the first frame, the
tick-to-force-write latency, overruns, bad and missing frames and the wall time.
Exit status 1 when any force bit or status differs. At most
:data:`pygen.analysis.fil.MAX_STEPS` steps per target (per transport) are flown; the stages
are printed on stderr as they start, and again every few seconds. The work is
:func:`pygen.analysis.fil.firmware_in_the_loop`.
"""
from __future__ import annotations

import argparse
import json
import sys

from host_sim.fil.images import TRANSPORTS
from host_sim.scenarios import get_scenario, scenario_steps
from pygen.analysis.fil import MAX_STEPS, FilReport, firmware_in_the_loop
from pygen.cli.arguments import add_config, add_json, add_work_dir, choice, whole_number
from pygen.cli.progress import StageLog
from pygen.core.config import load_config
from pygen.core.errors import ConfigError
from pygen.core.output_dir import prepare_output_dir
from pygen.toolchain.firmware import TARGETS

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of ``pygen fil`` (values are checked in :func:`run`)."""
    p.add_argument("--target", default="all", help=f"{'|'.join(TARGETS)}|all (default: all)")
    add_config(p)
    p.add_argument("--scenario", default="paper", help="host_sim scenario (default: paper)")
    p.add_argument("--steps", default=None, help="controller steps to run (default: the whole scenario)")
    p.add_argument("--transport", default="semihosting",
                   help="semihosting (MAVLink frames through semihosting: deterministic, FIL build) or mavlink (MAVLink 2 on the shipped UART driver) (default: semihosting)")
    add_work_dir(p, "--work", "keep builds and logs here, as pygen build --out keeps its output "
                              "(default: a temporary folder)")
    add_json(p)


def _steps(text: str | None, limit: int, transport: str) -> int:
    most = MAX_STEPS[transport]
    if text is None:
        if limit > most:
            raise ConfigError(f"the scenario is {limit:,} steps at this dt; pygen fil flies at most {most:,} per "
                              f"target over {transport}: give --steps N (N <= {most:,})")
        return limit
    steps = whole_number("--steps", text)
    if not 1 <= steps <= limit:
        raise ConfigError(f"--steps: must be 1..{limit} (the scenario's length at this dt), got {steps}")
    if steps > most:
        raise ConfigError(f"--steps: pygen fil flies at most {most:,} steps per target over {transport}, "
                          f"got {steps:,}")
    return steps


def _row(res: dict) -> str:
    lat = res["latency_instructions"]
    boot = f"{res['boot_wall_ms']:.0f} ms"
    if res["boot_instructions"] is not None:
        boot += f" / {res['boot_instructions']} insns"
    return (f"  {res['target']:<11} {res['steps']:>6} {res['differing_force_bits']:>9} {boot:>20} "
            f"{lat[0]:>7} {lat[1]:>7} {lat[2]:>8} {res['overruns']:>8} {res['late_ticks']:>5} "
            f"{res['bad_frames']:>4} {res['missing_frames']:>7} {res['clock_fault']:>6} "
            f"{res['wall_s']:>7.2f} s")


def _print_table(report: FilReport, scenario: str, steps: int, transport: str) -> None:
    print(f"pygen fil: {report.name}, '{scenario}' scenario, dt {report.dt:g} s, "
          f"{steps} steps, transport {transport}")
    print("  latency = timer counts from the tick to the force write, in emulated instructions "
          "(icount / unicorn instruction count; not cycles)")
    print(f"  {'target':<11} {'steps':>6} {'diff bits':>9} {'boot to 1st frame':>20} "
          f"{'lat min':>7} {'lat med':>7} {'lat max':>8} {'overruns':>8} {'late':>5} {'bad':>4} "
          f"{'missing':>7} {'clkflt':>6} {'wall':>9}")
    for res in report.results:
        print(_row(res))
    for res in report.results:
        print(f"  {res['target']:<11} {res['emulator']}; image: {res['image_differences']}; "
              f"{res['steps_per_s']} steps/s")


def run(args: argparse.Namespace) -> int:
    """Check the arguments, fly every target, print the table; 1 when any target differs."""
    targets = list(TARGETS) if args.target == "all" else [choice(args.target, TARGETS, "target", flag="--target",
                                                                 also=("all",))]
    transport = choice(args.transport, TRANSPORTS, "transport", flag="--transport")
    scenario = get_scenario(args.scenario)
    cfg = load_config(args.config)
    steps = _steps(args.steps, scenario_steps(scenario, float(cfg.discretisation.dt)), transport)
    # every argument, --work included, is checked before the design work
    keep = prepare_output_dir(args.work, "fil", force=args.force) if args.work is not None else None
    with StageLog("fil") as log:
        report = firmware_in_the_loop(cfg, scenario, targets, transport=transport, steps=steps, keep=keep, log=log)
    if args.json:
        json.dump({"name": report.name, "scenario": scenario.name, "dt": report.dt,
                   "transport": transport, "targets": report.results}, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        _print_table(report, scenario.name, steps, transport)
    bad = [r["target"] for r in report.results if r["differing_force_bits"] or r["status_mismatches"]]
    if bad:
        print(f"pygen fil: forces or statuses differ from the host C controller on {', '.join(bad)}", file=sys.stderr)
        return 1
    return 0
