"""``pygen sim --engine mujoco``: one flight of a design's generated C through MuJoCo, beside pygen's own model.

:func:`simulate_design_mujoco` designs ``cfg``, emits and host-builds the C and
flies the scenario through the MuJoCo model of :mod:`host_sim.mujoco_sim`
(``NAME_step``, or ``NAME_track`` with ``shaped``, and ``NAME_force_to_setpoint``
feeding the attitude controller). The same C flies pygen's own nonlinear plant
through its ``[vehicle]`` model (``model = "quadrotor"``) on the same inputs, and
the metrics carry the largest deviation between the two. :func:`write_mjcf`
writes the model for MuJoCo's viewer.
"""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Callable

from host_sim.metrics import compute_metrics, deviation
from host_sim.mujoco_sim.flight import CSetpoint, MujocoVehicle, fly
from host_sim.mujoco_sim.model import TIMESTEP
from host_sim.plant_fast import nonlinear_plant
from host_sim.scenarios import Scenario, scenario_signals, scenario_steps
from host_sim.controllers import CController
from host_sim.simulate import simulate
from host_sim.track import CTrack, TrackAdapter
from pygen.analysis.closed_loop import SimRun
from pygen.analysis.shaped import shaped_metrics, with_shaper
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import DesignConfig
from pygen.core.errors import BuildError, ConfigError, shown
from pygen.core.output_dir import write_text_atomically
from pygen.design.pipeline import Design, run_design

__all__ = ["ENGINES", "check_mujoco_options", "OWN_MODEL", "MJCF_STAMP", "mujoco_vehicle", "simulate_design_mujoco", "prepare_mjcf", "write_mjcf"]

#: What a flight can be flown through: pygen's own C plant, or MuJoCo's rigid-body quadrotor.
ENGINES = ("pygen", "mujoco")

#: What the deviation of a MuJoCo flight is measured against.
OWN_MODEL = "pygen quadrotor model"
#: The comment every MJCF pygen writes carries (a file without it is not replaced without --force).
MJCF_STAMP = "written by pygen (host_sim.mujoco_sim.model)"


def mujoco_vehicle(cfg: DesignConfig, timestep: float = TIMESTEP) -> MujocoVehicle:
    """The MuJoCo vehicle of ``cfg``: its ``[plant]``, ``[vehicle]`` and ``[limits]``."""
    return MujocoVehicle(cfg.plant, cfg.vehicle, cfg.limits, timestep)


def check_mujoco_options(controller: str, plant: str, vehicle: str | None, arithmetic: str,
                         prefix: str = "") -> None:
    """Refuse the options that choose what MuJoCo replaces (its plant is the rigid body, its
    controller the generated C), one line each naming the option (``prefix`` ``"--"`` for
    the command's flags).

    Raises
    ------
    ConfigError
    """
    engine = f"{prefix}engine mujoco"
    if controller != "c":
        raise ConfigError(f"{engine} flies the generated C only ({prefix}controller c)")
    if plant != "nonlinear":
        raise ConfigError(f"{engine}: {prefix}plant does not apply (MuJoCo integrates the rigid bodies)")
    if vehicle not in (None, "quadrotor"):
        raise ConfigError(f"{engine}: the vehicle is MuJoCo's quadrotor ({prefix}vehicle quadrotor or none)")
    if arithmetic != "float32":
        raise ConfigError(f"{engine} needs float32 C (NAME_force_to_setpoint)")


