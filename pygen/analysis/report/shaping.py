"""Report section 7: trading speed for swing (issue 12): swing vs rise time on the paper pulse.

:func:`transfer_bound` is the physical limit: the least peak swing any
open-loop force profile within the lateral force limit can keep on a 5 m/s
transfer that ends at rest, for a given vx 10-90 % rise (one LP per rise on
the sampled linear model). :func:`shaping_data` places against it the
H-infinity 1-DOF loop (C, nonlinear plant, limits on), the same loop with the
default reference shaper (``NAME_track`` of the C, nonlinear) and with shapers
designed for the nominal plant at several budgets (linear model), the LQR
baseline tuned to the 1-DOF rise (nonlinear) and the LQR with the same shaper
LP designed against its loop (linear model), and the paper's quoted swing
(it quotes no rise time). Over the Monte Carlo ranges it flies the default
shaper and the ``robust`` preset of ``[reference]`` (the swing over the ranges
bounded, the rise minimised), and places them against
:func:`pygen.analysis.swing_bound.robust_transfer_bound`, the least nominal rise
a shaper in front of an ideal (stiff) velocity loop can have with the swing
bounded on the corners of the ranges, and
:func:`pygen.analysis.swing_bound.fraction_bound`, the same for the issue's
criterion (95 % of the flown plants within the budget). :func:`shaping_prose` and
:func:`shaping_figure` write and draw it.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linprog

from host_sim.plant_fast import linear_plant, nonlinear_plant
from host_sim.scenarios import get_scenario
from host_sim.controllers import CController
from host_sim.simulate import simulate
from pygen.analysis.lqr import StateFeedback, rise_time, simulate_state_feedback, tune_lqr
from pygen.analysis.report.document import Doc, fmt
from pygen.analysis.report.paper import PAPER
from pygen.analysis.report.study import Study
from pygen.analysis.shaped import run_shaped, shaped_metrics, shaped_monte_carlo, shaped_plants, with_shaper
from pygen.analysis.swing_bound import force_responses, fraction_bound, least_rise_text, robust_transfer_bound
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import REFERENCE_PRESETS
from pygen.core.errors import DesignError
from pygen.core.model import PlantParams
from pygen.design.shaper import (ShaperSpec, box_corners, design_shaper, lateral_force_limit, loop_responses, shaped_step,
                                 spec_from_config, state_feedback_responses)

__all__ = ["transfer_bound", "ShapingData", "shaping_data", "shaping_prose", "shaping_figure", "BUDGETS"]

#: deg: the nominal-plant swing budgets of the H-infinity + shaper curve.
BUDGETS = (10.0, 12.5, 15.0, 20.0)
#: s: the rises the bound curve is computed at.
BOUND_RISES = (0.9, 1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.7, 1.9, 2.1, 2.4)
_STEP = 5.0  # m/s, the paper pulse
#: s: the period of the robust bound's LPs (16.5 deg on the corners: 1.70 s at 20 and 50 ms, 1.68 at 40 ms).
ROBUST_BOUND_DT = 0.05
#: s: how long the vehicle may creep below 10 % of the step before the rise, for the robust bound:
#: the nominal bound's 0.2 s, and a long creep that the 10-90 % rise does not count.
ROBUST_BOUND_CREEP = (0.2, 1.0)
#: The issue's criterion: this fraction of the flown plants within ``max_swing_off_nominal_deg``.
ROBUST_FRACTION = 0.95
#: s: the issue's nominal rise target and its rise over the ranges (with ROBUST_FRACTION and the budgets).
ISSUE_NOMINAL_RISE_S, ISSUE_RISE_OVER_RANGES_S = 1.55, 1.8


def transfer_bound(params: PlantParams, lateral_limit: float, dt: float, rise_s: float, step: float = _STEP,
                   pre: int = 20, settle: float = 2.0) -> dict[str, Any]:
    """The least peak swing of an x transfer of ``step`` m/s with a 10-90 % rise of at most ``rise_s``.

    LP over the force held per period ``f[k]``, ``|f| <= lateral_limit``, on the
    ZOH linear model: ``v <= 0.1 step`` for the first ``pre`` samples, ``v >= 0.9
    step`` from ``pre + rise_s / dt`` on, and the state at rest (``v = step``, no
    swing, no swing rate) ``settle`` s later, after which no force is needed;
    minimised: the largest ``|theta_L|`` at the samples.

    Returns
    -------
    dict
        ``rise_s``, ``swing_deg`` (the bound) and ``force`` (the optimal profile, N).
    """
    n_rise = int(round(rise_s / dt))
    N = pre + n_rise + int(round(settle / dt))
    X = force_responses(params, dt, N)  # X[k] @ f: the state at sample k
    v, ang = X[:, 2, :], X[:, 1, :]
    idx = np.arange(N + 1)
    late = idx >= pre + n_rise
    s_col = np.ones((N + 1, 1))
    A_ub = np.vstack([
        np.hstack([v[idx < pre], np.zeros(((idx < pre).sum(), 1))]),
        np.hstack([-v[late], np.zeros((late.sum(), 1))]),
        np.hstack([ang, -s_col]), np.hstack([-ang, -s_col]),
    ])
    b_ub = np.concatenate([np.full((idx < pre).sum(), 0.1 * step), np.full(late.sum(), -0.9 * step),
                           np.zeros(2 * (N + 1))])
    rest = np.hstack([X[N][[2, 1, 6, 0, 5]], np.zeros((5, 1))])
    res = linprog(np.r_[np.zeros(N), 1.0], A_ub=A_ub, b_ub=b_ub, A_eq=rest, b_eq=[step, 0, 0, 0, 0],
                  bounds=[(-lateral_limit, lateral_limit)] * N + [(0.0, None)], method="highs")
    if res.status != 0:
        return {"rise_s": rise_s, "swing_deg": math.inf, "force": []}
    return {"rise_s": rise_s, "swing_deg": math.degrees(res.x[-1]), "force": res.x[:N].tolist()}


def bound_rise_at(curve: list[dict[str, Any]], budget_deg: float) -> float:
    """The least rise of the bound curve at ``budget_deg`` (linear interpolation; the curve falls with rise)."""
    rises = np.array([c["rise_s"] for c in curve])
    swings = np.array([c["swing_deg"] for c in curve])
    ok = np.isfinite(swings)
    return float(np.interp(budget_deg, swings[ok][::-1], rises[ok][::-1]))


def _linear_point(resp: dict, shaper: Any, dt: float, windows: tuple[float, float] = (3.0, 5.0)) -> dict[str, Any]:
    """Peak swing, rise, overshoot and residuals of a shaper on a loop's linear responses."""
    st = shaped_step(resp, shaper.taps[0], shaper.ff_taps[0])
    t = np.arange(len(st["v"])) * dt
    ang = np.degrees(np.abs(st["angle"])) * _STEP
    return {"peak_swing_deg": float(ang.max()), "rise_s": rise_time(t, st["v"] * _STEP, 0.0, _STEP),
            "overshoot": float((st["v"].max() - 1.0) * _STEP),
            "residual_deg": [float(ang[t >= a].max()) for a in windows]}


