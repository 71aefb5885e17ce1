"""``pygen build``: design (or load) a controller, emit C, build firmware per target.

The command parses its flags, calls :func:`pygen.toolchain.build.build` (which
stages everything beside ``--out`` and moves it into place only when every step
succeeded) and prints what was written.
"""
from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

from pygen.cli.arguments import add_config, add_out
from pygen.cli.progress import StageLog
from pygen.codegen.manifest import Manifest
from pygen.codegen.realise import REALISATIONS
from pygen.codegen.spec import STYLES
from pygen.core.config import ARITHMETICS
from pygen.core.targets import BUILD_TARGETS, Q31_TARGETS
from pygen.toolchain.build import BuildRequest
from pygen.toolchain.build import build as run_build

__all__ = ["add_arguments", "run", "build"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of ``pygen build``."""
    add_config(p)
    p.add_argument("--controller", metavar="FILE.json", help="emit this discrete controller instead of designing one")
    p.add_argument("--name", default=None, help="C name prefix (default: target.name of the config, 'hinf')")
    p.add_argument("--target", default=None,
                   help=f"one of {', '.join(BUILD_TARGETS)}, all (default: target.mcu of the config, all); "
                        f"all in q31 arithmetic skips the FPU targets and says so")
    add_out(p, "build")
    p.add_argument("--realisation", default="modal", help=f"one of {', '.join(REALISATIONS)} (default: modal)")
    p.add_argument("--style", default="straight", help=f"one of {', '.join(STYLES)} (default: straight)")
    p.add_argument("--arithmetic", default=None,
                   help=f"one of {', '.join(ARITHMETICS)} (default: target.arithmetic of the config, float32); "
                        f"q31 is for {', '.join(Q31_TARGETS)}")
    p.add_argument("--allow-unstable", action="store_true",
                   help="emit a controller whose discrete A is unstable or marginal (refused otherwise)")
    p.add_argument("--allow-unstable-loop", action="store_true",
                   help="emit a designed controller whose sampled loop through the config's [vehicle] "
                        "(attitude loop, motor lag, delay) is unstable (refused otherwise)")
    p.add_argument("--lock", metavar="FILE", default=None,
                   help="generate from this design lock (pygen design --lock) instead of designing; "
                        "refused when it was made from another config")
    p.add_argument("--redesign", action="store_true",
                   help="with --lock: design anew and rewrite the lock once the build succeeded")


def build(args: argparse.Namespace, notes: list[str] | None = None, log: Callable[[str], None] | None = None) -> Manifest:
    """Run the build for the parsed flags; returns the manifest that was written (``notes``, ``log``:
    see :func:`pygen.toolchain.build.build`)."""
    return run_build(BuildRequest(
        out=args.out, config=args.config, controller=args.controller, name=args.name, target=args.target,
        realisation=args.realisation, style=args.style, arithmetic=args.arithmetic,
        allow_unstable=args.allow_unstable, allow_unstable_loop=args.allow_unstable_loop, lock=args.lock,
        redesign=args.redesign, force=args.force), notes, log or (lambda stage: None))


def run(args: argparse.Namespace) -> int:
    """Build, then print what was written and each target's sizes (warnings last, on stderr)."""
    start = time.perf_counter()
    notes: list[str] = []
    with StageLog("build", quiet=True) as log:  # stage lines only when the build lasts (a long design)
        manifest = build(args, notes, log)
    elapsed = time.perf_counter() - start
    out = Path(args.out)
    name = manifest.name
    print(f"pygen build: {name} ({manifest.realisation}, {manifest.style}, {manifest.arithmetic}), "
          f"{manifest.multiply_adds} multiply-adds per step, dt {manifest.dt:g} s")
    for fname in (f"{name}.h", f"{name}.c", f"{name}.json"):
        print(f"  wrote {out / fname}")
    for target, entry in manifest.targets.items():
        if target == "host":
            print(f"  host        {entry['object']} (strict flags, clean)")
            continue
        print(f"  {target:<11} {entry['elf']}: flash {entry['flash_bytes']} B, RAM {entry['ram_bytes']} B, "
              f"{name}_step stack {entry['step_stack_bytes']} B  [{entry['part']}]")
    print(f"  time        {elapsed:.2f} s")
    # after the work, so that a failed build still prints exactly one line
    for note in notes:
        print(f"pygen build: {note}", file=sys.stderr)
    for warning in manifest.warnings or ():
        print(f"pygen build: warning: {warning}", file=sys.stderr)
    return 0