def simulate_design_mujoco(cfg: DesignConfig, scenario: Scenario, shaped: bool = False, realisation: str = "modal",
                           log: Callable[[str], None] | None = None, timestep: float = TIMESTEP,
                           design: Design | None = None) -> SimRun:
    """Design ``cfg``, emit its C and fly ``scenario`` through MuJoCo and through pygen's vehicle model.

    Parameters
    ----------
    cfg : DesignConfig
    scenario : Scenario
    shaped : bool
        Fly ``NAME_track`` (the shaper of ``[reference]``, designed even when not enabled).
    realisation : str
        The C realisation (float32 arithmetic: ``NAME_force_to_setpoint`` needs it).
    log : callable, optional
        Called with the name of each stage.
    timestep : float
        MuJoCo's step [s].
    design : Design, optional
        ``cfg``'s design when already made (not designed again; with ``shaped`` it must
        have its shaper).

    Returns
    -------
    SimRun
        ``result`` the MuJoCo flight, ``reference`` pygen's nonlinear plant through the
        ``[vehicle]`` quadrotor model, the metrics with the deviation between them.
    """
    log = log or (lambda stage: None)
    if design is None or (shaped and design.shaper is None):
        cfg = with_shaper(cfg) if shaped else cfg
        log(f"designing (dt {cfg.discretisation.dt:g} s)")
        design = run_design(cfg)
    else:
        cfg = design.config
    log("emitting the C")
    code = generate(spec_from_design(design, name=cfg.target.name, realisation=realisation))
    setpoint = CSetpoint.from_code(code)
    dt = float(code.manifest.dt)
    signals = scenario_signals(scenario, dt)

    def controller():
        if shaped:
            adapter = TrackAdapter(CTrack.from_code(code), signals.reference, dt)
            adapter.reset()
            return adapter
        return CController.from_code(code)

    steps = scenario_steps(scenario, dt)
    log(f"flying the C through MuJoCo ({steps} periods)")
    result = fly(controller(), setpoint, mujoco_vehicle(cfg, timestep), scenario, signals=signals)
    log(f"flying the C through pygen's vehicle model ({steps} periods)")
    own = simulate(controller(), nonlinear_plant(cfg.plant, dataclasses.replace(cfg.vehicle, model="quadrotor")),
                   scenario, signals=signals)
    log("measuring")
    dev = dataclasses.replace(deviation(result, own), against=OWN_MODEL)
    return SimRun(result=result, reference=own, metrics=compute_metrics(result, cfg.plant, dev),
                  gamma=float(design.synthesis.gamma), shaped=shaped_metrics(result) if shaped else None)


def prepare_mjcf(path: str | os.PathLike, force: bool = False) -> Path:
    """Check a ``--mjcf FILE`` before any work: an existing file is replaced only when pygen
    wrote it (:data:`MJCF_STAMP`) or under ``force``.

    Raises
    ------
    BuildError
        An empty name, a directory, FIFO or device, a missing or unwritable folder, somebody else's file.
    """
    try:
        return _prepare_mjcf(path, force)
    except OSError as exc:  # e.g. a name too long for the filesystem
        raise BuildError(f"--mjcf {shown(os.fspath(path), 80)}: {exc.strerror or exc}") from None


def _prepare_mjcf(path: str | os.PathLike, force: bool) -> Path:
    """:func:`prepare_mjcf` without its catch of OSError."""
    text = os.fspath(path)
    if not text.strip() or "\x00" in text:
        raise BuildError("--mjcf: empty or malformed file name")
    target = Path(text)
    try:
        parent = target.resolve().parent
    except (OSError, RuntimeError) as exc:  # a symbolic link loop is a RuntimeError before Python 3.13
        raise BuildError(f"--mjcf: cannot resolve {target}: {exc}") from None
    if target.exists() and not target.is_file():  # a directory, or a FIFO or device: never read or replaced
        raise BuildError(f"--mjcf: {target} is {'a directory' if target.is_dir() else 'not a regular file'}")
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise BuildError(f"--mjcf: cannot write into {shown(str(parent), 80)}")
    if target.exists() and not force:
        try:
            ours = MJCF_STAMP in target.read_text(encoding="utf-8", errors="replace")[:400]
        except OSError as exc:
            raise BuildError(f"--mjcf: cannot read {target} ({exc.strerror or exc})") from None
        if not ours:
            raise BuildError(f"--mjcf: {target} exists and was not written by pygen; choose another name, "
                             "or pass --force to replace it")
    return target


def write_mjcf(cfg: DesignConfig, target: Path, timestep: float = TIMESTEP) -> None:
    """The MJCF model of ``cfg`` into ``target`` (from :func:`prepare_mjcf`), atomically."""
    try:
        write_text_atomically(target, mujoco_vehicle(cfg, timestep).mjcf())
    except OSError as exc:
        raise BuildError(f"--mjcf: cannot write {target} ({exc.strerror or exc})") from None