def _flown_point(result: Any) -> dict[str, Any]:
    """The x pulse of a nonlinear run (:func:`pygen.analysis.shaped.shaped_metrics`)."""
    q = next(p for p in shaped_metrics(result) if p.axis == "x")
    return {"peak_swing_deg": q.peak_swing_deg, "rise_s": q.rise_s, "overshoot": q.overshoot,
            "residual_deg": list(q.residual_deg)}


def _curve_point(params: PlantParams, Kd: Any, dt: float, limit: float, spec: ShaperSpec, budget: float,
                 resp: dict) -> dict[str, Any]:
    """A nominal-plant shaper at ``budget`` (rise minimised); the residual windows move 1.5 s later
    when the issue's 3 / 5 s cannot be met at that budget (slow transfers are still moving at 3 s)."""
    for shift in (0.0, 1.5, 3.0):
        windows = (spec.residual_after[0] + shift, spec.residual_after[1] + shift)
        nominal_spec = dataclasses.replace(spec, max_swing_deg=budget, max_rise=0.0, duration=4.0 + shift,
                                           residual_after=windows)
        try:
            s = design_shaper(params, Kd, dt, limit, nominal_spec, plants=[])
        except DesignError:
            continue
        return {"budget_deg": budget, "residual_after": list(windows), **_linear_point(resp, s, dt, windows)}
    return {"budget_deg": budget, "residual_after": None, "peak_swing_deg": math.nan, "rise_s": math.nan,
            "overshoot": math.nan, "residual_deg": [math.nan, math.nan]}


