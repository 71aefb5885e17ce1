"""The build of ``pygen build``: design (or load) a controller, emit C, compile and link per target.

Everything is written into a staging directory beside the output directory and moved
into place only when every step succeeded, so a failed build leaves an existing output
directory untouched and never a half-written one. Only files pygen wrote are ever
replaced (:mod:`pygen.core.output_dir`). The command (:mod:`pygen.cli.build`) only
turns its flags into a :class:`BuildRequest`, calls :func:`build` and prints.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from pygen.codegen.float32 import to_f32
from pygen.codegen.manifest import Manifest
from pygen.codegen.realise import REALISATIONS
from pygen.codegen.render import GeneratedCode, generate
from pygen.codegen.spec import STYLES, ControllerSpec, spec_from_json, spec_from_lock
from pygen.core.config import ARITHMETICS, DesignConfig, MavlinkSpec, load_config
from pygen.core.errors import BuildError, choice, shown
from pygen.core.names import name_problem
from pygen.core.output_dir import prepare_output_dir, write_output_dir
from pygen.core.targets import BUILD_TARGETS, Q31_TARGETS
from pygen.design.lock import DesignLock, check_lock_path, lock_from_design, read_lock, write_lock
from pygen.design.margins import MAX_EXTRA_DELAY, LoopMargins
from pygen.design.pipeline import Design, point_mass_loop_margins, run_design, vehicle_loop_margins
from pygen.toolchain.compile import compile_host_object
from pygen.toolchain.compiler import host_compiler
from pygen.toolchain.firmware import build_firmware, cross_compiler, firmware_root, load_target
from pygen.toolchain.mavlink import check_link_budget
from pygen.toolchain.uart import check_uart_baud

__all__ = ["BuildRequest", "build", "build_artefacts", "skipped_targets"]


def _silent(stage: str) -> None:
    """The default ``log``: stages are not reported."""


@dataclasses.dataclass(frozen=True)
class BuildRequest:
    """What ``pygen build`` was asked for, as its flags give it.

    Parameters
    ----------
    out : str or Path
        Output directory.
    config : str or Path or None
        Config to design from (None: the default config, unless ``controller`` is given).
    controller : str or Path or None
        Discrete controller JSON to emit as it is, instead of designing one.
    name : str or None
        C name prefix (None: ``target.name`` of the config, ``hinf`` for a controller file).
    target : str or None
        One of the MCU targets, ``host`` or ``all`` (None: ``target.mcu`` of the config,
        ``all`` for a controller file).
    realisation, style : str
        Realisation and code style of the C.
    arithmetic : str or None
        ``float32`` or ``q31`` (None: ``target.arithmetic`` of the config).
    allow_unstable : bool
        Emit a controller whose discrete A is unstable or marginal.
    allow_unstable_loop : bool
        Emit a designed controller whose sampled loop through the config's ``[vehicle]`` is unstable.
    lock : str or Path or None
        A design lock (:mod:`pygen.design.lock`): generate from its numbers instead of
        designing; refused when it was made from another config.
    redesign : bool
        With ``lock``: design anew and rewrite the lock once the build succeeded.
    force : bool
        Replace an existing output directory pygen did not mark as its own.
    design : Design or None
        A finished design to emit (its config gives the defaults), instead of designing
        ``config`` (``pygen.build``).
    spec : ControllerSpec or None
        A controller to emit as it is, like ``controller`` but already read (``pygen.build``
        of a ``control.StateSpace``); its name is the C name.
    """

    out: str | Path
    config: str | Path | None = None
    controller: str | Path | None = None
    name: str | None = None
    target: str | None = None
    realisation: str = "modal"
    style: str = "straight"
    arithmetic: str | None = None
    allow_unstable: bool = False
    allow_unstable_loop: bool = False
    lock: str | Path | None = None
    redesign: bool = False
    force: bool = False
    design: Design | None = None
    spec: ControllerSpec | None = None


def _targets(arg: str, arithmetic: str = "float32", source: str = "--target") -> list[str]:
    allowed = Q31_TARGETS if arithmetic == "q31" else BUILD_TARGETS
    if arg == "all":
        return list(allowed)
    choice(arg, BUILD_TARGETS, "target", also=("all",), error=BuildError)
    if arg not in allowed:
        raise BuildError(f"q31 arithmetic is built for the FPU-less targets {', '.join(Q31_TARGETS)}; "
                         f"{arg} has an FPU{'' if source == '--target' else f' ({source} of the config)'}: "
                         "use --arithmetic float32")
    return [arg]


def skipped_targets(target: str, arithmetic: str) -> list[str]:
    """The targets ``target`` names that ``arithmetic`` is not built for (``all`` in q31: cortex-m4f)."""
    return [t for t in BUILD_TARGETS if t not in _targets(target, arithmetic)] if target == "all" else []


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


def _check_firmware_shape(spec: ControllerSpec, mcus: list[str]) -> None:
    """The firmware loop feeds 3 velocity errors and writes 3 forces: refuse other shapes up front."""
    ne, nu = spec.B.shape[1], spec.C.shape[0]
    if mcus and (ne, nu) != (3, 3):
        raise BuildError(f"the firmware needs a controller with 3 inputs (velocity errors) and 3 outputs "
                         f"(forces); this one has {ne} and {nu}: build it with --target host")


def build_artefacts(code: GeneratedCode, dt: float, targets: list[str], staging: Path,
                    warnings: list[str], mavlink: MavlinkSpec = MavlinkSpec(),
                    log: Callable[[str], None] = _silent) -> Manifest:
    """Write the generated C, its host object and firmware images into ``staging``.

    Parameters
    ----------
    code : GeneratedCode
        The rendered header, source and manifest.
    dt : float
        Sample time of the controller, s (the firmware's tick).
    targets : list of str
        ``host`` and/or MCU targets to build.
    staging : Path
        An existing, empty directory.
    warnings : list of str
        The design's warnings, recorded in the manifest.
    mavlink : MavlinkSpec, optional
        The firmware's MAVLink board link settings (the config's ``[mavlink]``).
    log : callable, optional
        Called with each compilation's name as it starts.

    Returns
    -------
    Manifest
        The manifest written as ``NAME.json``, with one entry per built target.
    """
    name = code.manifest.name
    for fname, text in code.files.items():
        (staging / fname).write_text(text, encoding="utf-8")
    built: dict[str, dict] = {}  # target -> its manifest entry
    if "host" in targets:
        log("compiling for the host")
        built["host"] = _host_compile(staging, name)
    for target in (t for t in targets if t != "host"):
        log(f"building the {target} firmware")
        image = build_firmware(target, staging, name, staging / target, dt, mavlink=mavlink)
        built[target] = image.manifest_entry(staging)
    manifest = dataclasses.replace(code.manifest, warnings=warnings, targets=built)
    (staging / f"{name}.json").write_text(manifest.to_json(), encoding="utf-8")
    return manifest


def _arithmetic_and_targets(request: BuildRequest, default: str, target: str, source: str) -> tuple[str, list[str]]:
    """The arithmetic and target list, refusing what the q31 code cannot be built as."""
    arithmetic = choice(default if request.arithmetic is None else request.arithmetic, ARITHMETICS,
                        "arithmetic", error=BuildError)
    if arithmetic != "q31":
        return arithmetic, _targets(target, source=source)
    if request.realisation != "modal":
        raise BuildError(f"q31 arithmetic needs --realisation modal, got {shown(request.realisation)}")
    if request.style != "straight":
        raise BuildError(f"q31 arithmetic needs --style straight, got {shown(request.style)}")
    return arithmetic, _targets(target, arithmetic, source)


def build(request: BuildRequest, notes: list[str] | None = None, log: Callable[[str], None] = _silent) -> Manifest:
    """Run ``pygen build``: check the request, design or load, emit C, build every target.

    Parameters
    ----------
    request : BuildRequest
        The command's flags.
    notes : list of str, optional
        Gets one line per target that the request names but was not built, and why
        (``all`` in q31 arithmetic skips cortex-m4f, which has an FPU), for the caller to
        print once the build succeeded.
    log : callable, optional
        Called with each stage's name as it starts (the design's stages among them).

    Returns
    -------
    Manifest
        The manifest that was written.

    Raises
    ------
    BuildError, ConfigError
        On bad input, before any output is touched.
    """
    if request.arithmetic is not None:  # an unknown value is refused before any work
        choice(request.arithmetic, ARITHMETICS, "arithmetic", error=BuildError)
    if request.target is not None:
        _targets(request.target)
    choice(request.realisation, REALISATIONS, "realisation", error=BuildError)
    choice(request.style, STYLES, "code style", error=BuildError)
    given = [k for k in ("config", "controller", "design", "spec") if getattr(request, k) is not None]
    if len(given) > 1 and given[:2] == ["config", "controller"]:
        raise BuildError("--config and --controller exclude each other: --controller emits the given "
                         "controller as it is, --config designs a new one; give one of them")
    if len(given) > 1:
        raise BuildError(f"a build takes one of a config, a controller file, a design or a controller spec; "
                         f"got {' and '.join(given)}")
    if request.lock is not None and (request.design is not None or request.spec is not None):
        raise BuildError("a lock holds a design of a config: build it with config= and lock=, not from "
                         "a design or a controller")
    if request.controller is not None and request.lock is not None:
        raise BuildError("--controller and --lock exclude each other: a lock holds a design of a config, "
                         "--controller is a controller given as it is")
    if request.redesign and request.lock is None:
        raise BuildError("--redesign rewrites a lock: give it with --lock FILE")
    if request.design is not None:
        cfg = request.design.config
    else:
        cfg = None if request.controller is not None or request.spec is not None else load_config(request.config)
    if request.lock is not None:
        _check_lock_beside(request.lock, request.out, request.redesign)
    if request.target is not None:
        target, source = request.target, "--target"
    else:
        target, source = (cfg.target.mcu, "target.mcu") if cfg else ("all", "--target")
    arithmetic, targets = _arithmetic_and_targets(request, cfg.target.arithmetic if cfg else "float32", target, source)
    if notes is not None:
        skipped = skipped_targets(target, arithmetic)
        if skipped:
            notes.append(f"{arithmetic} arithmetic: built {', '.join(targets)}; skipped {', '.join(skipped)}: "
                         f"it has an FPU and q31 is for the FPU-less parts (build it with --arithmetic float32)")
    if request.spec is not None and request.name is not None and request.name != request.spec.name:
        raise BuildError(f"name {shown(request.name, 24)}: a controller spec is emitted under its own name "
                         f"{shown(request.spec.name, 24)}")
    default_name = request.spec.name if request.spec is not None else "hinf"
    name = request.name if request.name is not None else (default_name if cfg is None else cfg.target.name)
    _check_name(name, "--name" if request.name is not None else "target.name")
    _check_serial(cfg, targets)
    out = prepare_output_dir(request.out, "build", force=request.force)
    mcus = [t for t in targets if t != "host"]
    if mcus:
        cross_compiler()  # fail before any work when the toolchain is missing
    warnings: list[str] = []  # the design's warnings, as pygen design prints them
    lock: DesignLock | None = None
    if request.spec is not None:
        spec = request.spec
    elif cfg is None:
        spec = spec_from_json(request.controller, name=name, realisation=request.realisation,
                              style=request.style, allow_unstable=request.allow_unstable)
    else:
        lock = _design_or_lock(cfg, request, log)
        warnings = list(lock.warnings)
        log("checking the sampled loop through [vehicle]")
        loop = _checked_loop(cfg, lock, request.allow_unstable_loop)
        if not loop.stable:
            warnings.append(_unstable_loop_text(loop) + (
                "; built anyway (--allow-unstable-loop)" if cfg.vehicle.model == "quadrotor" else
                "; [vehicle] model is 'ideal' (the paper's point mass), so it was built: for a quadrotor "
                "with an attitude loop of its own, build docs/quadrotor.toml"))
        spec = spec_from_lock(lock, cfg, name=name, realisation=request.realisation, style=request.style,
                              allow_unstable=request.allow_unstable)
    _check_firmware_shape(spec, mcus)
    log("emitting the C")
    code = generate(dataclasses.replace(spec, arithmetic=arithmetic))
    if lock is not None:
        code = dataclasses.replace(code, manifest=dataclasses.replace(code.manifest, loop=loop_record(loop)))
    written: list[Manifest] = []
    link = cfg.mavlink if cfg is not None else MavlinkSpec()
    write_output_dir(out, lambda staging: written.append(build_artefacts(code, spec.dt, targets, staging,
                                                                          warnings, link, log)))
    if request.redesign and lock is not None:  # only once the build it locks has succeeded
        write_lock(lock, request.lock)
    return written[0]


def _check_serial(cfg: DesignConfig | None, targets: list[str]) -> None:
    """The config's ``[mavlink] baud`` against the per-step stream and each firmware target's UART,
    before any work (``build_firmware`` checks again per image)."""
    if cfg is None:
        return
    mcus = [t for t in targets if t != "host"]
    if mcus:
        check_link_budget(cfg.mavlink.baud, cfg.discretisation.dt)
    for mcu in mcus:
        check_uart_baud(load_target(mcu), cfg.mavlink.baud)


def _unstable_loop_text(loop: LoopMargins) -> str:
    bad = ", ".join(a.axis for a in loop.axes if not a.stable)
    return (f"the sampled loop through [vehicle] ({loop.label}) is unstable on {bad}: largest |z| "
            f"{loop.spectral_radius:.6g}")


def _checked_loop(cfg, lock: DesignLock, allow: bool) -> LoopMargins:
    """The loop through ``cfg``'s vehicle inner loop; refused when unstable and ``[vehicle] model`` is
    ``quadrotor`` (a diverging flight is no firmware). With the paper's point mass (``ideal``) the
    design's own check holds and an unstable inner loop is a warning."""
    loop = vehicle_loop_margins(cfg, lock.controller, lock.dt)
    if not loop.stable and not allow and cfg.vehicle.model == "quadrotor":
        raise BuildError(_unstable_loop_text(loop) + "; design for it (synthesis.inner_loop = true) or build "
                         "with --allow-unstable-loop")
    return loop


