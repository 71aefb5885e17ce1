"""One closed-loop flight of a design's generated C, with its float64 twin, and its plot.

:func:`simulate_design` is ``pygen sim``'s work and :func:`fly_design` that of
``pygen.simulate`` (the same flight of a finished design): emit and host-build
the C, fly a scenario on the linear or nonlinear plant and measure it
(:func:`host_sim.metrics.compute_metrics`), with the float64 design flown on
the same inputs for the C-vs-float64 deviation. :func:`plot_result` draws the
traces as the paper's Figs. 6-9 do. :func:`divergence` says whether a flight
left the bounds of the Monte Carlo's stability rule (a diverged flight is an
error, not metrics).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from host_sim.metrics import Metrics, compute_metrics, deviation
from host_sim.plant_fast import linear_plant, nonlinear_plant
from host_sim.scenarios import Scenario, scenario_steps
from host_sim.controllers import CController, Float64Controller
from host_sim.simulate import SimResult, SimulationError, simulate
from pygen.analysis.robustness import MAX_ANGLE_DEG, MAX_SPEED
from pygen.analysis.shaped import ShapedPulse, shaped_metrics, shaped_runs, with_shaper
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import DesignConfig, config_from_dict, config_to_dict
from pygen.core.errors import ConfigError
from pygen import __version__
from pygen.core.output_dir import write_output_png
from pygen.design.pipeline import Design, run_design

__all__ = ["CONTROLLERS", "MAX_STEPS", "SLOW_STEPS", "SimRun", "with_dt", "simulate_design", "fly_design",
           "divergence", "check_bounded", "draw_flight", "plot_result"]

#: What ``pygen sim --controller`` flies: the generated C (host build) or the float64 design.
CONTROLLERS = ("c", "float64")
#: Most controller periods one flight may have: the 60 s scenarios at 60 us. The float64 twin steps
#: in Python (about 65 us a period here), so this is over a minute and close to 1 GB of traces.
MAX_STEPS = 1_000_000
#: From this many periods a flight takes more than about 5 s (the design's 3 s included).
SLOW_STEPS = 30_000


@dataclass(frozen=True)
class SimRun:
    """One flight: the flown run, the float64 run on the same scenario, the metrics
    (with the C-vs-float64 deviation when the C flew) and the design's gamma."""

    result: SimResult
    reference: SimResult  # the float64 design (shaped too when the flight was)
    metrics: Metrics
    gamma: float
    shaped: list[ShapedPulse] | None = None  # swing, rise and residual per x/y pulse of a shaped flight

    def arrays(self) -> dict[str, np.ndarray]:
        """The flight's traces, one row per controller period, as named 1-D float arrays.

        ``t`` [s]; ``vx vy vz`` and their references ``rx ry rz`` [m/s]; the load angles
        ``phi_L theta_L`` [deg] (with ``phi_L_float64 theta_L_float64``, the float64 twin's, when
        the C flew); the controller's force ``fx fy fz`` [N]; ``status`` (0 = normal) when the
        controller reports one.
        """
        r = self.result
        out = {"t": r.time}
        out.update({f"v{a}": r.velocity[:, i] for i, a in enumerate("xyz")})
        out.update({f"r{a}": r.reference[:, i] for i, a in enumerate("xyz")})
        out.update({"phi_L": r.angles_deg[:, 0], "theta_L": r.angles_deg[:, 1]})
        if self.reference is not r:
            out.update({"phi_L_float64": self.reference.angles_deg[:, 0],
                        "theta_L_float64": self.reference.angles_deg[:, 1]})
        out.update({f"f{a}": r.force[:, i] for i, a in enumerate("xyz")})
        if r.status is not None:
            out["status"] = np.asarray(r.status, float)
        return {k: np.array(v, dtype=float) for k, v in out.items()}

    def to_dataframe(self) -> Any:
        """:meth:`arrays` as a ``pandas.DataFrame`` indexed by ``t``.

        Raises
        ------
        ConfigError
            When pandas is not installed (``pip install pandas``).
        """
        try:
            import pandas as pd
        except ImportError:
            raise ConfigError("to_dataframe needs pandas (pip install pandas); arrays() gives the same "
                              "columns as numpy arrays") from None
        columns = self.arrays()
        return pd.DataFrame(columns).set_index("t")

    def plot(self) -> Any:
        """Velocity and load-angle traces (paper Figs. 6-9) in a new pyplot figure, returned.

        The float64 twin's load angles are drawn dotted when the C flew.
        """
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(10, 7), layout="constrained")
        draw_flight(fig, self.result, self.reference if self.reference is not self.result else None)
        return fig


