"""The report's text: each section's paragraphs and tables, formatted from its data.

Every function appends blocks to a :class:`~pygen.analysis.report.document.Doc`
and computes nothing beyond picking and formatting the numbers the data
functions (:mod:`~pygen.analysis.report.data`) measured. Values from the paper
(:data:`~pygen.analysis.report.paper.PAPER`) are labelled as quoted.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from host_sim.scenarios import get_scenario
from pygen.analysis.report.data import DisturbanceData, FrequencyData, LqrData, MonteCarloData
from pygen.analysis.report.document import Doc, fmt, triple
from pygen.analysis.report.paper import PAPER, RECOVERY_BAND
from pygen.analysis.report.study import Runs, Study, limits_label
from pygen.analysis.robustness import ERROR_BOUND, FINAL_WINDOW, RANGES, STABILITY_RULE, TRACKING_RULE, VEHICLE_RANGES

__all__ = [
    "intro_prose", "frequency_heading", "frequency_prose", "time_domain_prose", "comparison_prose", "lqr_prose",
    "monte_carlo_prose", "disturbance_prose",
]


def intro_prose(doc: Doc, study: Study) -> None:
    """The title and the one paragraph describing the main design."""
    cfg, main = study.cfg, study.designs["main"]
    doc.h(1, "pygen reproduction report")
    doc.p(
        f"Design: weights '{cfg.weights.preset}', formulation '{cfg.synthesis.formulation}', "
        f"regularisation {main.generalised.regularisation}, weight poles capped at "
        f"{cfg.synthesis.max_weight_pole:g} rad/s, gamma {main.synthesis.gamma:.5f}, controller "
        f"{main.synthesis.controller.nstates} -> {main.reduction.controller.nstates} states "
        f"({main.reduction.method}), {main.discrete.method} at dt {main.discrete.dt:g} s; plant m_c "
        f"{cfg.plant.m_c:g} kg, m_L {cfg.plant.m_L:g} kg, L {cfg.plant.L:g} m, d {cfg.plant.d:g}. "
        "Values from the paper are labelled **paper (quoted)**; everything else is measured by this run."
    )


def frequency_heading(doc: Doc) -> None:
    """Section 1's heading and the paragraph saying what the loops and slopes are."""
    doc.h(2, "1. Frequency domain (paper Figs. 3-5)")
    doc.p(
        "Loop `u = K (r - y)` with the true (unregularised) 7-state hover plant. **Full continuous**: "
        "`G(jw)` with the full synthesis controller. **Reduced discrete**: the ZOH-sampled plant "
        "`G_d(e^{jwT})` with the reduced, discretised controller `K_d(e^{jwT})` (the loop the C runs, "
        "float64 coefficients), up to just below the Nyquist frequency `pi/T`. Curves are the singular "
        "values; `1/|W|` are the paper's weights (eqs. 14-16; thin grey: as synthesised, with poles "
        "above `synthesis.max_weight_pole` capped). Slopes are least-squares fits of `20 log10 |H_ii|` "
        "(diagonal element per axis, as the paper quotes S_1..S_3) over the stated band."
    )


def frequency_prose(doc: Doc, study: Study, freq: FrequencyData) -> None:
    """Section 1's table: slopes and peaks per preset and loop, and the paper's row."""
    rows = []
    for preset in study.presets:
        d = study.designs[study.preset_key[preset]]
        for name in ("full", "discrete"):
            e = freq.data[preset][name]
            t_band = e["T_band"]
            rows.append([
                preset, "full continuous" if name == "full" else f"reduced discrete (dt {d.discrete.dt:g} s)",
                triple(e["slope_S"][0], ".1f"), triple(e["slope_S"][1], ".1f"),
                f"{triple(e['slope_T'], '.1f')} ({t_band[0]:g}-{t_band[1]:g})",
                f"{e['peak_S']:.3f}", f"{e['peak_T']:.3f}",
                f"{e['peak_WsS']:.5f} at {e['peak_WsS_w']:.3g}",
                f"{e['peak_Tzw']:.5f} (gamma {d.synthesis.gamma:.5f})",
            ])
    rows.append(["paper (quoted)", "MATLAB design, order 7", triple(PAPER["slope_S"], ".2f"), "-",
                 triple(PAPER["slope_T"], ".2f"), "-", "-", "-", f"(gamma {PAPER['gamma']})"])
    doc.table(
        ["weights", "loop", "S slope x/y/z [dB/dec] 0.01-0.1 rad/s", "S slope 0.1-1 rad/s",
         "T slope x/y/z [dB/dec] (band, rad/s)", "peak sigma(S)", "peak sigma(T)",
         "peak sigma(W_S S) at [rad/s]", "peak sigma(T_zw), capped weights"],
        rows,
    )


