"""``pygen build``: design (or load) a controller, emit C, build firmware per target.

Everything is written to a temporary directory beside ``--out`` and moved
into place only when every step succeeded, so a failed build leaves an
existing output directory untouched and never a half-written one. Only files
pygen wrote are ever replaced (:mod:`pygen.core.output_dir`).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from pygen.codegen.manifest import Manifest
from pygen.cli.arguments import add_config, add_out, choice
from pygen.codegen.realise import REALISATIONS
from pygen.codegen.render import STYLES, generate, spec_from_design, spec_from_json
from pygen.codegen.render_q31 import Q31_TARGETS
from pygen.core.config import ARITHMETICS, MCU_TARGETS, load_config
from pygen.core.errors import BuildError, shown
from pygen.core.names import name_problem
from pygen.core.output_dir import prepare_output_dir, write_output_dir
from pygen.design.pipeline import run_design
from pygen.toolchain.compile import compile_host_object
from pygen.toolchain.compiler import host_compiler
from pygen.toolchain.firmware import build_firmware, cross_compiler, firmware_root

__all__ = ["add_arguments", "run", "build"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of ``pygen build``."""
    add_config(p)
    p.add_argument("--controller", metavar="FILE.json", help="emit this discrete controller instead of designing one")
    p.add_argument("--name", default=None, help="C name prefix (default: target.name of the config, 'hinf')")
    p.add_argument("--target", default="all", help=f"one of {', '.join(MCU_TARGETS)}, all (default: all)")
    add_out(p, "build")
    p.add_argument("--realisation", default="modal", help=f"one of {', '.join(REALISATIONS)} (default: modal)")
    p.add_argument("--style", default="straight", help=f"one of {', '.join(STYLES)} (default: straight)")
    p.add_argument("--arithmetic", default=None,
                   help=f"one of {', '.join(ARITHMETICS)} (default: target.arithmetic of the config, float32); "
                        f"q31 is for {', '.join(Q31_TARGETS)}")
    p.add_argument("--allow-unstable", action="store_true",
                   help="emit a controller whose discrete A is unstable or marginal (refused otherwise)")


def _targets(arg: str, arithmetic: str = "float32") -> list[str]:
    allowed = Q31_TARGETS if arithmetic == "q31" else MCU_TARGETS
    if arg == "all":
        return list(allowed)
    choice(arg, MCU_TARGETS, "target", also=("all",), error=BuildError)
    if arg not in allowed:
        raise BuildError(f"q31 arithmetic is built for the FPU-less targets {', '.join(Q31_TARGETS)}; "
                         f"{arg} has an FPU: use --arithmetic float32")
    return [arg]


def _arithmetic(arg: str | None, default: str) -> str:
    return choice(default if arg is None else arg, ARITHMETICS, "arithmetic", error=BuildError)


def _host_compile(directory: Path, name: str) -> dict:
    obj = directory / "host" / f"{name}.o"
    obj.parent.mkdir()
    flags = compile_host_object(directory / f"{name}.c", obj)
    return {"object": f"host/{name}.o", "cflags": flags, "compiler": host_compiler()}


def _check_name(name: str, flag: str) -> None:
    """Refuse, before any work, a name whose C would not build with the firmware (see pygen.core.names)."""
    problem = name_problem(name, firmware_root())
    if problem:
        raise BuildError(f"{flag}: {shown(name, 24)} {problem}")


def _check_firmware_shape(spec, mcus: list[str]) -> None:
    """The firmware loop feeds 3 velocity errors and writes 3 forces: refuse other shapes up front."""
    ne, nu = spec.B.shape[1], spec.C.shape[0]
    if mcus and (ne, nu) != (3, 3):
        raise BuildError(f"the firmware needs a controller with 3 inputs (velocity errors) and 3 outputs "
                         f"(forces); this one has {ne} and {nu}: build it with --target host")


def build(args: argparse.Namespace) -> Manifest:
    """Run the build; returns the manifest that was written."""
    if getattr(args, "arithmetic", None) is not None:
        _arithmetic(args.arithmetic, "float32")  # an unknown value is refused before any work
    targets = _targets(args.target)
    choice(args.realisation, REALISATIONS, "realisation", error=BuildError)
    choice(args.style, STYLES, "code style", error=BuildError)
    if args.config is not None and args.controller is not None:
        raise BuildError("--config and --controller exclude each other: --controller emits the given "
                         "controller as it is, --config designs a new one; give one of them")
    cfg = None if args.controller is not None else load_config(args.config)
    arithmetic = _arithmetic(getattr(args, "arithmetic", None), cfg.target.arithmetic if cfg else "float32")
    if arithmetic == "q31":
        if args.realisation != "modal":
            raise BuildError(f"q31 arithmetic needs --realisation modal, got {shown(args.realisation)}")
        if args.style != "straight":
            raise BuildError(f"q31 arithmetic needs --style straight, got {shown(args.style)}")
        targets = _targets(args.target, arithmetic)
    name = args.name if args.name is not None else ("hinf" if cfg is None else cfg.target.name)
    _check_name(name, "--name" if args.name is not None else "target.name")
    out = prepare_output_dir(args.out, "build", force=args.force)
    mcus = [t for t in targets if t != "host"]
    if mcus:

        cross_compiler()  # fail before any work when the toolchain is missing
    warnings: list[str] = []
    if cfg is None:
        spec = spec_from_json(args.controller, name=name, realisation=args.realisation, style=args.style,
                              allow_unstable=args.allow_unstable)
    else:

        design = run_design(cfg)
        warnings = list(design.discrete.warnings)
        spec = spec_from_design(design, name=name, realisation=args.realisation, style=args.style,
                                allow_unstable=args.allow_unstable)
    _check_firmware_shape(spec, mcus)
    code = generate(dataclasses.replace(spec, arithmetic=arithmetic))
    built: dict[str, dict] = {}  # target -> its manifest entry
    name = spec.name

    def fill(tmp: Path) -> None:
        for fname, text in code.files.items():
            (tmp / fname).write_text(text, encoding="utf-8")
        if "host" in targets:
            built["host"] = _host_compile(tmp, name)
        if mcus:

            for target in mcus:
                image = build_firmware(target, tmp, name, tmp / target, spec.dt)
                built[target] = image.manifest_entry(tmp)
        # the design's warnings, as pygen design prints them
        manifest = dataclasses.replace(code.manifest, warnings=warnings, targets=dict(built))
        (tmp / f"{name}.json").write_text(manifest.to_json(), encoding="utf-8")

    write_output_dir(out, fill)
    return dataclasses.replace(code.manifest, warnings=warnings, targets=built)


def run(args: argparse.Namespace) -> int:
    """Build, then print what was written and each target's sizes (warnings last, on stderr)."""
    start = time.perf_counter()
    manifest = build(args)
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
    for warning in manifest.warnings or ():
        print(f"pygen build: warning: {warning}", file=sys.stderr)
    return 0