@dataclass
class ShapingData:
    """Section 7: ``data`` for ``report.json`` and the optimal bound profile at 15 deg."""

    data: dict[str, Any]


def shaping_data(study: Study, mc: int, seed: int) -> ShapingData:
    """Every point of the swing-vs-rise picture, the residual table and the shaper's Monte Carlo."""
    cfg = study.cfg
    main = study.designs["main"]
    Kd, dt = main.discrete.sys, main.discrete.dt
    limit = lateral_force_limit(cfg.plant, cfg.limits.max_tilt_deg)
    spec = spec_from_config(cfg)
    horizon = int(round(12.0 / dt))
    scenario = get_scenario("paper")
    points: dict[str, Any] = {}
    one_dof = simulate(CController.from_code(study.code("main", True)), nonlinear_plant(cfg.plant), scenario)
    points["hinf"] = _flown_point(one_dof)
    shaper = design_shaper(cfg.plant, Kd, dt, limit, spec)
    shaped = dataclasses.replace(main, config=with_shaper(main.config), shaper=shaper)
    code = generate(spec_from_design(shaped))
    points["hinf_shaped"] = _flown_point(run_shaped(code, cfg.plant))
    hinf_resp = loop_responses(cfg.plant, Kd, dt, 0, horizon)
    points["hinf_shaped_linear"] = _linear_point(hinf_resp, shaper, dt)
    curve = [_curve_point(cfg.plant, Kd, dt, limit, spec, budget, hinf_resp) for budget in BUDGETS]
    # LQR tuned to the 1-DOF loop's vx rise on the linear plant, limits off (as section 4)
    lin = simulate(CController.from_code(study.code("main", False)), linear_plant(main.plant, cfg.plant), scenario)
    lqr = tune_lqr(main.plant, cfg.plant, cfg.limits, dt, rise_time(lin.time, lin.velocity[:, 0], 20.0, _STEP))
    sf = StateFeedback.from_design(lqr, cfg.plant, dataclasses.replace(cfg.limits, saturation=True))
    points["lqr"] = _flown_point(simulate_state_feedback(sf, nonlinear_plant(cfg.plant), scenario))
    lqr_loop = lambda p, axis, n: state_feedback_responses(p, lqr.K, dt, axis, n)  # noqa: E731
    # the 15 deg nominal-plant shaper of the curve, designed against the LQR loop instead
    lqr_spec = dataclasses.replace(spec, max_swing_deg=15.0, max_rise=0.0, duration=4.0)
    lqr_shaper = design_shaper(cfg.plant, None, dt, limit, lqr_spec, plants=[], loop=lqr_loop)
    points["lqr_shaped_linear"] = _linear_point(lqr_loop(cfg.plant, 0, horizon), lqr_shaper, dt)
    bound = [transfer_bound(cfg.plant, limit, dt, r) for r in BOUND_RISES]
    robust = shaped_monte_carlo(code, cfg.plant, mc, seed)
    corners = box_corners(cfg.plant, spec.m_L_range, spec.L_range, spec.d_range)
    robust_bound = [robust_transfer_bound(cfg.plant, corners, limit, ROBUST_BOUND_DT, spec.max_swing_deg, off,
                                          pre_s=creep)
                    for off, creep in ((spec.max_swing_off_nominal_deg, ROBUST_BOUND_CREEP[0]),
                                       (spec.max_swing_deg, ROBUST_BOUND_CREEP[0]),
                                       (spec.max_swing_off_nominal_deg, ROBUST_BOUND_CREEP[1]))]
    fraction = fraction_bound(cfg.plant, shaped_plants(cfg.plant, mc, seed), ROBUST_FRACTION, limit, ROBUST_BOUND_DT,
                              spec.max_swing_deg, spec.max_swing_off_nominal_deg)
    robust_reference = dataclasses.replace(cfg.reference, preset="robust", **REFERENCE_PRESETS["robust"])
    robust_spec = spec_from_config(dataclasses.replace(cfg, reference=robust_reference))
    robust_shaper = design_shaper(cfg.plant, Kd, dt, limit, robust_spec)
    robust_code = generate(spec_from_design(dataclasses.replace(shaped, shaper=robust_shaper)))
    points["hinf_robust_shaped"] = _flown_point(run_shaped(robust_code, cfg.plant))
    data = {
        "points": points, "curve": curve,
        "bound": [{"rise_s": b["rise_s"], "swing_deg": b["swing_deg"]} for b in bound],
        "bound_rise_at": {f"{b:g}": bound_rise_at(bound, b) for b in BUDGETS},
        "bound_force_15": next((b["force"] for b in bound if b["swing_deg"] <= 15.0), []),
        "shaper_spec": dataclasses.asdict(spec), "shaper_predicted": shaper.predicted,
        "lqr_shaper_predicted": lqr_shaper.predicted, "lqr_v_max": lqr.v_max,
        "monte_carlo": robust, "lateral_limit": limit,
        "robust_bound": robust_bound, "fraction_bound": fraction, "robust_setting": REFERENCE_PRESETS["robust"],
        "robust_monte_carlo": shaped_monte_carlo(robust_code, cfg.plant, mc, seed),
        "paper_swing_deg": max(abs(PAPER["nonlinear"]["phi"][0]), abs(PAPER["nonlinear"]["theta"][0])),
    }
    return ShapingData(data=data)