def with_dt(cfg: DesignConfig, dt: float) -> DesignConfig:
    """``cfg`` with ``discretisation.dt`` replaced (and the whole config validated again)."""
    raw = config_to_dict(cfg)
    raw["discretisation"]["dt"] = dt
    return config_from_dict(raw)


def simulate_design(cfg: DesignConfig, scenario: Scenario, controller: str = "c", plant_kind: str = "nonlinear",
                    realisation: str = "modal", arithmetic: str = "float32", vehicle_model: str | None = None,
                    shaped: bool = False, log: Callable[[str], None] | None = None) -> SimRun:
    """Design ``cfg``, emit its C and fly ``scenario`` in closed loop (:func:`fly_design` of the design).

    Parameters
    ----------
    cfg : DesignConfig
        The design.
    scenario : Scenario
        What to fly (:mod:`host_sim.scenarios`).
    controller : {"c", "float64"}
        Fly the generated C (host build) or the float64 design only.
    plant_kind : {"nonlinear", "linear"}
        The simulated plant.
    realisation, arithmetic : str
        The C realisation and step arithmetic (``float32`` or ``q31``).
    vehicle_model : {"ideal", "quadrotor"}, optional
        Overrides the config's ``vehicle.model`` (its other ``[vehicle]`` values stay).
    shaped : bool
        Fly ``NAME_track`` (the reference shaper of ``[reference]``, designed even when not
        enabled) against its float64 twin, instead of ``NAME_step``.
    log : callable, optional
        Called with the name of each stage as it starts (design, C, each flight).

    Returns
    -------
    SimRun
        The flown run, the float64 run and the metrics.
    """
    log = log or (lambda stage: None)
    cfg = with_shaper(cfg) if shaped else cfg
    log(f"designing (dt {cfg.discretisation.dt:g} s)")
    return fly_design(run_design(cfg), scenario, controller, plant_kind, realisation, arithmetic, vehicle_model,
                      shaped, log)


def fly_design(design: Design, scenario: Scenario, controller: str = "c", plant_kind: str = "nonlinear",
               realisation: str = "modal", arithmetic: str = "float32", vehicle_model: str | None = None,
               shaped: bool = False, log: Callable[[str], None] | None = None) -> SimRun:
    """Emit the C of a finished ``design`` and fly ``scenario`` in closed loop.

    The parameters are those of :func:`simulate_design`, with the design instead of its
    config; ``shaped`` needs a design with a shaper (``[reference] enabled``).

    Returns
    -------
    SimRun
        The flown run, the float64 run and the metrics.

    Raises
    ------
    ConfigError
        ``shaped`` for a design without a shaper.
    """
    log = log or (lambda stage: None)
    cfg = design.config
    if shaped and design.shaper is None:
        raise ConfigError("a shaped flight needs a design with a reference shaper: design it with "
                          "[reference] enabled = true")
    vehicle = cfg.vehicle if vehicle_model is None else dataclasses.replace(cfg.vehicle, model=vehicle_model)
    plant = (nonlinear_plant(cfg.plant, vehicle) if plant_kind == "nonlinear"
             else linear_plant(design.plant, cfg.plant, vehicle))
    log("emitting the C")
    code = generate(dataclasses.replace(spec_from_design(design, name=cfg.target.name, realisation=realisation),
                                        arithmetic=arithmetic))
    steps = scenario_steps(scenario, design.discrete.dt)
    if shaped:
        log(f"flying the shaped loop ({steps} steps)")
        reference, result = shaped_runs(code, design, plant, scenario, controller)
    else:
        log(f"flying the float64 design ({steps} steps)")
        reference = simulate(Float64Controller.from_code(code), plant, scenario)
        if controller == "c":
            log(f"building and flying the C ({steps} steps)")
        result = simulate(CController.from_code(code), plant, scenario) if controller == "c" else reference
    log("measuring")
    dev = deviation(result, reference) if controller == "c" else None
    return SimRun(result=result, reference=reference, metrics=compute_metrics(result, cfg.plant, dev),
                  gamma=float(design.synthesis.gamma), shaped=shaped_metrics(result) if shaped else None)


