"""One candidate's evaluation, stage by stage: what a ``pygen tune`` task runs on a worker.

:func:`evaluate_cheap` designs the candidate without its shaper (synthesis, reduction,
discretisation, the inner-loop check) and runs the corner check of
:func:`pygen.analysis.vehicle_corners.check_corners`: stability on every payload x vehicle
corner (a gate), extra delay, disk phase, decay and wind error. :func:`evaluate_full` then
designs the shaper (the LP, through the vehicle), emits and host-builds the C and flies it:
the paper pulses shaped on the nominal payload and on the 8 payload corners (as ``pygen sim
--vehicle quadrotor --shaped``), a 1 s gust at hover, and the quadrotor Monte Carlo of
``[specs] mc_samples`` samples (:func:`pygen.analysis.robustness.fly_samples`; payload drawn
from the ``[reference]`` ranges, the vehicle from the ``[specs]`` ranges: for the defaults, the
draws of ``pygen report``). Every flight is
the generated C stepping a C plant; Python only loops over flights.

Everything is a pure function of the config and the candidate (one BLAS thread per worker), so
any worker returns the same figures.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from host_sim.plant_fast import nonlinear_plant
from host_sim.scenarios import ForceStep, Scenario, get_scenario
from host_sim.controllers import CController
from host_sim.simulate import simulate
from host_sim.track import CTrack
from pygen.analysis.closed_loop import divergence
from pygen.analysis.robustness import draw_samples, fly_samples
from pygen.analysis.shaped import run_shaped, shaped_metrics
from pygen.analysis.tune.candidates import Candidate
from pygen.analysis.vehicle_corners import check_corners
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import DesignConfig
from pygen.core.errors import PygenError, one_line
from pygen.design.pipeline import Design, run_design
from pygen.design.shaper import box_corners

__all__ = ["Evaluation", "evaluate_cheap", "evaluate_full", "evaluate", "GUST", "GUST_AFTER", "MC_SEED"]

#: A 1 N force in x for 1 s from 5 s at hover; the swing is read from :data:`GUST_AFTER` s after it ends.
GUST = Scenario(name="gust 1 s", duration=20.0, steps=(ForceStep(0, 1.0, 5.0), ForceStep(0, -1.0, 6.0)))
GUST_AFTER = 4.0
#: The Monte Carlo draws of every candidate (common random numbers: candidates compare sample by sample).
MC_SEED = 0


@dataclass(frozen=True)
class Evaluation:
    """What one candidate measured.

    Attributes
    ----------
    candidate : Candidate
    stage : str
        The last stage it reached: ``"rejected"`` (the design failed or a corner is unstable),
        ``"cheap"`` or ``"full"``.
    figures : dict
        ``[specs]`` key -> the figure measured for it.
    reason : str
        Why it was rejected, or why the full stage failed ("" otherwise).
    stable_corners, corners : int
        Of the corner check (0, 0 when the design failed).
    largest_radius : float
        Largest |z| over the corners (``inf`` when the design failed): how far from stable.
    seconds : dict
        Stage -> wall seconds of this evaluation on its worker (compilers included) (``design``, ``corners``, ``shaper``, ``flights``,
        ``monte carlo``).
    """

    candidate: Candidate
    stage: str
    figures: dict[str, float] = field(default_factory=dict)
    reason: str = ""
    stable_corners: int = 0
    corners: int = 0
    seconds: dict[str, float] = field(default_factory=dict)
    largest_radius: float = math.inf


_FLOWN = ("max_swing_deg", "max_corner_swing_deg", "max_rise_s", "max_residual_deg", "max_overshoot",
          "max_gust_swing_deg")


def _without_shaper(cfg: DesignConfig) -> DesignConfig:
    return dataclasses.replace(cfg, reference=dataclasses.replace(cfg.reference, enabled=False))


def evaluate_cheap(cfg: DesignConfig, candidate: Candidate) -> tuple[Evaluation, Design | None]:
    """The candidate's design (no shaper) and corner check.

    Parameters
    ----------
    cfg : DesignConfig
        The candidate's config (:meth:`Candidate.apply`).
    candidate : Candidate

    Returns
    -------
    (Evaluation, Design or None)
        Stage ``cheap``, or ``rejected`` (no design when it failed).
    """
    seconds: dict[str, float] = {}
    t = time.perf_counter()
    try:
        design = run_design(_without_shaper(cfg))
    except PygenError as exc:
        return Evaluation(candidate, "rejected", reason=one_line(f"design: {exc}", 200),
                          seconds={"design": time.perf_counter() - t}), None
    seconds["design"] = time.perf_counter() - t
    t = time.perf_counter()
    c = check_corners(cfg, design.discrete.sys, design.discrete.dt)
    seconds["corners"] = time.perf_counter() - t
    figures = {"min_extra_delay_xy": min(c.extra_delay["x"], c.extra_delay["y"]),
               "min_extra_delay_z": c.extra_delay["z"],
               "min_disk_phase_deg": min(c.disk_phase_deg.values()),
               "min_decay": min(c.decay.values()),
               "max_wind_error": c.wind_error}
    if c.stable_corners < c.corners:
        return Evaluation(candidate, "rejected", figures,
                          f"unstable on {c.corners - c.stable_corners} of {c.corners} payload x vehicle corners "
                          f"(largest |z| {c.largest_radius:.6f})", c.stable_corners, c.corners, seconds,
                          c.largest_radius), design
    return Evaluation(candidate, "cheap", figures, "", c.stable_corners, c.corners, seconds, c.largest_radius), design


def _shaped_figures(cfg: DesignConfig, design: Design, code) -> dict[str, float]:
    """Nominal and corner shaped flights of the paper pulses through the vehicle."""
    track = CTrack.from_code(code)
    v = dataclasses.replace(cfg.vehicle, model="quadrotor")
    nominal = shaped_metrics(run_shaped(code, cfg.plant, track=track, plant=nonlinear_plant(cfg.plant, v)))
    r = cfg.reference
    corner_swing = 0.0
    for p in box_corners(cfg.plant, r.m_L_range, r.L_range, r.d_factor_range):
        pulses = shaped_metrics(run_shaped(code, p, track=track, plant=nonlinear_plant(p, v)))
        corner_swing = max(corner_swing, max(q.peak_swing_deg for q in pulses))
    return {"max_swing_deg": max(q.peak_swing_deg for q in nominal),
            "max_corner_swing_deg": corner_swing,
            "max_rise_s": max(q.rise_s for q in nominal),
            "max_residual_deg": max(q.residual_deg[0] for q in nominal),
            "max_overshoot": max(q.overshoot for q in nominal)}


def _gust_swing(cfg: DesignConfig, code) -> float:
    """Largest |swing| [deg] from :data:`GUST_AFTER` s after the 1 s gust ends (inf: diverged)."""
    v = dataclasses.replace(cfg.vehicle, model="quadrotor")
    result = simulate(CController.from_code(code), nonlinear_plant(cfg.plant, v), GUST)
    if divergence(result):
        return math.inf
    end = max(s.start for s in GUST.steps)
    late = result.time >= end + GUST_AFTER - 1e-9
    return float(np.abs(result.angles_deg[late]).max())


def evaluate_full(cfg: DesignConfig, cheap: Evaluation) -> Evaluation:
    """The expensive stage of a candidate that passed :func:`evaluate_cheap`.

    Parameters
    ----------
    cfg : DesignConfig
        The candidate's config.
    cheap : Evaluation
        Its cheap stage (stage ``cheap``).

    Returns
    -------
    Evaluation
        Stage ``full`` with every figure; when the shaper LP is infeasible, the shaped figures are
        ``inf`` (not met) and ``reason`` says why. With ``[reference] enabled = false`` the shaped
        requirements are not measured.
    """
    seconds = dict(cheap.seconds)
    figures = dict(cheap.figures)
    reason = ""
    t = time.perf_counter()
    shaped = cfg.reference.enabled
    try:
        design = run_design(cfg)
    except PygenError as exc:  # the LP finds no shaper within the budgets
        reason = one_line(f"shaper: {exc}", 200)
        design = run_design(_without_shaper(cfg))
        shaped = False
        figures.update({k: math.inf for k in _FLOWN[:5]})
    seconds["shaper"] = time.perf_counter() - t
    t = time.perf_counter()
    code = generate(spec_from_design(design))
    try:
        if shaped:
            figures.update(_shaped_figures(cfg, design, code))
        figures["max_gust_swing_deg"] = _gust_swing(cfg, code)
    except PygenError as exc:  # a flight the simulator refuses to go on with (it diverged)
        reason = reason or one_line(f"flight: {exc}", 200)
        figures.update({k: math.inf for k in _FLOWN if k in figures or shaped or k == "max_gust_swing_deg"})
    seconds["flights"] = time.perf_counter() - t
    t = time.perf_counter()
    vehicle = dataclasses.replace(cfg.vehicle, model="quadrotor")
    r, sp = cfg.reference, cfg.specs
    samples = draw_samples(sp.mc_samples, MC_SEED, cfg.plant,
                           {"m_L": r.m_L_range, "L": r.L_range, "d_factor": r.d_factor_range},
                           {"attitude_bandwidth": sp.attitude_bandwidth_range, "motor_tau": sp.motor_tau_range,
                            "delay": sp.delay_range})
    mc = fly_samples(code, design.discrete, cfg.plant, samples, vehicle, get_scenario("wind"), MC_SEED)
    figures["min_tracking_fraction"] = mc.fraction_tracking
    if mc.fraction_stable < 1.0:
        reason = reason or f"Monte Carlo: {1 - mc.fraction_stable:.1%} of the samples unstable"
    seconds["monte carlo"] = time.perf_counter() - t
    return dataclasses.replace(cheap, stage="full", figures=figures, reason=reason, seconds=seconds)


def evaluate(cfg: DesignConfig, candidate: Candidate, full: bool) -> Evaluation:
    """:func:`evaluate_cheap`, then :func:`evaluate_full` when ``full`` and the cheap stage passed."""
    cheap, _ = evaluate_cheap(cfg, candidate)
    if not full or cheap.stage != "cheap":
        return cheap
    return evaluate_full(cfg, cheap)