def time_domain_prose(doc: Doc, study: Study) -> None:
    """Section 2's heading and the paragraph describing the runs the figures show."""
    cfg = study.cfg
    doc.h(2, "2. Time domain (paper Figs. 6-9)")
    doc.p(
        "The paper's reference: 5 m/s pulses, 15 s wide, rising at 15 s (vz), 20 s (vx), 25 s (vy); 60 s; "
        "no wind, no noise. Controller: the generated float32 C (host build), "
        f"weights '{study.presets[0]}'. Left: force limits "
        f"{limits_label(cfg, True)} with conditional anti-windup (pygen's default); right: "
        "limits off, as in the paper's simulation. Axes are NED (positive vz is a descent)."
    )


def comparison_prose(doc: Doc, study: Study, runs: Runs, table: list[dict[str, Any]]) -> None:
    """Section 3's table: the paper's quoted rows, then every measured row of ``table``."""
    cfg = study.cfg
    doc.h(2, "3. Paper vs pygen")
    doc.p(
        "Rows marked **paper (quoted)** are typed in from the paper's Section IV (data to compare "
        "against, not results). pygen rows are measured on fresh runs of the generated C "
        "(`host_sim.metrics.compute_metrics`): overshoot = max of `v - A` over the pulse; 2 % settling "
        "= time **after the rising edge** from which `|v - A| <= 0.02 |A|` holds until the falling edge; "
        "peak load angle = signed value of largest magnitude over the 60 s run and its time. The paper does "
        "not say from when its settling times count; read as absolute times its vz value (17.7 s) is 2.7 s "
        "after the 15 s edge, consistent with its 'V_z in 2.6 seconds', so they are printed as given. "
        f"pygen rows use the design's formulation ('{cfg.synthesis.formulation}')"
        + ("; rows marked formulation 'paper' fly the paper's own design side by side: its weights "
           "(preset 'paper') and its S/KS/T formulation (w = r only)." if runs.paper_form else ".")
    )
    header = ["source", "weights", "limits", "plant", "gamma", "overshoot vx / vy / vz [m/s]",
              "2% settling vx / vy / vz [s]", "peak phi_L [deg] at [s]", "peak theta_L [deg] at [s]",
              "peak abs(F) [N]"]
    rows = []
    edges = [p.start for p in sorted(get_scenario("paper").pulses, key=lambda p: p.axis)]
    for plant in ("linear", "nonlinear"):
        q = PAPER[plant]
        after = [v - e for v, e in zip(q["settling"], edges)]
        rows.append(["paper (quoted)", "paper (eqs. 14-16)", "none (not modelled)", plant, f"{PAPER['gamma']}",
                     triple(q["overshoot"], ".3f"),
                     f"{triple(q['settling'], '.1f')} (= {triple(after, '.1f')} after the edges)",
                     f"{q['phi'][0]:.1f} at {q['phi'][1]:.1f}", f"{q['theta'][0]:.1f} at {q['theta'][1]:.1f}", "-"])
    for r in table:
        own = r["formulation"] == cfg.synthesis.formulation
        label = r["preset"] if own else f"{r['preset']}, formulation '{r['formulation']}'"
        phi, theta = r["phi"], r["theta"]
        rows.append(["pygen", label, limits_label(cfg, r["saturation"]), r["plant"], f"{r['gamma']:.5f}",
                     triple(r["overshoot"], ".4f"), triple(r["settling"], ".2f"),
                     f"{phi[0]:.2f} at {phi[1]:.2f}", f"{theta[0]:.2f} at {theta[1]:.2f}",
                     f"{r['peak_force']:.1f}"])
    doc.table(header, rows)


