"""The measurements behind "why the numbers differ" (report section 3), as plain data.

Each function measures one candidate reason for a gap between the paper and
pygen: the gamma's sensitivity to the shift and the weight-pole cap, the
linearisation point, the reduction and discretisation, the x/y symmetry of
the reduced controller and the loop's speed. :func:`differences_data`
gathers them into the ``differences`` entry of ``report.json``;
:mod:`~pygen.analysis.report.prose_differences` writes the text.

Controllers sampled here use :func:`pygen.design.discretise.sample_controller`,
the project's sampling with the design's own method, dt and prewarp.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from host_sim.metrics import compute_metrics
from host_sim.plant_fast import linear_plant, nonlinear_plant
from host_sim.reference import Float64Reference
from host_sim.scenarios import get_scenario
from host_sim.controllers import Float64Controller
from host_sim.simulate import simulate
from pygen.analysis.frequency import db, frequency_grid, loop_response, singular_values
from pygen.analysis.lqr import rise_time
from pygen.analysis.report.study import Runs, Study, pulse, swing, variant, zero_thrust_plant
from pygen.core.config import DesignConfig
from pygen.core.errors import DesignError
from pygen.core.linearise import LinearPlant
from pygen.core.ss import SS, ss_freqresp
from pygen.design.discretise import sample_controller
from pygen.design.pipeline import Design, run_design
from pygen.design.synthesis import generalised_plant, synthesise
from pygen.design.weights import build_weights

__all__ = [
    "THETA_TIME", "gamma_sensitivity", "gamma_linearisation", "zero_thrust_loop", "reduction_effect",
    "xy_symmetry", "speed", "differences_data",
]

#: s: when the paper's linear-model swing plateau is read (the vx pulse is still on).
THETA_TIME = 34.9


def gamma_sensitivity(cfg: DesignConfig) -> dict[str, float | str]:
    """Gamma of the whole design with the shift and the weight-pole cap 10x either way
    (``"fails (reason)"`` where that design fails)."""
    s = cfg.synthesis
    sens: dict[str, float | str] = {}
    for label, raw in ((f"shift {s.shift * 0.1:g}", {"shift": s.shift * 0.1}),
                       (f"shift {s.shift * 10:g}", {"shift": s.shift * 10}),
                       (f"pole cap {s.max_weight_pole * 0.1:g}", {"max_weight_pole": s.max_weight_pole * 0.1}),
                       (f"pole cap {s.max_weight_pole * 10:g}", {"max_weight_pole": s.max_weight_pole * 10})):
        try:
            sens[label] = run_design(variant(cfg, synthesis=raw)).synthesis.gamma
        except DesignError as exc:
            sens[label] = f"fails ({exc})"
    return sens


def gamma_linearisation(cfg: DesignConfig, main: Design) -> tuple[dict[str, float], LinearPlant, SS]:
    """One coupled synthesis at hover and one at zero thrust (same routine for both).

    Returns
    -------
    gammas : dict
        ``{"hover": gamma, "zero_thrust": gamma}``.
    plant : LinearPlant
        The zero-thrust model (:func:`~pygen.analysis.report.study.zero_thrust_plant`).
    controller : SS
        Its full-order continuous controller.
    """
    s = cfg.synthesis
    weights = build_weights(cfg.weights, s.max_weight_pole)
    p0 = zero_thrust_plant(cfg.plant)
    syn0 = synthesise(generalised_plant(p0, weights, s), s)
    hover = synthesise(generalised_plant(main.plant, weights, s), s).gamma
    return {"hover": hover, "zero_thrust": syn0.gamma}, p0, syn0.controller


def _float64_loop(K: SS, dt: float, trim: np.ndarray) -> Float64Controller:
    return Float64Controller(inner=Float64Reference(K.A, K.B, K.C, K.D, np.asarray(trim)), dt=dt)


def zero_thrust_loop(cfg: DesignConfig, main: Design, p0: LinearPlant, K0: SS) -> dict[str, float]:
    """The zero-thrust model in closed loop with its own full-order controller, sampled
    like the main design (a 7-state reduction fails there: the swing modes at s = 0 are
    unobservable from velocity), on the paper's pulses."""
    Kd = sample_controller(K0, main.config.discretisation)
    r0 = simulate(_float64_loop(Kd, main.discrete.dt, p0.trim_force), linear_plant(p0, cfg.plant),
                  get_scenario("paper"))
    m0 = compute_metrics(r0, cfg.plant)
    k_end = int(np.searchsorted(r0.time, THETA_TIME))
    return {
        "stiffness_hover": float(main.plant.A[5, 0]), "stiffness_zero": float(p0.A[5, 0]),
        "peak_theta": m0.angles[1].peak_deg, "theta_at_34_9": float(r0.angles_deg[k_end, 1]),
        "peak_phi": m0.angles[0].peak_deg,
    }


