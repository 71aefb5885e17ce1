"""``pygen fil``: firmware in the loop.

Builds each firmware image as ``pygen build`` does (plus the few changes an emulator
needs, printed per target), boots it -- QEMU ``netduinoplus2`` for cortex-m4f, QEMU
``mps2-an385`` for the relinked cortex-m3 objects, unicorn with LPC2148 register models
for lpc2148 -- and flies a scenario against the host nonlinear plant, the plant following
the firmware's tick count. Per target it prints the steps run, the force bits that differ
from the host C controller fed the same inputs, the boot time to the first frame, the
tick-to-force-write latency, overruns, bad and missing frames and the wall time.
Exit status 1 when any force bit or status differs.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from host_sim.fil.run import run_fil
from host_sim.scenarios import get_scenario, scenario_signals
from pygen.codegen.render import generate, spec_from_design
from pygen.core.config import load_config
from pygen.core.errors import ConfigError
from pygen.core.output_dir import prepare_output_dir, write_output_dir
from pygen.design.pipeline import run_design
from pygen.toolchain.firmware import TARGETS

__all__ = ["add_arguments", "run"]

_TRANSPORTS = ("semihosting", "uart")


def add_arguments(p: argparse.ArgumentParser) -> None:
    # Values are checked in run() so bad input is one line and exit 2.
    p.add_argument("--target", default="all", help=f"{'|'.join(TARGETS)}|all (default: all)")
    p.add_argument("--config", metavar="FILE", help="design TOML file (default: the paper's design)")
    p.add_argument("--scenario", default="paper", help="host_sim scenario (default: paper)")
    p.add_argument("--steps", default=None, help="controller steps to run (default: the whole scenario)")
    p.add_argument("--transport", default="semihosting",
                   help="semihosting (deterministic, FIL build) or uart (the shipped driver) (default: semihosting)")
    p.add_argument("--work", metavar="DIR", default=None,
                   help="keep builds and logs here, as pygen build --out keeps its output (default: a temporary folder)")
    p.add_argument("--force", action="store_true",
                   help="let --work be an existing directory that pygen did not write (other files are kept)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")


def _targets(arg: str) -> list[str]:
    if arg == "all":
        return list(TARGETS)
    if arg not in TARGETS:
        raise ConfigError(f"--target: unknown target {arg!r}; choose one of {', '.join(TARGETS)}, all")
    return [arg]


def _steps(text: str | None, limit: int) -> int:
    if text is None:
        return limit
    try:
        steps = int(text)
    except ValueError:
        raise ConfigError(f"--steps: expected a whole number, got {text!r}") from None
    if not 1 <= steps <= limit:
        raise ConfigError(f"--steps: must be 1..{limit} (the scenario's length at this dt), got {steps}")
    return steps


def _keep_only_files(tree: Path) -> None:
    """Drop the FIFOs and sockets a run leaves in its work folder: only its files are kept."""
    for path in sorted(tree.rglob("*"), reverse=True):
        if not (path.is_dir() or path.is_file()) or path.is_symlink():
            path.unlink()


def _fmt(res: dict) -> str:
    lat = res["latency_instructions"]
    boot = f"{res['boot_wall_ms']:.0f} ms"
    if res["boot_instructions"] is not None:
        boot += f" / {res['boot_instructions']} insns"
    return (f"  {res['target']:<11} {res['steps']:>6} {res['differing_force_bits']:>9} {boot:>20} "
            f"{lat[0]:>7} {lat[1]:>7} {lat[2]:>8} {res['overruns']:>8} {res['late_ticks']:>5} "
            f"{res['bad_frames']:>4} {res['missing_frames']:>7} {res['clock_fault']:>6} "
            f"{res['wall_s']:>7.2f} s")


def run(args: argparse.Namespace) -> int:

    targets = _targets(args.target)
    if args.transport not in _TRANSPORTS:
        raise ConfigError(f"--transport: unknown transport {args.transport!r}; choose one of {', '.join(_TRANSPORTS)}")
    scenario = get_scenario(args.scenario)
    cfg = load_config(args.config)
    steps = _steps(args.steps, scenario_signals(scenario, float(cfg.discretisation.dt)).n)
    # every argument, --work included, is checked before the design work
    keep = prepare_output_dir(args.work, "fil", force=args.force) if args.work is not None else None
    design = run_design(cfg)
    code = generate(spec_from_design(design, name=cfg.target.name))
    results: list[dict] = []

    def fly(work: Path) -> None:
        results.extend(run_fil(t, code, design, work, transport=args.transport, steps=steps,
                               scenario=scenario.name).summary() for t in targets)
        _keep_only_files(work)

    if keep is not None:
        write_output_dir(keep, fly)  # like build --out: only pygen's own files are ever replaced
    else:
        with tempfile.TemporaryDirectory(prefix="pygen-fil-") as work:
            fly(Path(work))
    if args.json:
        json.dump({"name": code.manifest.name, "scenario": scenario.name, "dt": code.manifest.dt,
                   "transport": args.transport, "targets": results}, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(f"pygen fil: {code.manifest.name}, '{scenario.name}' scenario, dt {code.manifest.dt:g} s, "
              f"{steps} steps, transport {args.transport}")
        print("  latency = timer counts from the tick to the force write, in emulated instructions "
              "(icount / unicorn instruction count; not cycles)")
        print(f"  {'target':<11} {'steps':>6} {'diff bits':>9} {'boot to 1st frame':>20} "
              f"{'lat min':>7} {'lat med':>7} {'lat max':>8} {'overruns':>8} {'late':>5} {'bad':>4} "
              f"{'missing':>7} {'clkflt':>6} {'wall':>9}")
        for res in results:
            print(_fmt(res))
        for res in results:
            print(f"  {res['target']:<11} {res['emulator']}; image: {res['image_differences']}; "
                  f"{res['steps_per_s']} steps/s")
    bad = [r["target"] for r in results if r["differing_force_bits"] or r["status_mismatches"]]
    if bad:
        print(f"pygen fil: forces or statuses differ from the host C controller on {', '.join(bad)}", file=sys.stderr)
        return 1
    return 0