def _lqr_rows(cfg: Any, out: list[dict[str, Any]]) -> list[list[str]]:
    """Each (H-infinity, LQR) pair of rows followed by their swing ratios."""
    rows = []
    for h, l in zip(out[0::2], out[1::2]):
        for r in (h, l):
            rows.append([r["scenario"], limits_label(cfg, r["saturation"]), r["controller"],
                         f"{r['peak_swing']:.2f}", f"{r['rms_swing']:.2f}", triple(r["overshoot"], ".4f"),
                         triple(r["settling"], ".2f"), f"{r['rise_vx']:.3f}", f"{r['peak_force']:.1f}"])
        rows.append([h["scenario"], limits_label(cfg, h["saturation"]), "**ratio H-infinity / LQR**",
                     f"**{h['peak_swing'] / l['peak_swing']:.3f}**", f"**{h['rms_swing'] / l['rms_swing']:.3f}**",
                     "", "", "", ""])
    return rows


def lqr_prose(doc: Doc, study: Study, lqr: LqrData) -> None:
    """Section 4: the LQR's tuning rule, its table and the paper's claim against the ratios."""
    design, out = lqr.design, lqr.data["rows"]
    dt = study.designs["main"].discrete.dt
    doc.h(2, "4. LQR baseline")
    xm = design.x_max
    doc.p(
        "Same 7-state hover model, **full-state feedback** (all seven states measured; velocity with the "
        "same sensor noise as the H-infinity loop, swing angles and rates exact), tracking with the trim: "
        "`u = trim + K (x_ref - x)`, `x_ref = [0, 0, r, 0, 0]` (no integrator, so a constant force is not "
        "rejected). Discrete LQR on the ZOH-sampled plant at the same dt "
        f"({dt:g} s), output clamped to the same force limits when limits are on. "
        f"**Tuning rule**: Bryson's rule, Q = diag(1/x_max^2) with x_max = {math.degrees(xm[0]):.0f} deg for "
        f"the load angles, {math.degrees(xm[5]):.0f} deg/s for their rates and v_max for the velocity errors; "
        f"R = diag(1/u_max^2) with u_max = {triple(design.u_max, '.2f')} N (force range to the nearest "
        "limit around trim). The one scalar v_max is bisected (log scale) until the LQR loop's vx 10-90 % "
        "rise time on the exact sampled linear loop equals the H-infinity loop's on the linear plant "
        f"(C controller, limits off, paper pulse): target {lqr.data['target_rise']:.4f} s, LQR {design.rise_time:.4f} s "
        f"(tolerance {design.tolerance:g} s, {design.iterations} bisection steps) -> v_max = "
        f"{design.v_max:.4g} m/s; on the simulated linear plant the LQR's rise time is "
        f"{lqr.data['rise_simulated']:.4f} s. "
        f"Closed-loop max |z| = {np.abs(design.closed_loop_poles).max():.5f}. Runs below: nonlinear plant."
    )
    doc.table(["scenario", "limits", "controller", "peak swing [deg]", "RMS swing [deg]",
               "overshoot vx / vy / vz [m/s]", "2% settling vx / vy / vz [s]", "vx rise 10-90% [s]",
               "peak abs(F) [N]"], _lqr_rows(study.cfg, out))
    paper_rows = [r for r in out if r["scenario"] == "paper"]
    ratios = [paper_rows[i]["peak_swing"] / paper_rows[i + 1]["peak_swing"] for i in range(0, len(paper_rows), 2)]
    doc.p(
        f"The paper claims up to {PAPER['lqr_reduction']:.0%} less load oscillation than an LQR (quoted). "
        "Peak swing ratio H-infinity / LQR measured here at equal vx rise time (paper pulses, nonlinear "
        "plant): " + ", ".join(f"{r:.3f}" for r in ratios) + " (limits on, off); a ratio of 0.5 would be "
        "the paper's claim. Swing = largest |phi_L| or |theta_L|; RMS swing = sqrt(rms(phi_L)^2 + rms(theta_L)^2)."
    )