_ROWS = (("hinf", "H-infinity 1-DOF (C, nonlinear)"),
         ("hinf_shaped", "H-infinity + shaper (C `NAME_track`, nonlinear)"),
         ("hinf_robust_shaped", "H-infinity + robust-preset shaper (C `NAME_track`, nonlinear)"),
         ("hinf_shaped_linear", "H-infinity + shaper (linear model)"), ("lqr", "LQR, same rise (nonlinear)"),
         ("lqr_shaped_linear", "LQR + 15 deg nominal shaper LP on the LQR loop (linear model)"))


def shaping_prose(doc: Doc, sd: ShapingData) -> None:
    """Section 7's heading, text and tables."""
    d = sd.data
    pts, spec = d["points"], d["shaper_spec"]
    doc.h(2, "7. Trading speed for swing: the reference shaper")
    doc.p("Paper pulse (5 m/s in x), force limits on. The **physical bound** is the least peak swing any "
          f"open-loop force profile within +-{d['lateral_limit']:.2f} N per axis can keep on a transfer that "
          "ends at rest, for a given vx 10-90 % rise (an LP over the force per 10 ms period on the sampled "
          "linear model): "
          + ", ".join(f"{b} deg needs at least {fmt(r, '.2f')} s" for b, r in d["bound_rise_at"].items())
          + ". The H-infinity + shaper curve uses shapers designed for the nominal plant alone "
          "at those budgets "
          "(linear model); the LQR + shaper point is the same 15 deg LP designed against the LQR loop. "
          "The default shaper (`[reference]`, designed over the nominal and the corners of the "
          "m_L x L x d ranges, "
          f"max_rise_s {spec['max_rise']:g}) is also flown as `NAME_track` of the C on the nonlinear plant. "
          f"The paper quotes {d['paper_swing_deg']:.1f} deg peak swing on its nonlinear run and no rise time "
          "(drawn as a line).")
    rows = []
    for key, label in _ROWS:
        q = pts[key]
        rows.append([label, fmt(q["peak_swing_deg"], ".2f"), fmt(q["rise_s"], ".3f"), fmt(q["overshoot"], ".4f"),
                     fmt(q["residual_deg"][0], ".3f"), fmt(q["residual_deg"][1], ".4f")])
    doc.table(["loop", "peak swing [deg]", "vx rise 10-90 [s]", "overshoot [m/s]",
               "residual from 3 s [deg]", "residual from 5 s [deg]"], rows)
    doc.table(["nominal budget [deg]", "peak swing [deg]", "rise [s]", "bound rise [s]", "residual windows [s]",
               "residual [deg]"],
              [[f"{c['budget_deg']:g}", fmt(c["peak_swing_deg"], ".2f"), fmt(c["rise_s"], ".3f"),
                fmt(d["bound_rise_at"][f"{c['budget_deg']:g}"], ".2f"),
                "-" if c["residual_after"] is None else "{:g} / {:g}".format(*c["residual_after"]),
                f"{c['residual_deg'][0]:.3f} / {c['residual_deg'][1]:.4f}"] for c in d["curve"]])
    _robustness_prose(doc, d)