def divergence(result: SimResult) -> str:
    """Why the flight ``result`` diverged, or ``""`` when it stayed bounded.

    The bounds are those of the Monte Carlo's stability rule
    (:data:`pygen.analysis.robustness.STABILITY_RULE`): finite states, load angles below
    ``MAX_ANGLE_DEG``, velocities below ``MAX_SPEED``, and a controller that never
    reports ``FAULT`` or ``STATE_RESET``. The first bound broken is named, with its time.

    Parameters
    ----------
    result : SimResult
        One flight.

    Returns
    -------
    str
        E.g. ``"at t = 15.29 s: load angle theta_L 80.1 deg (bound 80 deg)"``; empty when bounded.
    """
    found: list[tuple[int, str]] = []
    finite = np.isfinite(result.state).all(axis=1)
    if not finite.all():
        found.append((int(np.argmin(finite)), "the plant state is no longer finite"))
    with np.errstate(invalid="ignore"):
        angles, speeds = np.abs(result.angles_deg), np.abs(result.velocity)
        for j, name in enumerate(("phi_L", "theta_L")):
            over = np.flatnonzero(angles[:, j] >= MAX_ANGLE_DEG)
            if over.size:
                found.append((int(over[0]), f"load angle {name} {angles[over[0], j]:.1f} deg "
                                            f"(bound {MAX_ANGLE_DEG:g} deg)"))
        for i, axis in enumerate("xyz"):
            over = np.flatnonzero(speeds[:, i] >= MAX_SPEED)
            if over.size:
                found.append((int(over[0]), f"|v{axis}| {speeds[over[0], i]:.1f} m/s (bound {MAX_SPEED:g} m/s)"))
    if result.status is not None:
        for code, name in result.status_names.items():
            hit = np.flatnonzero(result.status == code) if name in ("FAULT", "STATE_RESET") else ()
            if len(hit):
                found.append((int(hit[0]), f"the controller reported {name}"))
    if not found:
        return ""
    k, what = min(found)
    return f"at t = {result.time[k]:.6g} s: {what}"


def check_bounded(run: SimRun) -> None:
    """Refuse a diverged flight (:func:`divergence`): a diverged flight has no metrics.

    Raises
    ------
    SimulationError
        One line naming the first bound broken and when.
    """
    diverged = divergence(run.result)
    if diverged:
        raise SimulationError(f"the closed loop diverged {diverged}; a diverged flight has no metrics "
                              f"(see pygen design for the loop's margins)")


def draw_flight(fig: Any, result: Any, reference: Any = None) -> None:
    """Draw the velocity (with references) and load-angle traces of ``result`` on ``fig``
    (a matplotlib ``Figure``), as in the paper's Figs. 6-9.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        An empty figure.
    result : SimResult
        The run to draw.
    reference : SimResult, optional
        A float64 run whose load angles are drawn dotted beside the result's.
    """
    ax_v, ax_a = fig.subplots(2, 1, sharex=True)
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


def plot_result(result: Any, path: str | Path, reference: Any = None) -> None:
    """Velocity (with references) and load-angle traces, as in the paper's Figs. 6-9.

    The PNG is written beside ``path``, renamed into place and listed as pygen's
    (:func:`pygen.core.output_dir.write_output_png`); its ``Software`` text names pygen.

    Parameters
    ----------
    result : SimResult
        The run to draw.
    path : str or Path
        The ``.png`` file.
    reference : SimResult, optional
        A float64 run whose load angles are drawn dotted beside the result's.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(10, 7), layout="constrained")
    draw_flight(fig, result, reference)
    try:
        write_output_png(Path(path), lambda tmp: fig.savefig(tmp, dpi=110, format="png",
                                                            metadata={"Software": f"pygen {__version__}"}))
    finally:
        plt.close(fig)