def monte_carlo_prose(doc: Doc, study: Study, mc: MonteCarloData, samples: int, seed: int) -> None:
    """Section 5: what was drawn, the per-formulation table and what the bound measures."""
    cfg = study.cfg
    doc.h(2, "5. Robustness (Monte Carlo)")
    lo_m, hi_m = RANGES["m_L"]
    lo_l, hi_l = RANGES["L"]
    lo_d, hi_d = RANGES["d_factor"]
    doc.p(
        f"{samples} samples per controller, seed {seed}: m_L ~ U({lo_m}, {hi_m}) kg, L ~ U({lo_l}, {hi_l}) m, "
        f"d ~ U({lo_d}, {hi_d}) x {cfg.plant.d:g}; each flies the `wind` scenario (paper pulses, Gauss-Markov "
        "wind force, velocity sensor noise) with a fresh seed on the nonlinear plant, with the C controller "
        f"designed for the nominal plant (limits {limits_label(cfg, cfg.limits.saturation)}). "
        f"**Stable**: {STABILITY_RULE}. **Tracking**: {TRACKING_RULE}. Each sample also records a quadrotor "
        "inner loop (" + ", ".join(f"{k} ~ U({lo:g}, {hi:g})" for k, (lo, hi) in VEHICLE_RANGES.items())
        + "; rad/s and s), unused here (the ideal vehicle) and flown in section 8."
    )
    for key, r in mc.results.items():
        if r.failed:  # counted as not stable below; say which and why
            form = study.designs[key].config.synthesis.formulation
            doc.p(f"**{len(r.failed)} sample(s) failed** ({form}): "
                  + "; ".join(f"sample {o.sample.index}: {o.reason}" for o in r.failed[:5]))
    rows = []
    for key, r in mc.results.items():
        form = study.designs[key].config.synthesis.formulation
        e, worst = mc.data[form], mc.worst[key]
        rows.append([form, f"{r.n}", f"{r.fraction_stable:.3f}", f"{r.fraction_tracking:.3f}",
                     triple(e["peak_swing_pct"], ".1f"), triple(e["final_error_pct"], ".3f"),
                     triple(e["rms_error_pct"], ".3f"),
                     f"{worst.max_abs_z:.6f} (m_L {worst.sample.m_L:.3f}, L {worst.sample.L:.2f}, d {worst.sample.d:.2f})"])
    doc.table(["formulation", "samples", "fraction stable", "fraction tracking",
               "peak swing [deg] p5 / p50 / p95 / max", f"final error (last {FINAL_WINDOW:g} s) [m/s] p5 / p50 / p95 / max",
               "RMS velocity error [m/s] p5 / p50 / p95 / max", "worst linearised max abs(z)"], rows)
    worse_form = min(mc.data, key=lambda f: mc.data[f]["fraction_tracking"])
    any_r = next(iter(mc.results.values()))
    doc.p(
        f"Both controllers flew the same samples (same plants, same wind and noise), "
        f"{2 * samples} runs in {any_r.seconds:.1f} s with {any_r.jobs} worker process(es). For reference, the nominal plant on the `wind` scenario's own seed ends with a final error of "
        + ", ".join(f"{v:.3f} m/s ({k})" for k, v in mc.nominal_final_error.items())
        + f": the {ERROR_BOUND:g} m/s tracking bound is mostly a wind-rejection test, which the "
        f"'{worse_form}' formulation passes less often"
        + (" because it does not reject a slowly varying force (section 6)." if worse_form == "paper" else ".")
    )


def disturbance_prose(doc: Doc, dist: DisturbanceData) -> None:
    """Section 6: how error and recovery are measured, and the table per case and formulation."""
    durations = {label: scen.duration for label, scen, _t0 in dist.cases}
    rows = [[r["case"], r["formulation"], f"{r['peak_error']:.4f}", f"{r['final_error']:.2e}",
             fmt(r["recovery"], ".2f", none=f"never (within {durations[r['case']]:g} s)"), f"{r['slowest_pole']:.3g}"]
            for r in dist.rows]
    doc.h(2, "6. Disturbance rejection")
    doc.p(
        "Nonlinear plant, C controller, limits as configured, no reference. Error = max over axes of "
        f"|r - v| (true velocity). Recovery = time after the disturbance starts from which the error stays "
        f"below {RECOVERY_BAND:g} m/s until the end of the run. The paper's formulation (w = r only) "
        "cancels the plant's velocity integrators and keeps a closed-loop pole at -shift; the "
        "'disturbance' formulation adds an input-force channel to w."
    )
    doc.table(["disturbance", "formulation", "peak error [m/s]", "error at end [m/s]", "recovery [s]",
               "slowest closed-loop pole [rad/s]"], rows)
