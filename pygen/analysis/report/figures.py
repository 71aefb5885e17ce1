"""The report's figures (matplotlib, Agg), drawn from the data functions' traces.

Each function draws one or more PNG files into ``out`` and returns
``(file name, caption)`` per figure, in the order the document shows them.
matplotlib is imported on first use, so the data and prose modules load
without it.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from pygen.analysis.frequency import db, singular_values, weight_diagonal, weighted_peak
from pygen.analysis.report.data import DisturbanceData, FrequencyData, LqrData, MonteCarloData
from pygen.analysis.report.paper import AXES, RECOVERY_BAND
from pygen.analysis.report.study import Runs, Study, limits_label
from pygen.analysis.robustness import ERROR_BOUND, FINAL_WINDOW
from pygen.design.pipeline import Design

__all__ = ["Figure", "frequency_figures", "time_figure", "lqr_figure", "monte_carlo_figure", "disturbance_figure"]

#: (file name, caption) of one drawn figure.
Figure = tuple[str, str]
_COLORS = ("tab:blue", "tab:orange", "tab:green")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, out: Path, name: str, caption: str) -> Figure:
    fig.savefig(out / name, dpi=110)
    _pyplot().close(fig)
    return name, caption


def _weight_lines(ax: Any, d: Design, wname: str, w: np.ndarray) -> None:
    """1/|W| per axis; axes whose weights agree within 0.1 % share one line."""
    spec, cap = d.config.weights, d.config.synthesis.max_weight_pole
    paper = weight_diagonal(spec, wname, w)
    capped = weight_diagonal(spec, wname, w, cap)
    # "=" exact, "~" within 0.1 %
    groups: list[list[int]] = []
    for i in range(3):
        for g in groups:
            if np.allclose(np.abs(paper[:, g[0]]), np.abs(paper[:, i]), rtol=1e-3, atol=0.0):
                g.append(i)
                break
        else:
            groups.append([i])
    styles = (":", "-.", (0, (5, 2)))
    for g, st in zip(groups, styles):
        exact = all(np.allclose(paper[:, g[0]], paper[:, i], rtol=1e-12) for i in g)
        name = (" = " if exact else " ~ ").join(f"1/|W_{wname},{AXES[i]}|" for i in g)
        ax.semilogx(w, -db(paper[:, g[0]]), color="k", ls=st, lw=1.3, label=name)
        if not np.allclose(paper[:, g[0]], capped[:, g[0]]):
            ax.semilogx(w, -db(capped[:, g[0]]), color="0.6", ls=st, lw=0.9,
                        label=f"{name} as synthesised (pole cap {cap:g} rad/s)")


_CLOSED_LOOP_SPECS = (
    ("S", "S", "sensitivity S", "fig3_sensitivity.png",
     "Fig. 3 analogue: singular values of S with 1/|W_S| per axis", "lower right", (-160, 60)),
    ("T", "T", "complementary sensitivity T", "fig4_complementary.png",
     "Fig. 4 analogue: singular values of T with 1/|W_T| per axis", "lower left", (-200, 120)),
    ("KS", "C", "control sensitivity KS [N/(m/s)]", "fig_ks.png",
     "Singular values of KS (reference to force) with 1/|W_C| per axis", "lower left", (-240, 100)),
)


def _closed_loop_figure(curves: dict[str, Any], out: Path, spec: tuple) -> Figure:
    """One of Figs. 3, 4 and KS: singular values of both loops per preset with 1/|W|."""
    attr, wname, ylabel, fname, caption, loc, ylim = spec
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(curves), figsize=(13, 5), sharey=True, constrained_layout=True)
    axes = np.atleast_1d(axes)
    for ax, (preset, c) in zip(axes, curves.items()):
        d, full, disc = c["design"], c["full"], c["disc"]
        for k, (resp, style, label) in enumerate(((full, "-", f"full continuous ({d.synthesis.controller.nstates} states)"),
                                                  (disc, "--", f"reduced discrete ({d.discrete.sys.nstates} states, dt {d.discrete.dt:g} s)"))):
            sv = singular_values(getattr(resp, attr))
            color = "tab:blue" if k == 0 else "tab:orange"
            for i in range(sv.shape[1]):
                ax.semilogx(resp.w, db(sv[:, i]), style, color=color, lw=1.4 if k == 0 else 1.2,
                            label=f"sigma_i({attr}) {label}" if i == 0 else None)
        _weight_lines(ax, d, wname, full.w)
        ax.axvline(math.pi / d.discrete.dt, color="0.5", lw=0.8, ls=":")
        ax.text(math.pi / d.discrete.dt, 0.96, " Nyquist", transform=ax.get_xaxis_transform(),
                fontsize=8, color="0.4", va="top")
        ax.set_title(f"weights '{preset}', gamma {d.synthesis.gamma:.4g}")
        ax.set_xlabel("frequency [rad/s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc=loc)
    axes[0].set_ylabel(f"{ylabel} [dB]")
    axes[0].set_ylim(*ylim)
    fig.suptitle(caption)
    return _save(fig, out, fname, caption)


def _weighted_figure(curves: dict[str, Any], out: Path) -> Figure:
    """Fig. 5: weighted sensitivity and the whole T_zw against gamma."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(curves), figsize=(13, 5), sharey=True, constrained_layout=True)
    axes = np.atleast_1d(axes)
    lowest = 0.0
    for ax, (preset, c) in zip(axes, curves.items()):
        d, full, disc = c["design"], c["full"], c["disc"]
        cap = d.config.synthesis.max_weight_pole
        for resp, style, colors, label in ((full, "-", ("tab:blue", "tab:green"), "full continuous"),
                                           (disc, "--", ("tab:orange", "tab:red"), "reduced discrete")):
            ws_s, stacked = weighted_peak(resp, d.config.weights, cap)
            ax.semilogx(resp.w, db(ws_s), style, color=colors[0], lw=1.6, label=f"sigma_max(W_S S), {label}")
            ax.semilogx(resp.w, db(stacked), style, color=colors[1], lw=1.0,
                        label=f"sigma_max([W_S S; W_C KS; W_T T]), {label} (capped W)")
            lowest = min(lowest, float(db(ws_s).min()))
        ax.axhline(db(d.synthesis.gamma), color="k", lw=1, ls="-.", label=f"gamma = {d.synthesis.gamma:.4g}")
        ax.axhline(0.0, color="0.5", lw=0.8, ls=":", label="0 dB (= 1)")
        ax.axvline(math.pi / d.discrete.dt, color="0.5", lw=0.8, ls=":")
        ax.set_title(f"weights '{preset}'")
        ax.set_xlabel("frequency [rad/s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    axes[0].set_ylabel("gain [dB]")
    axes[0].set_ylim(10 * math.floor(lowest / 10) - 30, 10)
    caption = "Fig. 5 analogue: sigma_max(W_S S) and of the whole weighted loop, against gamma"
    fig.suptitle(caption)
    return _save(fig, out, "fig5_weighted.png", caption)


def frequency_figures(freq: FrequencyData, out: Path) -> list[Figure]:
    """Figs. 3, 4, KS and 5 for every preset's two loops."""
    figures = [_closed_loop_figure(freq.curves, out, spec) for spec in _CLOSED_LOOP_SPECS]
    figures.append(_weighted_figure(freq.curves, out))
    return figures


def time_figure(study: Study, runs: Runs, plant: str, fname: str, caption: str, out: Path) -> Figure:
    """Figs. 6-7 or 8-9: velocities and load angles of the main preset, limits on and off."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(13, 7.5), sharex=True, sharey="row", constrained_layout=True)
    for col, sat in enumerate((True, False)):
        result, m = runs.by_preset[(study.presets[0], sat, plant)]
        ax_v, ax_a = axes[0, col], axes[1, col]
        for i, axis in enumerate(AXES):
            ax_v.plot(result.time, result.velocity[:, i], color=_COLORS[i], label=f"V_{axis}")
            ax_v.plot(result.time, result.reference[:, i], color=_COLORS[i], ls="--", lw=0.9,
                      label=f"V_{axis}r")
        for j, name in enumerate(("phi_L", "theta_L")):
            a = m.angles[j]
            ax_a.plot(result.time, result.angles_deg[:, j], color=_COLORS[j],
                      label=f"{name} (peak {a.peak_deg:.1f} deg at {a.peak_time:.1f} s)")
            ax_a.plot([a.peak_time], [a.peak_deg], "o", color=_COLORS[j], ms=4)
        ax_v.set_title(f"limits {limits_label(study.cfg, sat)}; peak |F| {m.peak_force:.1f} N", fontsize=10)
        ax_v.grid(True, alpha=0.3)
        ax_a.grid(True, alpha=0.3)
        ax_a.set_xlabel("time [s]")
        ax_v.legend(fontsize=8, ncol=3, loc="upper right")
        ax_a.legend(fontsize=8, loc="upper right")
    axes[0, 0].set_ylabel("velocity [m/s] (NED)")
    axes[1, 0].set_ylabel("load angle [deg]")
    fig.suptitle(caption)
    return _save(fig, out, fname, caption)


def lqr_figure(study: Study, lqr: LqrData, out: Path) -> Figure:
    """H-infinity (solid) and LQR (dashed) on the paper pulses, limits on and off."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(13, 7.5), sharex=True, sharey="row", constrained_layout=True)
    for col, sat in enumerate((True, False)):
        hi, lq = lqr.runs[("paper", sat)]
        for i, axis in enumerate(AXES):
            axes[0, col].plot(hi.time, hi.velocity[:, i], color=_COLORS[i], label=f"V_{axis} H-inf")
            axes[0, col].plot(lq.time, lq.velocity[:, i], color=_COLORS[i], ls="--", label=f"V_{axis} LQR")
        for j, name in enumerate(("phi_L", "theta_L")):
            axes[1, col].plot(hi.time, hi.angles_deg[:, j], color=_COLORS[j], label=f"{name} H-inf")
            axes[1, col].plot(lq.time, lq.angles_deg[:, j], color=_COLORS[j], ls="--", label=f"{name} LQR")
        axes[0, col].set_title(f"paper pulses, nonlinear plant, limits {limits_label(study.cfg, sat)}", fontsize=10)
        for ax in axes[:, col]:
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8, ncol=2, loc="upper right")
        axes[1, col].set_xlabel("time [s]")
    axes[0, 0].set_ylabel("velocity [m/s] (NED)")
    axes[1, 0].set_ylabel("load angle [deg]")
    caption = "H-infinity (C, solid) vs LQR (full state, dashed) at equal vx rise time"
    fig.suptitle(caption)
    return _save(fig, out, "fig_lqr.png", caption)