def loop_record(loop: LoopMargins) -> dict:
    """The manifest's ``loop``: the sampled loop through the vehicle that the build checked.

    Margins come out of LAPACK a few ulps apart under different BLAS kernels, so they are recorded
    at float32 precision and a build from a lock writes the same manifest on every machine.
    An infinite disk gain margin is recorded as null. An axis with no crossover has no finite
    delay margin; it is recorded as the largest
    delay the check looks for (:data:`pygen.design.margins.MAX_EXTRA_DELAY`).
    """
    def capped(v: float) -> float:
        return to_f32(min(v, MAX_EXTRA_DELAY))

    return {"label": loop.label, "stable": loop.stable, "spectral_radius": to_f32(loop.spectral_radius),
            "delay": float(loop.delay),
            "axes": [{"axis": a.axis, "stable": a.stable, "disk_phase_margin_deg": to_f32(a.disk_phase_margin_deg),
                      "disk_gain_margin": to_f32(a.disk_gain_margin) if np.isfinite(a.disk_gain_margin) else None,
                      "delay_margin": capped(a.delay_margin),
                      "critical_delay": capped(a.critical_delay)} for a in loop.axes]}


def _check_lock_beside(lock: str | Path, out: str | Path, redesign: bool) -> None:
    """Before any output is touched: a lock to rewrite must be writable, and never inside ``--out``
    (pygen replaces that directory's files; the lock is the user's)."""
    lock_path, out_path = Path(lock).absolute(), Path(out).absolute()
    if lock_path == out_path or out_path in lock_path.parents:
        raise BuildError(f"--lock: {shown(str(lock), 60)} is inside --out {shown(str(out), 60)}; keep the lock "
                         "beside the config, not among the files pygen build replaces")
    if redesign:
        check_lock_path(lock)


def _design_or_lock(cfg, request: BuildRequest, log: Callable[[str], None]) -> DesignLock:
    """The numbers to generate from: the request's lock, checked against ``cfg``, or a new design."""
    if request.design is not None:
        return lock_from_design(request.design)
    if request.lock is not None and not request.redesign:
        lock = read_lock(request.lock, cfg)
        # no design ran on these numbers here: the check a design makes of its own loop, again
        ideal = point_mass_loop_margins(cfg, lock.controller, lock.dt)
        if not ideal.stable and not request.allow_unstable_loop:
            raise BuildError(f"lock {shown(str(request.lock), 60)}: its controller's sampled loop with the point-mass "
                             f"plant is unstable (largest |z| {ideal.spectral_radius:.6g}); re-run pygen design "
                             "--lock, or build with --allow-unstable-loop")
        return lock
    return lock_from_design(run_design(cfg, log=log))
