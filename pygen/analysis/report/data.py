"""The numbers of report sections 1, 3, 4, 5 and 6 as plain data.

Each function runs its analysis on a :class:`~pygen.analysis.report.study.Study`
and returns JSON-able data (what ``report.json`` holds), plus the traces its
figure draws; :mod:`~pygen.analysis.report.prose` formats them and
:mod:`~pygen.analysis.report.figures` draws them. Section 3's "why they differ"
is :mod:`~pygen.analysis.report.differences`.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from host_sim.metrics import compute_metrics
from host_sim.plant_fast import linear_plant, nonlinear_plant
from host_sim.scenarios import ForceStep, Scenario, get_scenario
from pygen.analysis.frequency import (
    LoopResponse, frequency_grid, loop_response, singular_values, slope_db_per_decade, weight_diagonal, weighted_peak,
)
from pygen.analysis.lqr import LqrDesign, StateFeedback, rise_time, simulate_state_feedback, tune_lqr
from pygen.analysis.report.paper import AXES, GUST_START, S_BANDS, T_BAND_CONT, T_BAND_DISC
from pygen.analysis.report.study import Runs, Study, recovery_time
from pygen.analysis.robustness import FINAL_WINDOW, McOutcome, McResult, percentiles, run_monte_carlo

__all__ = [
    "FrequencyData", "LqrData", "MonteCarloData", "DisturbanceData",
    "frequency_data", "comparison_data", "lqr_data", "monte_carlo_data", "disturbance_data",
]


@dataclass
class FrequencyData:
    """Section 1: ``data[preset][loop]`` (``loop`` is ``full`` or ``discrete``) and the
    loop responses ``curves[preset] = {"design", "full", "disc"}`` the figures draw."""

    data: dict[str, dict[str, Any]]
    curves: dict[str, dict[str, Any]]


def _loop_entry(resp: LoopResponse, d: Any, t_band: tuple[float, float]) -> dict[str, Any]:
    """Slopes and peaks of one loop response (see :func:`frequency_data`)."""
    s_sl = [[slope_db_per_decade(resp.w, np.abs(resp.S[:, i, i]), *band) for i in range(3)] for band in S_BANDS]
    t_sl = [slope_db_per_decade(resp.w, np.abs(resp.T[:, i, i]), *t_band) for i in range(3)]
    ks_sl = [slope_db_per_decade(resp.w, np.abs(resp.KS[:, i, i]), *t_band) for i in range(3)]
    cap = d.config.synthesis.max_weight_pole
    ws_s, stacked = weighted_peak(resp, d.config.weights, cap)
    ssv = singular_values(resp.S)[:, 0]
    ws_diag = np.abs(weight_diagonal(d.config.weights, "S", resp.w, cap)
                     * np.diagonal(resp.S, axis1=1, axis2=2)).max(axis=0)
    tsv = singular_values(resp.T)[:, 0]
    return {
        "slope_S": s_sl, "slope_T": t_sl, "slope_KS": ks_sl, "T_band": list(t_band),
        "peak_S": float(ssv.max()), "peak_S_w": float(resp.w[np.argmax(ssv)]),
        "peak_T": float(tsv.max()),
        "peak_WsS": float(ws_s.max()), "peak_WsS_w": float(resp.w[np.argmax(ws_s)]),
        "peak_WsS_per_axis": [float(v) for v in ws_diag],
        "peak_Tzw": float(stacked.max()),
    }


def frequency_data(study: Study) -> FrequencyData:
    """S, T, KS of the full continuous and the reduced discrete loop of every preset.

    Slopes are least-squares fits of ``20 log10 |H_ii|`` over the bands of
    :mod:`~pygen.analysis.report.paper`; peaks are of the largest singular value.
    """
    w = frequency_grid(1e-5, 1e5, 1400)
    data: dict[str, dict[str, Any]] = {}
    curves: dict[str, dict[str, Any]] = {}
    for preset in study.presets:
        d = study.designs[study.preset_key[preset]]
        wd = frequency_grid(1e-5, 1e5, 900, d.discrete.dt)
        full = loop_response(d.plant, d.synthesis.controller, w, label="full continuous")
        disc = loop_response(d.plant, d.discrete.sys, wd, d.discrete.dt, label="reduced discrete")
        curves[preset] = {"design": d, "full": full, "disc": disc}
        data[preset] = {"full": _loop_entry(full, d, T_BAND_CONT), "discrete": _loop_entry(disc, d, T_BAND_DISC)}
    return FrequencyData(data=data, curves=curves)


def comparison_data(study: Study, runs: Runs) -> list[dict[str, Any]]:
    """Section 3's measured rows: overshoot, settling, peak angles and force of every run.

    The runs of every preset come first, then those of the paper's own
    formulation (``formulation`` tells them apart).
    """
    formulation = study.cfg.synthesis.formulation
    variants = [((preset, sat, plant), study.preset_key[preset], formulation, run)
                for (preset, sat, plant), run in runs.by_preset.items()]
    alt_preset = study.designs["alt_form"].config.weights.preset  # the paper's own design: preset 'paper'
    variants += [((alt_preset, sat, plant), "alt_form", "paper", run)
                 for (sat, plant), run in runs.paper_form.items()]
    table = []
    for (preset, sat, plant), key, form, (_result, m) in variants:
        d = study.designs[key]
        by_axis = {p.axis: p for p in m.pulses}
        phi, theta = m.angles
        table.append({"preset": preset, "formulation": form, "saturation": sat, "plant": plant,
                      "gamma": d.synthesis.gamma,
                      "overshoot": [by_axis[a].overshoot for a in AXES],
                      "settling": [by_axis[a].settling_time for a in AXES],
                      "phi": [phi.peak_deg, phi.peak_time], "theta": [theta.peak_deg, theta.peak_time],
                      "peak_force": m.peak_force})
    return table


@dataclass
class LqrData:
    """Section 4: the tuned LQR, ``data`` for ``report.json`` and the paired runs
    ``runs[(scenario, saturation)] = (H-infinity result, LQR result)``."""

    design: LqrDesign
    data: dict[str, Any]
    runs: dict[tuple[str, bool], tuple[Any, Any]]


def _lqr_row(cfg: Any, name: str, sat: bool, label: str, res: Any) -> dict[str, Any]:
    m = compute_metrics(res, cfg.plant)
    by = {p.axis: p for p in m.pulses}
    return {"scenario": name, "saturation": sat, "controller": label,
            "peak_swing": max(abs(a.peak_deg) for a in m.angles),
            "rms_swing": math.sqrt(m.angles[0].rms_deg**2 + m.angles[1].rms_deg**2),
            "overshoot": [by[a].overshoot for a in AXES], "settling": [by[a].settling_time for a in AXES],
            "rise_vx": rise_time(res.time, res.velocity[:, 0], 20.0, 5.0), "peak_force": m.peak_force}


def lqr_data(study: Study, runs: Runs) -> LqrData:
    """An LQR tuned to the H-infinity loop's vx rise time, flown beside its C.

    The target is the C controller's vx 10-90 % rise on the linear plant,
    limits off, paper pulse (:func:`pygen.analysis.lqr.tune_lqr`).
    """
    cfg = study.cfg
    main = study.designs["main"]
    key = study.presets[0]
    ref_lin = runs.by_preset[(key, False, "linear")][0]
    target = rise_time(ref_lin.time, ref_lin.velocity[:, 0], 20.0, 5.0)
    design = tune_lqr(main.plant, cfg.plant, cfg.limits, main.discrete.dt, target)
    # rise-time check on the simulated linear plant, limits off
    sf_off = StateFeedback.from_design(design, cfg.plant, dataclasses.replace(cfg.limits, saturation=False))
    lq_lin = simulate_state_feedback(sf_off, linear_plant(main.plant, cfg.plant), get_scenario("paper"))
    lqr_rise_sim = rise_time(lq_lin.time, lq_lin.velocity[:, 0], 20.0, 5.0)
    pairs: dict[tuple[str, bool], tuple[Any, Any]] = {}
    out = []
    for name, sat in (("paper", True), ("paper", False), ("wind", True)):
        scen = get_scenario(name)
        sf = StateFeedback.from_design(design, cfg.plant, dataclasses.replace(cfg.limits, saturation=sat))
        lq = simulate_state_feedback(sf, nonlinear_plant(cfg.plant), scen)
        hi = runs.by_preset[(key, sat, "nonlinear")] if name == "paper" else study.run_c("main", sat, "nonlinear", scen)
        pairs[(name, sat)] = (hi[0], lq)
        out.append(_lqr_row(cfg, name, sat, "H-infinity (C, velocity feedback)", hi[0]))
        out.append(_lqr_row(cfg, name, sat, "LQR (full state)", lq))
    data = {
        "v_max": design.v_max, "K": design.K.tolist(), "target_rise": target, "rise_exact": design.rise_time,
        "rise_simulated": lqr_rise_sim, "tolerance": design.tolerance, "iterations": design.iterations,
        "max_abs_z": float(np.abs(design.closed_loop_poles).max()), "u_max": list(design.u_max),
        "rows": out,
    }
    return LqrData(design=design, data=data, runs=pairs)


@dataclass
class MonteCarloData:
    """Section 5: the raw results, ``data[formulation]`` for ``report.json``, the worst
    sample (largest closed-loop |z|) per design key, and the nominal plant's final
    error on the ``wind`` scenario per formulation."""

    results: dict[str, McResult]
    data: dict[str, dict[str, Any]]
    worst: dict[str, McOutcome]
    nominal_final_error: dict[str, float]


def _nominal_wind_error(study: Study) -> dict[str, float]:
    out = {}
    for key in ("main", "alt_form"):
        res, _ = study.run_c(key, study.cfg.limits.saturation, "nonlinear", get_scenario("wind"))
        err = np.abs(res.reference - res.velocity).max(axis=1)
        out[study.designs[key].config.synthesis.formulation] = float(
            err[res.time >= res.time[-1] - FINAL_WINDOW + 0.5 * res.dt].max())
    return out


def monte_carlo_data(study: Study, mc: int, seed: int, jobs: int,
                     progress: Callable[[int, int], None] | None = None,
                     scheduler: str | None = None) -> MonteCarloData:
    """Both formulations' C on ``mc`` perturbed plants (:func:`pygen.analysis.robustness.run_monte_carlo`)."""
    cfg = study.cfg
    cases = {key: (study.code(key, cfg.limits.saturation), study.designs[key].discrete) for key in ("main", "alt_form")}
    results: dict[str, McResult] = run_monte_carlo(cases, cfg.plant, mc, seed, jobs, progress=progress,
                                                   scheduler=scheduler)
    data: dict[str, dict[str, Any]] = {}
    worst: dict[str, McOutcome] = {}
    for key, r in results.items():
        form = study.designs[key].config.synthesis.formulation
        worst[key] = max(r.outcomes, key=lambda o: o.max_abs_z)
        data[form] = {"n": r.n, "fraction_stable": r.fraction_stable, "fraction_tracking": r.fraction_tracking,
                      "peak_swing_pct": percentiles(r.column("peak_swing_deg")),
                      "final_error_pct": percentiles(r.column("final_error")),
                      "rms_error_pct": percentiles(r.column("rms_error")),
                      "max_abs_z": worst[key].max_abs_z, "jobs": r.jobs,
                      "failed": [o.sample.index for o in r.failed],
                      "samples": [dataclasses.asdict(o) for o in r.outcomes]}
    return MonteCarloData(results=results, data=data, worst=worst, nominal_final_error=_nominal_wind_error(study))


