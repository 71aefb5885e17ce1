"""``pygen sim``: closed-loop simulation of the generated C on the nonlinear plant.

Designs the controller (``--dt`` overrides ``discretisation.dt``), emits and
host-builds the C, runs a scenario and prints its metrics (or ``--json``).
With ``--controller c`` the float64 design is run as well and the largest
C-vs-float64 deviation is reported. ``--plot FILE.png`` draws the velocity and
load-angle traces (paper Figs. 6-9). A flight that diverges (the bounds of
:func:`pygen.analysis.closed_loop.divergence`) is an error: one line, exit code 2,
no metrics and no plot. A flight of more than :data:`~pygen.analysis.closed_loop.MAX_STEPS`
controller periods (duration / dt) is refused before any work, and one that takes long
(:data:`~pygen.analysis.closed_loop.SLOW_STEPS`) prints its stages on stderr; a shorter one that lasts
more than 5 s (a slow design) tells a terminal its stages. The work is
:func:`pygen.analysis.closed_loop.simulate_design`; with ``--engine mujoco`` it is
:func:`pygen.analysis.mujoco_flight.simulate_design_mujoco` (the rigid-body quadrotor of
``docs/mujoco.md``; ``--mjcf FILE`` writes its model for MuJoCo's viewer).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from host_sim.metrics import format_metrics, metrics_to_dict
from host_sim.plant_fast import PLANT_KINDS
from host_sim.scenarios import SCENARIOS, get_scenario, scenario_steps
from pygen.analysis.mujoco_flight import (ENGINES, check_mujoco_options, prepare_mjcf, simulate_design_mujoco,
                                         write_mjcf)
from pygen.analysis.closed_loop import (CONTROLLERS, MAX_STEPS, SLOW_STEPS, check_bounded, plot_result,
                                        simulate_design, with_dt)
from pygen.cli.arguments import add_config, add_json, bounded_steps, choice, seconds, seed
from pygen.cli.progress import StageLog
from pygen.analysis.shaped import format_shaped
from pygen.codegen.realise import REALISATIONS
from pygen.core.config import ARITHMETICS, VEHICLE_MODELS, load_config
from pygen.core.errors import ConfigError
from pygen.core.output_dir import prepare_output_png

__all__ = ["add_arguments", "run", "plot_result"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of ``pygen sim`` (values are checked in :func:`run`)."""
    add_config(p)
    p.add_argument("--scenario", default="paper", help=f"{', '.join(SCENARIOS)} (default: paper)")
    p.add_argument("--controller", default="c", help="c (generated C, host build) or float64 (default: c)")
    p.add_argument("--plant", default="nonlinear", help="nonlinear or linear (default: nonlinear)")
    p.add_argument("--vehicle", default=None,
                   help="ideal (the force acts at once) or quadrotor (attitude loop, motor lag, sensor delay, "
                        "noise and rate from the config's [vehicle]); default: the config's vehicle.model (ideal)")
    p.add_argument("--dt", metavar="SECONDS", default=None, help="controller period; overrides the config")
    p.add_argument("--realisation", default="modal", help=f"C realisation: {', '.join(REALISATIONS)} (default: modal)")
    p.add_argument("--arithmetic", default="float32",
                   help="float32 or q31: the C step's arithmetic (default: float32; q31 needs --realisation modal)")
    p.add_argument("--seed", default=None, help="override the scenario's random seed")
    add_json(p)
    p.add_argument("--plot", metavar="FILE.png", default=None, help="draw velocity and load-angle traces")
    p.add_argument("--force", action="store_true", help="let --plot replace a file pygen did not draw")
    p.add_argument("--shaped", action="store_true",
                   help="fly NAME_track: the reference shaper of [reference] (designed even when not enabled)")
    p.add_argument("--engine", default="pygen",
                   help="pygen (its own C plant) or mujoco (rigid-body quadrotor, rotors, attitude controller; "
                        "docs/mujoco.md) (default: pygen)")
    p.add_argument("--mjcf", metavar="FILE.xml", default=None,
                   help="with --engine mujoco: also write the MuJoCo model (python -m mujoco.viewer --mjcf FILE.xml)")


def run(args: argparse.Namespace) -> int:
    """Check the arguments, fly the scenario, print the metrics (and draw the plot)."""
    scenario = get_scenario(args.scenario)
    kind = choice(args.controller, CONTROLLERS, flag="--controller")
    plant_kind = choice(args.plant, PLANT_KINDS, flag="--plant")
    vehicle_model = None if args.vehicle is None else choice(args.vehicle, VEHICLE_MODELS, flag="--vehicle")
    realisation = choice(args.realisation, REALISATIONS, flag="--realisation")
    arithmetic = choice(args.arithmetic, ARITHMETICS, flag="--arithmetic")
    if arithmetic == "q31" and realisation != "modal":
        raise ConfigError(f"--arithmetic q31 needs --realisation modal, got {realisation!r}")
    if args.seed is not None:
        scenario = dataclasses.replace(scenario, seed=seed("--seed", args.seed))
    if args.plot is not None and not args.plot.lower().endswith(".png"):
        raise ConfigError(f"--plot: expected a .png file name, got {args.plot!r}")
    engine = choice(args.engine, ENGINES, flag="--engine")
    if engine == "mujoco":
        check_mujoco_options(kind, plant_kind, vehicle_model, arithmetic, prefix="--")
    elif args.mjcf is not None:
        raise ConfigError("--mjcf: needs --engine mujoco")
    plot_path = prepare_output_png(args.plot, force=args.force) if args.plot is not None else None
    mjcf_path = prepare_mjcf(args.mjcf, force=args.force) if args.mjcf is not None else None
    cfg = load_config(args.config)
    if args.dt is not None:
        cfg = with_dt(cfg, seconds("--dt", args.dt))
    dt = cfg.discretisation.dt
    steps = bounded_steps("--dt" if args.dt is not None else "discretisation.dt", dt, scenario.name,
                          scenario.duration, scenario_steps(scenario, dt), MAX_STEPS, "pygen sim")
    # a long flight always prints its stages; a short one tells a terminal, once it has lasted 5 s (a slow design)
    with StageLog("sim", quiet=steps < SLOW_STEPS) as log:
        if engine == "mujoco":
            if mjcf_path is not None:
                write_mjcf(cfg, mjcf_path)
            flight = simulate_design_mujoco(cfg, scenario, shaped=args.shaped, realisation=realisation, log=log)
        else:
            flight = simulate_design(cfg, scenario, kind, plant_kind, realisation, arithmetic, vehicle_model,
                                     shaped=args.shaped, log=log)
    check_bounded(flight)
    if plot_path is not None:
        plot_result(flight.result, plot_path, flight.reference if kind == "c" and engine == "pygen" else None)
    if args.json:
        out = metrics_to_dict(flight.metrics)
        out["realisation"] = realisation if kind == "c" else None
        out["arithmetic"] = arithmetic if kind == "c" else None
        out["gamma"] = flight.gamma
        out["engine"] = engine
        json.dump(out, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(format_metrics(flight.metrics))
        if flight.shaped is not None:
            print(format_shaped(flight.shaped))
        if args.plot is not None:
            print(f"  plot         {args.plot}")
        if args.mjcf is not None:
            print(f"  MJCF         {args.mjcf}")
    return 0