def _robustness_prose(doc: Doc, d: dict[str, Any]) -> None:
    """The two shapers over the Monte Carlo ranges, and the bound no payload-blind loop can pass."""
    spec, setting = d["shaper_spec"], d["robust_setting"]
    rows = []
    for key, label, mc in (("hinf_shaped", f"default (max_rise_s {spec['max_rise']:g})", d["monte_carlo"]),
                           ("hinf_robust_shaped", f"robust preset (`preset = \"robust\"`: max_rise_s "
                            f"{setting['max_rise_s']:g}, duration {setting['duration']:g}, "
                            f"max_swing_off_nominal_deg {setting['max_swing_off_nominal_deg']:g})",
                            d["robust_monte_carlo"])):
        q = d["points"][key]
        rows.append([label, fmt(q["peak_swing_deg"], ".2f"), fmt(q["rise_s"], ".3f"),
                     f"{100 * mc['fraction_within_budget']:.0f} %", f"{mc['swing_p95_deg']:.2f}",
                     f"{mc['swing_max_deg']:.2f}", f"{mc['rise_min_s']:.3f}-{mc['rise_max_s']:.3f}"])
    mc = d["monte_carlo"]
    doc.p(f"Robustness of the shapers (C, nonlinear plant, {mc['runs']} plants with m_L, L and d uniform over "
          f"the Monte Carlo ranges, seed {mc['seed']}, the paper pulses; the issue asks for at most "
          f"{mc['budget_deg']:g} deg in {100 * ROBUST_FRACTION:.0f} % of the runs, rise at most "
          f"{ISSUE_RISE_OVER_RANGES_S:g} s, and a nominal rise of at most {ISSUE_NOMINAL_RISE_S:g} s):")
    doc.table(["shaper", "nominal swing [deg]", "nominal rise [s]", f"runs within {mc['budget_deg']:g} deg",
               "swing p95 [deg]", "worst [deg]", "rise over the runs [s]"], rows)
    b16, b15, creep = d["robust_bound"]
    doc.p("The feedback measures velocity only, so a payload the feed-forward was not designed for swings freely: "
          "a fast nominal rise and a tight swing over the ranges pull apart. Part of that is physics: a stiff "
          "velocity loop moves the vehicle nearly the same way whatever payload hangs below. With the vehicle's "
          "velocity profile free (an ideal velocity loop; one LP per rise over the nominal plant and the "
          f"{b16['plants'] - 1} corners of the ranges, {1e3 * b16['dt']:g} ms periods, no wrong-way motion) and, "
          f"as for the nominal bound, at most {b16['pre_s']:g} s below 10 % of the step before the rise, keeping "
          f"the nominal swing within {b16['nominal_budget_deg']:g} deg and every corner within "
          f"{b16['others_budget_deg']:g} deg needs a nominal rise of {least_rise_text(b16)} "
          f"({least_rise_text(b15)} with every corner within {b15['others_budget_deg']:g} deg), against "
          f"{fmt(d['bound_rise_at']['15'], '.2f')} s for the nominal plant alone. Creeping longer below 10 % "
          f"(pre-swinging the payload) lowers the 10-90 % figure, to {fmt(creep['rise_s'], '.2f')} s with "
          f"{creep['pre_s']:g} s of creep, while 90 % is then reached {fmt(creep['pre_s'] + creep['rise_s'], '.2f')} s "
          f"after the edge instead of {fmt(b16['pre_s'] + b16['rise_s'], '.2f')} s.")
    _fraction_prose(doc, d)


def _fraction_prose(doc: Doc, d: dict[str, Any]) -> None:
    """The bound for the issue's own criterion, a fraction of the flown plants rather than the corners."""
    fb, mc = d["fraction_bound"], d["monte_carlo"]
    size = len(fb["groups"][0])
    doc.p(f"The issue asks for {100 * fb['fraction']:.0f} % of the runs, not the corners. Of the {fb['plants']} "
          f"plants flown above at most {fb['allowed_failures']} may then swing past {fb['others_budget_deg']:g} deg, "
          f"so of {fb['allowed_failures'] + 1} disjoint groups of {size} of them (the least damped, d / (m_L L^2), "
          "dealt round-robin) one is kept whole, and the least of the groups' bounds is a bound for the fraction: "
          f"with the nominal swing within {fb['nominal_budget_deg']:g} deg, a shaper in front of an ideal velocity "
          f"loop needs a nominal rise of {least_rise_text(fb)} ({1e3 * fb['dt']:g} ms periods; "
          "`python -m pygen.analysis.robust_swing` prints it at the controller's period). "
          "A real loop yields a little to the payload, so this bounds stiff loops, not every controller; "
          f"{_against_the_bound(d)}")