def reduction_effect(cfg: DesignConfig, main: Design) -> dict[str, float]:
    """Full-order controller (same method and dt) vs the reduced one, float64, no limits,
    nonlinear plant, paper pulses; and the largest gap in sigma_max(S) up to 0.3 x Nyquist."""
    scenario = get_scenario("paper")
    Kf = sample_controller(main.synthesis.controller, main.config.discretisation)
    mf = compute_metrics(simulate(_float64_loop(Kf, main.discrete.dt, main.plant.trim_force),
                                  nonlinear_plant(cfg.plant), scenario), cfg.plant)
    mr = compute_metrics(simulate(Float64Controller.from_design(main), nonlinear_plant(cfg.plant), scenario), cfg.plant)
    w = frequency_grid(1e-3, 0.3 * math.pi / main.discrete.dt, 400)
    full = loop_response(main.plant, main.synthesis.controller, w)
    disc = loop_response(main.plant, main.discrete.sys, w, main.discrete.dt)
    dS = float(np.max(np.abs(db(singular_values(full.S)[:, 0]) - db(singular_values(disc.S)[:, 0]))))
    return {"swing_full": swing(mf), "swing_reduced": swing(mr), "max_dS_db": dS, "w_max": float(w[-1])}


def xy_symmetry(main: Design) -> tuple[list[float], list[float] | None]:
    """The reduced controller's x and y diagonal gains at 100 rad/s [dB], and the Hankel
    singular values either side of the cut (None when nothing was cut)."""
    K100 = ss_freqresp(main.reduction.controller, np.array([100.0]))[0]
    hsv = main.reduction.hankel_singular_values
    n_red = main.reduction.controller.nstates
    cut = [float(hsv[n_red - 1]), float(hsv[n_red])] if len(hsv) > n_red else None
    return [float(db(K100[0, 0])), float(db(K100[1, 1]))], cut


def speed(study: Study, runs: Runs) -> dict[str, Any]:
    """vz rise and settling (main preset, linear plant, limits off) and each preset's
    largest overshoot over all its runs."""
    lin_off = runs.by_preset[(study.presets[0], False, "linear")]
    return {
        "rise_vz_off": rise_time(lin_off[0].time, lin_off[0].velocity[:, 2], 15.0, 5.0),
        "settle_vz_off": pulse(lin_off[1], "z").settling_time,
        "max_overshoot": {p: max(max(q.overshoot for q in m.pulses) for (pp, _, _), (_, m) in runs.by_preset.items()
                                 if pp == p) for p in study.presets},
    }


def differences_data(study: Study, runs: Runs) -> dict[str, Any]:
    """Every measurement above, as the ``differences`` entry of ``report.json``."""
    cfg = study.cfg
    main = study.designs["main"]
    facts: dict[str, Any] = {"gamma_sensitivity": gamma_sensitivity(cfg)}
    facts["gamma_linearisation"], p0, K0 = gamma_linearisation(cfg, main)
    facts["zero_thrust"] = zero_thrust_loop(cfg, main, p0, K0)
    lin_off = runs.by_preset[(study.presets[0], False, "linear")][0]
    k_end = int(np.searchsorted(lin_off.time, THETA_TIME))
    facts["hover_linear_theta_at_34_9"] = float(lin_off.angles_deg[k_end, 1])
    facts["reduction"] = reduction_effect(cfg, main)
    facts["reduced_xy_gain_100"], facts["hsv_cut"] = xy_symmetry(main)
    facts.update(speed(study, runs))
    return facts