def monte_carlo_figure(study: Study, mc: MonteCarloData, samples: int, out: Path) -> Figure:
    """Peak swing histogram, swing against m_L and final error against m_L."""
    plt = _pyplot()
    results = mc.results
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8), constrained_layout=True)
    colors = {"main": "tab:blue", "alt_form": "tab:red"}
    forms = {key: study.designs[key].config.synthesis.formulation for key in results}
    bins = None
    for key, r in results.items():
        sw = r.column("peak_swing_deg")
        sw = sw[np.isfinite(sw)]
        if bins is None:
            bins = np.linspace(0.0, max(5.0, float(np.nanmax(sw)) * 1.05), 30)
        axes[0].hist(sw, bins=bins, histtype="step", lw=2, color=colors[key], label=f"formulation '{forms[key]}'")
    axes[0].set_xlabel("peak load swing [deg]")
    axes[0].set_ylabel("samples")
    axes[0].set_title("peak swing distribution")
    axes[0].legend(fontsize=8)
    r = results["main"]
    sc = axes[1].scatter(r.column("m_L"), r.column("peak_swing_deg"), c=r.column("L"), cmap="viridis", s=14)
    fig.colorbar(sc, ax=axes[1], label="cable length L [m]")
    unstable = [o for o in r.outcomes if not o.stable]
    if unstable:
        axes[1].scatter([o.sample.m_L for o in unstable], [o.peak_swing_deg for o in unstable], marker="x",
                        color="r", label="not stable")
        axes[1].legend(fontsize=8)
    axes[1].set_xlabel("payload mass m_L [kg]")
    axes[1].set_ylabel("peak load swing [deg]")
    axes[1].set_title(f"peak swing vs m_L ('{study.designs['main'].config.synthesis.formulation}')")
    for key, rr in results.items():
        axes[2].scatter(rr.column("m_L"), rr.column("final_error"), s=12, alpha=0.7, color=colors[key],
                        label=f"'{forms[key]}': {rr.fraction_tracking:.0%} tracking")
    axes[2].axhline(ERROR_BOUND, color="k", ls="--", lw=1, label=f"{ERROR_BOUND:g} m/s bound")
    axes[2].set_yscale("log")
    axes[2].set_xlabel("payload mass m_L [kg]")
    axes[2].set_ylabel(f"max abs(r - v), last {FINAL_WINDOW:g} s [m/s]")
    axes[2].set_title("final velocity error vs m_L")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    caption = f"Monte Carlo ({samples} samples per formulation): swing and final velocity error"
    fig.suptitle(caption)
    return _save(fig, out, "fig_monte_carlo.png", caption)


def disturbance_figure(dist: DisturbanceData, out: Path) -> Figure:
    """Velocity error after each force disturbance, both formulations, log scale."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), sharey=True, constrained_layout=True)
    styles = {"paper": ("tab:blue", "-"), "disturbance": ("tab:red", "--")}
    for ax, (label, _, t0) in zip(axes, dist.cases):
        for (lab, form), (t, err) in dist.traces.items():
            if lab != label:
                continue
            color, ls = styles.get(form, ("k", ":"))
            ax.semilogy(t, np.maximum(err, 1e-9), color=color, ls=ls, label=f"formulation '{form}'")
        ax.axhline(RECOVERY_BAND, color="k", lw=0.8, ls=":", label=f"{RECOVERY_BAND:g} m/s")
        ax.axvline(t0, color="0.5", lw=0.8)
        ax.set_title(label.replace("`", "'"), fontsize=10)
        ax.set_xlabel("time [s]")
        ax.set_ylim(1e-6, 2.0)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    axes[0].set_ylabel("velocity error max abs(r - v) [m/s]")
    caption = "Velocity error after a force disturbance: paper formulation vs 'disturbance' formulation"
    fig.suptitle(caption)
    return _save(fig, out, "fig_disturbance.png", caption)
