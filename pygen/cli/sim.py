"""``pygen sim``: closed-loop simulation of the generated C on the nonlinear plant.

Designs the controller (``--dt`` overrides ``discretisation.dt``), emits and
host-builds the C, runs a scenario and prints its metrics (or ``--json``).
With ``--controller c`` the float64 design is run as well and the largest
C-vs-float64 deviation is reported. ``--plot FILE.png`` draws the velocity and
load-angle traces (paper Figs. 6-9).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

from host_sim.metrics import compute_metrics, deviation, format_metrics, metrics_to_dict
from host_sim.plant_fast import PLANT_KINDS, linear_plant, nonlinear_plant
from host_sim.scenarios import SCENARIOS, get_scenario
from host_sim.simulate import CController, DoubleController, simulate
from pygen.analysis.shaped import format_shaped, shaped_metrics, shaped_runs, with_shaper
from pygen.codegen.realise import REALISATIONS
from pygen.codegen.render import generate, spec_from_design
from pygen.core.config import ARITHMETICS, config_from_dict, config_to_dict, load_config
from pygen.core.errors import ConfigError, shown
from pygen.core.output_dir import PNG_SOFTWARE, prepare_output_png, write_output_png
from pygen.design.pipeline import run_design

__all__ = ["add_arguments", "run", "plot_result"]

_CONTROLLERS = ("c", "float64")


def add_arguments(p: argparse.ArgumentParser) -> None:
    # Values are checked in run() so bad input is one line and exit 2 (argparse prints usage).
    p.add_argument("--config", metavar="FILE", help="design TOML file (default: the paper's design)")

    p.add_argument("--scenario", default="paper", help=f"{', '.join(SCENARIOS)} (default: paper)")
    p.add_argument("--controller", default="c", help="c (generated C, host build) or float64 (default: c)")
    p.add_argument("--plant", default="nonlinear", help="nonlinear or linear (default: nonlinear)")
    p.add_argument("--dt", metavar="SECONDS", default=None, help="controller period; overrides the config")
    p.add_argument("--realisation", default="modal", help=f"C realisation: {', '.join(REALISATIONS)} (default: modal)")
    p.add_argument("--arithmetic", default="float32",
                   help="float32 or q31: the C step's arithmetic (default: float32; q31 needs --realisation modal)")
    p.add_argument("--seed", default=None, help="override the scenario's random seed")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--plot", metavar="FILE.png", default=None, help="draw velocity and load-angle traces")
    p.add_argument("--force", action="store_true", help="let --plot replace a file pygen did not draw")
    p.add_argument("--shaped", action="store_true",
                   help="fly NAME_track: the reference shaper of [reference] (designed even when not enabled)")


def _choice(flag: str, value: str, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ConfigError(f"{flag}: unknown value {value!r}; choose one of {', '.join(choices)}")
    return value


def _number(flag: str, text: str, kind: type) -> Any:
    try:
        value = kind(text)
    except ValueError:
        raise ConfigError(f"{flag}: expected a {'number' if kind is float else 'whole number'}, got {shown(text)}") from None
    if kind is float and not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{flag}: must be a positive number of seconds, got {shown(text)}")
    if kind is int and not 0 <= value < 2**128:  # numpy.random.SeedSequence's range
        raise ConfigError(f"{flag}: must be in [0, 2**128), got {shown(value)}")
    return value


def run(args: argparse.Namespace) -> int:

    scenario = get_scenario(args.scenario)
    kind = _choice("--controller", args.controller, _CONTROLLERS)
    plant_kind = _choice("--plant", args.plant, PLANT_KINDS)
    realisation = _choice("--realisation", args.realisation, REALISATIONS)
    arithmetic = _choice("--arithmetic", args.arithmetic, ARITHMETICS)
    if arithmetic == "q31" and realisation != "modal":
        raise ConfigError(f"--arithmetic q31 needs --realisation modal, got {realisation!r}")
    if args.seed is not None:
        scenario = dataclasses.replace(scenario, seed=_number("--seed", args.seed, int))
    if args.plot is not None and not args.plot.lower().endswith(".png"):
        raise ConfigError(f"--plot: expected a .png file name, got {args.plot!r}")
    plot_path = prepare_output_png(args.plot, force=args.force) if args.plot is not None else None
    cfg = load_config(args.config)
    if args.dt is not None:
        raw = config_to_dict(cfg)
        raw["discretisation"]["dt"] = _number("--dt", args.dt, float)
        cfg = config_from_dict(raw)
    cfg = with_shaper(cfg) if args.shaped else cfg
    design = run_design(cfg)
    plant = (
        nonlinear_plant(cfg.plant) if plant_kind == "nonlinear" else linear_plant(design.plant, cfg.plant)
    )
    code = generate(dataclasses.replace(spec_from_design(design, name=cfg.target.name, realisation=realisation),
                                        arithmetic=arithmetic))
    if args.shaped:  # NAME_track, against its float64 twin
        reference, result = shaped_runs(code, design, plant, scenario, kind)
    else:
        reference = simulate(DoubleController.from_code(code), plant, scenario)
        result = simulate(CController.from_code(code), plant, scenario) if kind == "c" else reference
    dev = deviation(result, reference) if kind == "c" else None
    metrics = compute_metrics(result, cfg.plant, dev)
    if plot_path is not None:
        plot_result(result, plot_path, reference if kind == "c" else None)
    if args.json:
        out = metrics_to_dict(metrics)
        out["realisation"] = realisation if kind == "c" else None
        out["arithmetic"] = arithmetic if kind == "c" else None
        out["gamma"] = float(design.synthesis.gamma)
        json.dump(out, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(format_metrics(metrics))
        if args.shaped:
            print(format_shaped(shaped_metrics(result)))
        if args.plot is not None:
            print(f"  plot         {args.plot}")
    return 0


def plot_result(result: Any, path: str | Path, reference: Any = None) -> None:
    """Velocity (with references) and load-angle traces, as in the paper's Figs. 6-9.

    The PNG is written beside ``path`` and renamed into place, stamped as pygen's
    (:func:`pygen.core.output_dir.prepare_output_png` replaces only such files).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    fig, (ax_v, ax_a) = plt.subplots(2, 1, figsize=(10, 7), sharex=True, constrained_layout=True)
    colors = ("tab:blue", "tab:orange", "tab:green")
    for i, axis in enumerate("xyz"):
        ax_v.plot(result.time, result.velocity[:, i], color=colors[i], label=f"$V_{axis}$")
        ax_v.plot(result.time, result.reference[:, i], color=colors[i], ls="--", lw=1,
                  label=f"$V_{{{axis}r}}$")
    ax_v.set_ylabel("velocity [m/s] (NED)")
    ax_v.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9)
    ax_v.grid(True, alpha=0.3)
    ang = result.angles_deg
    for j, label in enumerate((r"$\phi_L$", r"$\theta_L$")):
        ax_a.plot(result.time, ang[:, j], color=colors[j], label=label)
    if reference is not None:
        ref_ang = reference.angles_deg
        ax_a.plot(result.time, ref_ang[:, 0], color="k", ls=":", lw=1, label=r"$\phi_L$ float64")
        ax_a.plot(result.time, ref_ang[:, 1], color="grey", ls=":", lw=1, label=r"$\theta_L$ float64")
    ax_a.set_ylabel("load angle [deg]")
    ax_a.set_xlabel("time [s]")
    ax_a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9)
    ax_a.grid(True, alpha=0.3)
    fig.suptitle(
        f"scenario '{result.scenario.name}': {result.plant} plant, {result.controller} controller, "
        f"dt {result.dt:g} s"
    )
    try:
        write_output_png(Path(path), lambda tmp: fig.savefig(tmp, dpi=110, format="png",
                                                            metadata={"Software": PNG_SOFTWARE}))
    finally:
        plt.close(fig)