def _against_the_bound(d: dict[str, Any]) -> str:
    """What the two flown shapers meet of the issue's targets, from the data (not asserted in prose)."""
    fb = d["fraction_bound"]
    kept = {}
    for name, key, mc_key in (("default shaper", "hinf_shaped", "monte_carlo"),
                              ("robust preset", "hinf_robust_shaped", "robust_monte_carlo")):
        q, mc = d["points"][key], d[mc_key]
        nominal = q["peak_swing_deg"] <= fb["nominal_budget_deg"] and q["rise_s"] <= ISSUE_NOMINAL_RISE_S
        ranges = mc["fraction_within_budget"] >= fb["fraction"] and mc["rise_max_s"] <= ISSUE_RISE_OVER_RANGES_S
        beats = (mc["fraction_within_budget"] >= fb["fraction"] and q["peak_swing_deg"] <= fb["nominal_budget_deg"]
                 and q["rise_s"] < fb["rise_s"])
        kept[name] = (nominal, ranges, beats, mc["fraction_within_budget"])
    what = {(True, True): "both the nominal targets and those over the ranges", (True, False): "the nominal targets",
            (False, True): "those over the ranges", (False, False): "neither the nominal targets nor those over the ranges"}
    beaten = [name for name, k in kept.items() if k[2]]
    both = [name for name, k in kept.items() if k[0] and k[1]]
    verdict = (f"the {' and the '.join(beaten)} behind the H-infinity loop flown here beats it. " if beaten else
               "the H-infinity loop flown here does not beat it. ")
    shapers = " and ".join(f"the {name} keeps {what[k[:2]]} ({100 * k[3]:.0f} % of the runs within budget)"
                           for name, k in kept.items())
    return (verdict + shapers[0].upper() + shapers[1:]
            + ("; neither meets both." if not both else f"; the {' and the '.join(both)} meets both."))


def shaping_figure(sd: ShapingData, out: Path) -> tuple[str, str]:
    """Peak swing against vx 10-90 % rise: bound, shaped curve, the loops, the paper's swing."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = sd.data
    fig, ax = plt.subplots(figsize=(10.5, 6), constrained_layout=True)
    bound = [b for b in d["bound"] if math.isfinite(b["swing_deg"])]
    ax.plot([b["rise_s"] for b in bound], [b["swing_deg"] for b in bound], "k-", label="physical bound (ends at rest)")
    ax.plot([c["rise_s"] for c in d["curve"]], [c["peak_swing_deg"] for c in d["curve"]], "o-", color="tab:blue",
            label="H-inf + nominal shaper, 10/12.5/15/20 deg (linear)")
    marks = {"hinf": ("s", "tab:red"), "hinf_shaped": ("*", "tab:blue"), "hinf_shaped_linear": ("x", "tab:blue"),
             "hinf_robust_shaped": ("*", "tab:orange"), "lqr": ("D", "tab:green"),
             "lqr_shaped_linear": ("P", "tab:green")}
    labels = dict(_ROWS)
    for key, (marker, color) in marks.items():
        q = d["points"][key]
        ax.plot(q["rise_s"], q["peak_swing_deg"], marker, color=color, ms=10, ls="none", label=labels[key])
    b16 = d["robust_bound"][0]
    if math.isfinite(b16["rise_s"]):
        ax.plot(b16["rise_s"], b16["nominal_budget_deg"], "v", color="k", ms=10, ls="none",
                label=f"robust bound: {b16['others_budget_deg']:g} deg on the corners (ideal velocity loop)")
    fb = d["fraction_bound"]
    if math.isfinite(fb["rise_s"]):
        ax.plot(fb["rise_s"], fb["nominal_budget_deg"], "^", color="k", ms=10, ls="none",
                label=f"robust bound: {fb['others_budget_deg']:g} deg on {100 * fb['fraction']:.0f} % of the "
                      "flown plants (ideal velocity loop)")
    ax.axhline(d["paper_swing_deg"], color="tab:purple", ls=":", label="paper, nonlinear (no rise quoted)")
    ax.set_xlabel("vx 10-90 % rise [s]")
    ax.set_ylabel("peak payload swing [deg]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    caption = "Swing vs rise time on the paper pulse (5 m/s, force limits on)"
    ax.set_title(caption)
    name = "fig_shaping.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name, caption