@dataclass
class DisturbanceData:
    """Section 6: the cases ``(label, scenario, onset)``, ``rows`` for ``report.json``
    and the error traces ``traces[(label, formulation)] = (time, error)``."""

    cases: tuple[tuple[str, Scenario, float], ...]
    rows: list[dict[str, Any]]
    traces: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]


def disturbance_data(study: Study) -> DisturbanceData:
    """Both formulations' C against a constant and a 1 s force step (no reference).

    Error is the max over axes of ``|r - v|``; recovery is
    :func:`~pygen.analysis.report.study.recovery_time` from the onset.
    """
    gust = get_scenario("gust")
    onset = min(s.start for s in gust.steps)
    short = Scenario(name="gust 5 N, 1 s", duration=gust.duration,
                     steps=(ForceStep(axis=0, amplitude=5.0, start=GUST_START),
                            ForceStep(axis=0, amplitude=-5.0, start=GUST_START + 1.0)))
    cases = ((f"constant {gust.steps[0].amplitude:g} N in x from {onset:g} s (`gust`)", gust, onset),
             (f"5 N in x for 1 s from {GUST_START:g} s", short, GUST_START))
    rows, traces = [], {}
    for label, scen, t0 in cases:
        for key in ("main", "alt_form"):
            d = study.designs[key]
            res, _m = study.run_c(key, study.cfg.limits.saturation, "nonlinear", scen)
            err = np.abs(res.reference - res.velocity).max(axis=1)
            form = d.config.synthesis.formulation
            traces[(label, form)] = (res.time, err)
            rows.append({"case": label, "formulation": form, "recovery": recovery_time(res.time, err, t0),
                         "peak_error": float(err.max()), "final_error": float(err[-1]),
                         "slowest_pole": float(d.reduction.closed_loop_poles.real.max())})
    return DisturbanceData(cases=cases, rows=rows, traces=traces)
