"""Reproduction report: the paper's figures and tables next to what pygen measures.

:func:`build_report` runs every analysis into plain data (:class:`Report`,
JSON-able ``data``), draws the figures (matplotlib, Agg) into a directory and
renders one document as Markdown (``report.md``) and HTML (``report.html``)
from the same blocks. Sections:

1. frequency domain (paper Figs. 3-5): S, T, KS and W_S S of the full
   continuous and the reduced discrete loop, with the measured slopes;
2. time domain (Figs. 6-9): the paper's pulses on the linear and the nonlinear
   plant with the generated C controller, force limits on and off;
3. "paper vs pygen" table for both weight presets, both limit settings and
   both plants, the paper's numbers quoted as data, and measured reasons for
   the differences;
4. LQR baseline (:mod:`pygen.analysis.lqr`);
5. Monte Carlo robustness (:mod:`pygen.analysis.robustness`);
6. disturbance rejection, paper formulation vs ``disturbance``.

Every number in the document is computed here or in the modules it calls,
except the values in :data:`PAPER`, which are typed in from the paper and
always labelled as quoted.
"""
from __future__ import annotations

import dataclasses
import html
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from host_sim.metrics import compute_metrics
from host_sim.plant_fast import linear_plant, nonlinear_plant
from host_sim.reference import Float64Controller
from host_sim.scenarios import ForceStep, Scenario, get_scenario
from host_sim.simulate import CController, DoubleController, simulate
from pygen.analysis.frequency import db, frequency_grid, loop_response, singular_values, slope_db_per_decade, weight_diagonal, weighted_peak
from pygen.analysis.lqr import StateFeedback, rise_time, simulate_state_feedback, tune_lqr
from pygen.analysis.robustness import ERROR_BOUND, FINAL_WINDOW, McResult, RANGES, STABILITY_RULE, TRACKING_RULE, VEHICLE_RANGES, percentiles, run_monte_carlo
from pygen.codegen.render import generate, spec_from_design
from pygen.core.config import DesignConfig, WEIGHT_PRESETS, config_from_dict, config_to_dict
from pygen.core.errors import DesignError
from pygen.core.limits import force_limits
from pygen.core.linearise import LinearPlant, numeric_jacobians, reduce_to_velocity_model
from pygen.core.model import PlantParams
from pygen.core.ss import from_control, ss_freqresp, to_control
from pygen.design.pipeline import Design, run_design
from pygen.design.synthesis import generalised_plant, synthesise
from pygen.design.weights import build_weights

__all__ = [
    "PAPER",
    "FIGURES",
    "RECOVERY_BAND",
    "Report",
    "build_report",
    "recovery_time",
    "zero_thrust_plant",
    "render_markdown",
    "render_html",
    "write_report",
]

#: Values quoted from the paper (Section IV and the abstract). Data to compare against.
PAPER: dict[str, Any] = {
    "gamma": 0.00567,
    "order": 7,
    "slope_S": (39.02, 35.68, 38.51),  # dB/dec, "slope starting in", Fig. 3
    "slope_T": (-39.99, -40.01, -42.06),  # dB/dec at high frequency, Fig. 4
    "vz_reach": 2.6,  # s, "achieving the reference velocity V_z in 2.6 seconds"
    "linear": {
        "overshoot": (1.0, 1.0, 0.8),  # m/s, vx vy vz
        "settling": (35.2, 37.7, 17.7),  # s, "settling time ... at +-2 %"
        "phi": (68.4, 29.9),  # deg, s
        "theta": (-67.6, 25.5),
    },
    "nonlinear": {
        "overshoot": (1.001, 0.9, 0.83),
        "settling": (35.1, 37.7, 17.6),
        "phi": (16.5, 26.6),
        "theta": (-13.9, 21.7),
    },
    "lqr_reduction": 0.5,  # abstract: "up to a 50% reduction in load oscillations compared to ... LQR"
}

FIGURES = (
    "fig3_sensitivity.png",
    "fig4_complementary.png",
    "fig_ks.png",
    "fig5_weighted.png",
    "fig6_7_linear.png",
    "fig8_9_nonlinear.png",
    "fig_lqr.png",
    "fig_monte_carlo.png",
    "fig_disturbance.png",
)

RECOVERY_BAND = 0.01  # m/s
_AXES = "xyz"
_S_BANDS = ((1e-2, 1e-1), (1e-1, 1.0))  # rad/s, low-frequency slope of S
_T_BAND_CONT = (1e2, 1e3)  # rad/s, high-frequency slope of T (continuous loop)
_T_BAND_DISC = (30.0, 300.0)  # rad/s, the same below Nyquist (discrete loop, dt = 0.01)
_GUST_START = 5.0


# ----------------------------------------------------------------------------- document blocks


@dataclass
class Doc:
    """Ordered blocks rendered both as Markdown and as HTML."""

    blocks: list[tuple] = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", level, text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def ul(self, items: list[str]) -> None:
        self.blocks.append(("ul", list(items)))

    def table(self, header: list[str], rows: list[list[str]]) -> None:
        self.blocks.append(("table", list(header), [list(r) for r in rows]))

    def img(self, path: str, caption: str) -> None:
        self.blocks.append(("img", path, caption))


def render_markdown(doc: Doc) -> str:
    """The blocks as GitHub-flavoured Markdown."""
    out: list[str] = []
    for b in doc.blocks:
        kind = b[0]
        if kind == "h":
            out.append("#" * b[1] + " " + b[2])
        elif kind == "p":
            out.append(b[1])
        elif kind == "ul":
            out.append("\n".join(f"- {item}" for item in b[1]))
        elif kind == "table":
            header, rows = b[1], b[2]
            lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
            lines += ["| " + " | ".join(r) + " |" for r in rows]
            out.append("\n".join(lines))
        elif kind == "img":
            out.append(f"![{b[2]}]({b[1]})\n\n*{b[2]}*")
    return "\n\n".join(out) + "\n"


def _inline_html(text: str) -> str:
    t = html.escape(text)
    parts = t.split("**")
    t = "".join(f"<b>{p}</b>" if i % 2 else p for i, p in enumerate(parts))
    parts = t.split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


def render_html(doc: Doc, title: str) -> str:
    """The blocks as one self-contained HTML page (figures referenced by relative path)."""
    body: list[str] = []
    for b in doc.blocks:
        kind = b[0]
        if kind == "h":
            body.append(f"<h{b[1]}>{_inline_html(b[2])}</h{b[1]}>")
        elif kind == "p":
            body.append(f"<p>{_inline_html(b[1])}</p>")
        elif kind == "ul":
            body.append("<ul>" + "".join(f"<li>{_inline_html(i)}</li>" for i in b[1]) + "</ul>")
        elif kind == "table":
            head = "".join(f"<th>{_inline_html(c)}</th>" for c in b[1])
            rows = "".join("<tr>" + "".join(f"<td>{_inline_html(c)}</td>" for c in r) + "</tr>" for r in b[2])
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
        elif kind == "img":
            body.append(f'<figure><img src="{html.escape(b[1])}" alt="{html.escape(b[2])}">'
                        f"<figcaption>{_inline_html(b[2])}</figcaption></figure>")
    style = ("body{font-family:sans-serif;max-width:1200px;margin:2em auto;line-height:1.4}"
             "table{border-collapse:collapse;margin:1em 0;font-size:90%}"
             "td,th{border:1px solid #bbb;padding:3px 6px;text-align:left}th{background:#eee}"
             "img{max-width:100%}figcaption{font-style:italic}")
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
            f"<style>{style}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


# ----------------------------------------------------------------------------- helpers


def _fmt(v: float | None, spec: str = ".3f", none: str = "-") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return none
    return format(v, spec)


def _triple(values, spec: str) -> str:
    return " / ".join(_fmt(v, spec) for v in values)


def _variant(cfg: DesignConfig, preset: str | None = None, **sections: dict) -> DesignConfig:
    """``cfg`` with a weight preset's defaults and/or section values replaced."""
    raw = config_to_dict(cfg)
    if preset is not None and preset != cfg.weights.preset:
        raw["weights"] = {"preset": preset}
    for name, values in sections.items():
        raw[name].update(values)
    return config_from_dict(raw)


def _with_limits(design: Design, saturation: bool) -> Design:
    cfg = design.config
    lim = dataclasses.replace(cfg.limits, saturation=saturation)
    return dataclasses.replace(design, config=dataclasses.replace(cfg, limits=lim))


def _limits_label(cfg: DesignConfig, saturation: bool) -> str:
    if not saturation:
        return "off"
    lo, hi = force_limits(cfg.plant, cfg.limits)
    return f"on (x, y ±{hi[0]:.1f} N; z [{lo[2]:.1f}, {hi[2]:.1f}] N)"


def zero_thrust_plant(params: PlantParams, step: float = 1e-6) -> LinearPlant:
    """7-state Jacobian of the nonlinear model at rest with zero force (free fall).

    The authors' code linearises there (``shared/reference/NOTES.md``); the
    state is not an equilibrium (it falls at g), and the pendulum has no
    gravity stiffness. Central differences of :func:`pygen.core.model.state_derivative`.
    """
    F0 = np.zeros(3)
    A, B = numeric_jacobians(params, step, force=F0)
    plant = reduce_to_velocity_model(A, B, params)
    return dataclasses.replace(plant, trim_force=F0)


def recovery_time(time_s: np.ndarray, error: np.ndarray, onset: float, band: float = RECOVERY_BAND) -> float | None:
    """Time after ``onset`` from which ``error`` stays below ``band`` until the end; ``None``: never."""
    idx = np.nonzero((time_s >= onset) & (error >= band))[0]
    if len(idx) == 0:
        return 0.0
    k = int(idx[-1])
    if k == len(time_s) - 1:
        return None
    return float(time_s[k + 1] - onset)


def _swing(m: Any) -> float:
    """Largest |phi_L| or |theta_L| of a :class:`host_sim.metrics.Metrics` [deg]."""
    return max(abs(a.peak_deg) for a in m.angles)


def _pulse(m: Any, axis: str) -> Any:
    return next(p for p in m.pulses if p.axis == axis)


def _edge_phrase(t: float, scenario: Any) -> str:
    """'1.6 s after vy rises': the latest reference edge at or before ``t``."""
    edges = []
    for p in scenario.pulses:
        edges.append((p.start, f"v{_AXES[p.axis]} rises"))
        edges.append((p.start + p.width, f"v{_AXES[p.axis]} falls"))
    before = [e for e in edges if e[0] <= t + 1e-9]
    if not before:
        return f"at {t:.1f} s"
    t0, what = max(before)
    return f"{t - t0:.1f} s after {what}"


# ----------------------------------------------------------------------------- the report


@dataclass
class Report:
    """The document, its machine-readable numbers and the figure files written."""

    doc: Doc
    data: dict[str, Any]
    figures: list[str]
    seconds: float


class _Builder:
    def __init__(self, cfg: DesignConfig, out: Path, mc: int, seed: int, jobs: int,
                 log: Callable[[str], None], progress: Callable[[int, int], None] | None,
                 scheduler: str | None = None) -> None:
        self.cfg, self.out, self.mc, self.seed, self.jobs = cfg, out, mc, seed, jobs
        self.log, self.progress, self.scheduler = log, progress, scheduler
        self.doc = Doc()
        self.data: dict[str, Any] = {}
        self.figures: list[str] = []
        self._codes: dict[tuple, Any] = {}
        self._controllers: dict[tuple, Any] = {}
        self._plt = None

    # -- shared machinery

    @property
    def plt(self):
        if self._plt is None:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            self._plt = plt
        return self._plt

    def save(self, fig, name: str) -> str:
        fig.savefig(self.out / name, dpi=110)
        self.plt.close(fig)
        self.figures.append(name)
        return name

    def code(self, key: str, saturation: bool):
        k = (key, saturation)
        if k not in self._codes:
            self._codes[k] = generate(spec_from_design(_with_limits(self.designs[key], saturation)))
        return self._codes[k]

    def run_c(self, key: str, saturation: bool, plant_kind: str, scenario, params: PlantParams | None = None):
        """Fresh C controller run; returns (SimResult, Metrics)."""

        design = self.designs[key]
        params = params or design.config.plant
        plant = nonlinear_plant(params) if plant_kind == "nonlinear" else linear_plant(design.plant, params)
        result = simulate(CController.from_code(self.code(key, saturation)), plant, scenario)
        return result, compute_metrics(result, params)

    # -- designs

    def make_designs(self) -> None:
        cfg = self.cfg
        other_form = "disturbance" if cfg.synthesis.formulation == "paper" else "paper"
        self.keys = {"main": "main", "alt_form": other_form}
        self.presets = [cfg.weights.preset] + [p for p in WEIGHT_PRESETS if p != cfg.weights.preset]
        self.designs: dict[str, Design] = {"main": run_design(cfg)}
        for p in self.presets[1:]:
            self.designs[p] = run_design(_variant(cfg, preset=p))
        self.designs["alt_form"] = run_design(_variant(cfg, synthesis={"formulation": other_form}))
        self.preset_key = {self.presets[0]: "main", **{p: p for p in self.presets[1:]}}
        self.data["designs"] = {
            k: {"gamma": d.synthesis.gamma, "preset": d.config.weights.preset,
                "formulation": d.config.synthesis.formulation, "order_full": d.synthesis.controller.nstates,
                "order_reduced": d.reduction.controller.nstates, "dt": d.discrete.dt,
                "norm_uncapped": d.norm_uncapped}
            for k, d in self.designs.items()
        }

    # -- 1. frequency domain

    def frequency(self) -> None:
        self.log("frequency domain")
        doc = self.doc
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
        w = frequency_grid(1e-5, 1e5, 1400)
        curves: dict[str, dict[str, Any]] = {}
        slope_rows = []
        fdata: dict[str, Any] = {}
        for preset in self.presets:
            d = self.designs[self.preset_key[preset]]
            wd = frequency_grid(1e-5, 1e5, 900, d.discrete.dt)
            full = loop_response(d.plant, d.synthesis.controller, w, label="full continuous")
            disc = loop_response(d.plant, d.discrete.sys, wd, d.discrete.dt, label="reduced discrete")
            curves[preset] = {"design": d, "full": full, "disc": disc}
            entry: dict[str, Any] = {}
            for name, resp, t_band in (("full", full, _T_BAND_CONT), ("discrete", disc, _T_BAND_DISC)):
                s_sl = [[slope_db_per_decade(resp.w, np.abs(resp.S[:, i, i]), *band) for i in range(3)]
                        for band in _S_BANDS]
                t_sl = [slope_db_per_decade(resp.w, np.abs(resp.T[:, i, i]), *t_band) for i in range(3)]
                ks_sl = [slope_db_per_decade(resp.w, np.abs(resp.KS[:, i, i]), *t_band) for i in range(3)]
                ws_s, stacked = weighted_peak(resp, d.config.weights, d.config.synthesis.max_weight_pole)
                ssv = singular_values(resp.S)[:, 0]
                ws_diag = np.abs(weight_diagonal(d.config.weights, "S", resp.w, d.config.synthesis.max_weight_pole)
                                 * np.diagonal(resp.S, axis1=1, axis2=2)).max(axis=0)
                tsv = singular_values(resp.T)[:, 0]
                entry[name] = {
                    "slope_S": s_sl, "slope_T": t_sl, "slope_KS": ks_sl, "T_band": list(t_band),
                    "peak_S": float(ssv.max()), "peak_S_w": float(resp.w[np.argmax(ssv)]),
                    "peak_T": float(tsv.max()),
                    "peak_WsS": float(ws_s.max()), "peak_WsS_w": float(resp.w[np.argmax(ws_s)]),
                    "peak_WsS_per_axis": [float(v) for v in ws_diag],
                    "peak_Tzw": float(stacked.max()),
                }
                slope_rows.append([
                    preset, "full continuous" if name == "full" else f"reduced discrete (dt {d.discrete.dt:g} s)",
                    _triple(s_sl[0], ".1f"), _triple(s_sl[1], ".1f"),
                    f"{_triple(t_sl, '.1f')} ({t_band[0]:g}-{t_band[1]:g})",
                    f"{ssv.max():.3f}", f"{tsv.max():.3f}",
                    f"{ws_s.max():.5f} at {resp.w[np.argmax(ws_s)]:.3g}",
                    f"{stacked.max():.5f} (gamma {d.synthesis.gamma:.5f})",
                ])
            fdata[preset] = entry
        slope_rows.append(["paper (quoted)", "MATLAB design, order 7", _triple(PAPER["slope_S"], ".2f"), "-",
                           _triple(PAPER["slope_T"], ".2f"), "-", "-", "-", f"(gamma {PAPER['gamma']})"])
        self.data["frequency"] = fdata
        doc.table(
            ["weights", "loop", "S slope x/y/z [dB/dec] 0.01-0.1 rad/s", "S slope 0.1-1 rad/s",
             "T slope x/y/z [dB/dec] (band, rad/s)", "peak sigma(S)", "peak sigma(T)",
             "peak sigma(W_S S) at [rad/s]", "peak sigma(T_zw), capped weights"],
            slope_rows,
        )
        self._freq_figures(curves)

    def _freq_figures(self, curves: dict[str, Any]) -> None:
        plt = self.plt
        specs = (
            ("S", "S", "sensitivity S", "fig3_sensitivity.png",
             "Fig. 3 analogue: singular values of S with 1/|W_S| per axis", "lower right", (-160, 60)),
            ("T", "T", "complementary sensitivity T", "fig4_complementary.png",
             "Fig. 4 analogue: singular values of T with 1/|W_T| per axis", "lower left", (-200, 120)),
            ("KS", "C", "control sensitivity KS [N/(m/s)]", "fig_ks.png",
             "Singular values of KS (reference to force) with 1/|W_C| per axis", "lower left", (-240, 100)),
        )
        for attr, wname, ylabel, fname, caption, loc, ylim in specs:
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
                self._weight_lines(ax, d, wname, full.w)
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
            self.doc.img(self.save(fig, fname), caption)
        # Fig. 5: weighted sensitivity and the whole T_zw against gamma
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
        self.doc.img(self.save(fig, "fig5_weighted.png"), caption)

    def _weight_lines(self, ax, d: Design, wname: str, w: np.ndarray) -> None:
        spec, cap = d.config.weights, d.config.synthesis.max_weight_pole
        paper = weight_diagonal(spec, wname, w)
        capped = weight_diagonal(spec, wname, w, cap)
        # axes whose weights agree within 0.1 % share one line ("=" exact, "~" within 0.1 %)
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
            name = (" = " if exact else " ~ ").join(f"1/|W_{wname},{_AXES[i]}|" for i in g)
            ax.semilogx(w, -db(paper[:, g[0]]), color="k", ls=st, lw=1.3, label=name)
            if not np.allclose(paper[:, g[0]], capped[:, g[0]]):
                ax.semilogx(w, -db(capped[:, g[0]]), color="0.6", ls=st, lw=0.9,
                            label=f"{name} as synthesised (pole cap {cap:g} rad/s)")

    # -- 2. time domain and 3. the comparison table

    def time_domain(self) -> None:

        self.log("time domain")
        scenario = get_scenario("paper")
        runs: dict[tuple, Any] = {}
        for preset in self.presets:
            key = self.preset_key[preset]
            for sat in (self.cfg.limits.saturation, not self.cfg.limits.saturation):
                for plant in ("linear", "nonlinear"):
                    runs[(preset, sat, plant)] = self.run_c(key, sat, plant, scenario)
        self.runs = runs
        # the paper's own formulation, side by side with a default that is not it (issue 12)
        self.paper_form_runs: dict[tuple, Any] = {}
        if self.cfg.synthesis.formulation != "paper":
            for sat in (self.cfg.limits.saturation, not self.cfg.limits.saturation):
                for plant in ("linear", "nonlinear"):
                    self.paper_form_runs[(sat, plant)] = self.run_c("alt_form", sat, plant, scenario)
        doc = self.doc
        doc.h(2, "2. Time domain (paper Figs. 6-9)")
        doc.p(
            "The paper's reference: 5 m/s pulses, 15 s wide, rising at 15 s (vz), 20 s (vx), 25 s (vy); 60 s; "
            "no wind, no noise. Controller: the generated float32 C (host build), "
            f"weights '{self.presets[0]}'. Left: force limits "
            f"{_limits_label(self.cfg, True)} with conditional anti-windup (pygen's default); right: "
            "limits off, as in the paper's simulation. Axes are NED (positive vz is a descent)."
        )
        for plant, fname, figs in (("linear", "fig6_7_linear.png", "Figs. 6-7"),
                                   ("nonlinear", "fig8_9_nonlinear.png", "Figs. 8-9")):
            caption = f"{figs} analogue: velocities and load angles, {plant} plant, C controller"
            self._time_figure(plant, fname, caption)

    def _time_figure(self, plant: str, fname: str, caption: str) -> None:
        plt = self.plt
        fig, axes = plt.subplots(2, 2, figsize=(13, 7.5), sharex=True, sharey="row", constrained_layout=True)
        colors = ("tab:blue", "tab:orange", "tab:green")
        for col, sat in enumerate((True, False)):
            result, m = self.runs[(self.presets[0], sat, plant)]
            ax_v, ax_a = axes[0, col], axes[1, col]
            for i, axis in enumerate(_AXES):
                ax_v.plot(result.time, result.velocity[:, i], color=colors[i], label=f"V_{axis}")
                ax_v.plot(result.time, result.reference[:, i], color=colors[i], ls="--", lw=0.9,
                          label=f"V_{axis}r")
            for j, name in enumerate(("phi_L", "theta_L")):
                a = m.angles[j]
                ax_a.plot(result.time, result.angles_deg[:, j], color=colors[j],
                          label=f"{name} (peak {a.peak_deg:.1f} deg at {a.peak_time:.1f} s)")
                ax_a.plot([a.peak_time], [a.peak_deg], "o", color=colors[j], ms=4)
            ax_v.set_title(f"limits {_limits_label(self.cfg, sat)}; peak |F| {m.peak_force:.1f} N", fontsize=10)
            ax_v.grid(True, alpha=0.3)
            ax_a.grid(True, alpha=0.3)
            ax_a.set_xlabel("time [s]")
            ax_v.legend(fontsize=8, ncol=3, loc="upper right")
            ax_a.legend(fontsize=8, loc="upper right")
        axes[0, 0].set_ylabel("velocity [m/s] (NED)")
        axes[1, 0].set_ylabel("load angle [deg]")
        fig.suptitle(caption)
        self.doc.img(self.save(fig, fname), caption)

    def comparison_table(self) -> None:
        doc = self.doc
        doc.h(2, "3. Paper vs pygen")
        doc.p(
            "Rows marked **paper (quoted)** are typed in from the paper's Section IV (data to compare "
            "against, not results). pygen rows are measured on fresh runs of the generated C "
            "(`host_sim.metrics.compute_metrics`): overshoot = max of `v - A` over the pulse; 2 % settling "
            "= time **after the rising edge** from which `|v - A| <= 0.02 |A|` holds until the falling edge; "
            "peak load angle = signed value of largest magnitude over the 60 s run and its time. The paper does "
            "not say from when its settling times count; read as absolute times its vz value (17.7 s) is 2.7 s "
            "after the 15 s edge, consistent with its 'V_z in 2.6 seconds', so they are printed as given. "
            f"pygen rows use the design's formulation ('{self.cfg.synthesis.formulation}')"
            + ("; rows marked formulation 'paper' fly the paper's own S/KS/T formulation (w = r only), "
               "the same weights, side by side." if self.paper_form_runs else ".")
        )
        header = ["source", "weights", "limits", "plant", "gamma", "overshoot vx / vy / vz [m/s]",
                  "2% settling vx / vy / vz [s]", "peak phi_L [deg] at [s]", "peak theta_L [deg] at [s]",
                  "peak abs(F) [N]"]
        rows = []
        table = []

        edges = [p.start for p in sorted(get_scenario("paper").pulses, key=lambda p: p.axis)]
        for plant in ("linear", "nonlinear"):
            q = PAPER[plant]
            after = [v - e for v, e in zip(q["settling"], edges)]
            rows.append(["paper (quoted)", "paper (eqs. 14-16)", "none (not modelled)", plant, f"{PAPER['gamma']}",
                         _triple(q["overshoot"], ".3f"),
                         f"{_triple(q['settling'], '.1f')} (= {_triple(after, '.1f')} after the edges)",
                         f"{q['phi'][0]:.1f} at {q['phi'][1]:.1f}", f"{q['theta'][0]:.1f} at {q['theta'][1]:.1f}", "-"])
        formulation = self.cfg.synthesis.formulation
        variants = [((preset, sat, plant), self.preset_key[preset], preset, formulation, run)
                    for (preset, sat, plant), run in self.runs.items()]
        variants += [((self.presets[0], sat, plant), "alt_form", f"{self.presets[0]}, formulation 'paper'", "paper", run)
                     for (sat, plant), run in self.paper_form_runs.items()]
        for (preset, sat, plant), key, label, form, (result, m) in variants:
            d = self.designs[key]
            by_axis = {p.axis: p for p in m.pulses}
            ov = [by_axis[a].overshoot for a in _AXES]
            se = [by_axis[a].settling_time for a in _AXES]
            phi, theta = m.angles
            rows.append(["pygen", label, _limits_label(self.cfg, sat), plant, f"{d.synthesis.gamma:.5f}",
                         _triple(ov, ".4f"), _triple(se, ".2f"),
                         f"{phi.peak_deg:.2f} at {phi.peak_time:.2f}", f"{theta.peak_deg:.2f} at {theta.peak_time:.2f}",
                         f"{m.peak_force:.1f}"])
            table.append({"preset": preset, "formulation": form, "saturation": sat, "plant": plant, "gamma": d.synthesis.gamma,
                          "overshoot": ov, "settling": se, "phi": [phi.peak_deg, phi.peak_time],
                          "theta": [theta.peak_deg, theta.peak_time], "peak_force": m.peak_force})
        self.data["paper_vs_pygen"] = table
        self.data["paper_quoted"] = PAPER
        doc.table(header, rows)

    # -- why they differ

    def differences(self) -> None:
        import control as ct



        self.log("differences")
        cfg = self.cfg
        main = self.designs["main"]
        fq = self.data["frequency"]
        scenario = get_scenario("paper")
        facts: dict[str, Any] = {}
        # gamma: the whole design with the shift and the weight-pole cap 10x either way
        s = cfg.synthesis
        sens: dict[str, float | str] = {}
        for label, raw in ((f"shift {s.shift * 0.1:g}", {"shift": s.shift * 0.1}),
                           (f"shift {s.shift * 10:g}", {"shift": s.shift * 10}),
                           (f"pole cap {s.max_weight_pole * 0.1:g}", {"max_weight_pole": s.max_weight_pole * 0.1}),
                           (f"pole cap {s.max_weight_pole * 10:g}", {"max_weight_pole": s.max_weight_pole * 10})):
            try:
                sens[label] = run_design(_variant(cfg, synthesis=raw)).synthesis.gamma
            except DesignError as exc:
                sens[label] = f"fails ({exc})"
        # ... and the linearisation point (one coupled synthesis each, same routine for both plants)
        weights = build_weights(cfg.weights, s.max_weight_pole)
        p0 = zero_thrust_plant(cfg.plant)
        syn0 = synthesise(generalised_plant(p0, weights, s), s)
        gamma_hover_coupled = synthesise(generalised_plant(main.plant, weights, s), s).gamma
        facts["gamma_sensitivity"] = sens
        facts["gamma_linearisation"] = {"hover": gamma_hover_coupled, "zero_thrust": syn0.gamma}
        # the zero-thrust linear model in closed loop (full order: its angle modes are unobservable)
        K0 = from_control(ct.sample_system(to_control(syn0.controller), main.discrete.dt, method=main.discrete.method))
        ctrl0 = DoubleController(inner=Float64Controller(K0.A, K0.B, K0.C, K0.D, np.asarray(p0.trim_force)),
                                 dt=main.discrete.dt)
        r0 = simulate(ctrl0, linear_plant(p0, cfg.plant), scenario)
        m0 = compute_metrics(r0, cfg.plant)
        k_end = int(np.searchsorted(r0.time, 34.9))
        facts["zero_thrust"] = {
            "stiffness_hover": float(main.plant.A[5, 0]), "stiffness_zero": float(p0.A[5, 0]),
            "peak_theta": m0.angles[1].peak_deg, "theta_at_34_9": float(r0.angles_deg[k_end, 1]),
            "peak_phi": m0.angles[0].peak_deg,
        }
        key0 = self.presets[0]
        other = self.presets[1] if len(self.presets) > 1 else None
        lin_off = self.runs[(key0, False, "linear")]
        nl_off = self.runs[(key0, False, "nonlinear")]
        facts["hover_linear_theta_at_34_9"] = float(lin_off[0].angles_deg[k_end, 1])
        # reduction and discretisation: full-order controller (same method and dt) vs reduced, float64, no limits
        Kf = from_control(ct.sample_system(to_control(main.synthesis.controller), main.discrete.dt,
                                           method=main.discrete.method))
        full_ctrl = DoubleController(inner=Float64Controller(Kf.A, Kf.B, Kf.C, Kf.D, main.plant.trim_force),
                                     dt=main.discrete.dt)
        mf = compute_metrics(simulate(full_ctrl, nonlinear_plant(cfg.plant), scenario), cfg.plant)
        mr = compute_metrics(simulate(DoubleController.from_design(main), nonlinear_plant(cfg.plant), scenario), cfg.plant)
        w = frequency_grid(1e-3, 0.3 * math.pi / main.discrete.dt, 400)
        full = loop_response(main.plant, main.synthesis.controller, w)
        disc = loop_response(main.plant, main.discrete.sys, w, main.discrete.dt)
        dS = float(np.max(np.abs(db(singular_values(full.S)[:, 0]) - db(singular_values(disc.S)[:, 0]))))
        facts["reduction"] = {"swing_full": _swing(mf), "swing_reduced": _swing(mr), "max_dS_db": dS,
                              "w_max": float(w[-1])}
        # x/y symmetry of the reduced controller
        K100 = ss_freqresp(main.reduction.controller, np.array([100.0]))[0]
        facts["reduced_xy_gain_100"] = [float(db(K100[0, 0])), float(db(K100[1, 1]))]
        hsv = main.reduction.hankel_singular_values
        n_red = main.reduction.controller.nstates
        facts["hsv_cut"] = [float(hsv[n_red - 1]), float(hsv[n_red])] if len(hsv) > n_red else None
        # speed
        facts["rise_vz_off"] = rise_time(lin_off[0].time, lin_off[0].velocity[:, 2], 15.0, 5.0)
        facts["settle_vz_off"] = _pulse(lin_off[1], "z").settling_time
        facts["max_overshoot"] = {p: max(max(q.overshoot for q in m.pulses) for (pp, _, _), (_, m) in self.runs.items()
                                         if pp == p) for p in self.presets}
        self.data["differences"] = facts

        fm = fq[key0]["full"]
        sens_txt = ", ".join(f"{k} -> {v:.5f}" if isinstance(v, float) else f"{k} {v}" for k, v in sens.items())
        gl = facts["gamma_linearisation"]
        per_axis = fm["peak_WsS_per_axis"]
        worst_axis = int(np.argmax(per_axis))
        bg = tuple(getattr(main.synthesis, "block_gammas", ()) or ())
        blocks = tuple(getattr(main, "blocks", ()) or ())
        if len(bg) > 1 and len(bg) == len(blocks):
            names = ["/".join(_AXES[a] for a in b.axes) for b in blocks]
            least = min(bg)
            block_txt = (
                " Synthesised per block (structure '" + str(cfg.synthesis.structure) + "'), the optimal gammas are "
                + ", ".join(f"{n} {g:.5f}" for n, g in zip(names, bg))
                + f": without the worst block, gamma would be {least:.5f}, "
                f"{abs(least - PAPER['gamma']) / PAPER['gamma']:.0%} from the paper's value."
            )
        else:
            block_txt = ""
        items = [
            f"**gamma** ({main.synthesis.gamma:.5f} vs the paper's {PAPER['gamma']}): ours is set by "
            f"sigma(W_S S), which peaks at {fm['peak_WsS']:.5f} near {fm['peak_WsS_w']:.3g} rad/s; per axis the "
            f"peaks of |W_S,ii S_ii| are {_triple(per_axis, '.5f')}, so the {_AXES[worst_axis]} axis (W_S corner "
            f"{cfg.weights.w_bs[worst_axis]:g} rad/s) sets it.{block_txt} The shift ({s.shift:g} rad/s) and the pole "
            f"cap ({s.max_weight_pole:g} rad/s) are far from that frequency; the whole design with them changed "
            f"10x: {sens_txt}. The linearisation point "
            f"neither: one coupled synthesis gives {gl['hover']:.5f} at hover and {gl['zero_thrust']:.5f} at zero "
            "thrust."
            + (f" The '{other}' weights give {self.designs[other].synthesis.gamma:.5f}." if other else "")
            + " So the printed gamma is not explained by our regularisation, pole cap or plant; state scaling "
            "(MATLAB's) does not change the optimal norm of a given problem, so it most likely belongs to other "
            "weights than the printed ones. The pole cap does matter for what is guaranteed: with the paper's "
            f"uncapped weights the same controller has ||T_zw|| = {main.norm_uncapped:.3f}.",
        ]
        if other:
            fo = fq[other]["full"]
            items.append(
                f"**S and T slopes**: with the printed first-order W_S our S rises at "
                f"{_triple(fm['slope_S'][0], '.1f')} dB/dec (0.01-0.1 rad/s); the '{other}' preset (squared W_S) "
                f"gives {_triple(fo['slope_S'][0], '.1f')} dB/dec there (z: {fo['slope_S'][1][2]:.1f} at 0.1-1 rad/s), "
                f"matching the paper's {_triple(PAPER['slope_S'], '.2f')}. T at {_T_BAND_CONT[0]:g}-"
                f"{_T_BAND_CONT[1]:g} rad/s falls at {_triple(fo['slope_T'], '.1f')} ('{other}') and "
                f"{_triple(fm['slope_T'], '.1f')} ('{key0}') dB/dec against the paper's "
                f"{_triple(PAPER['slope_T'], '.2f')}: z matches, x and y fall 20 dB/dec faster in both presets "
                f"because our x/y controller channels roll off faster (KS: {_triple(fm['slope_KS'], '.1f')} "
                "dB/dec in the same band)."
            )
        zt = facts["zero_thrust"]
        items.append(
            f"**Linear-model swing** (paper: {PAPER['linear']['theta'][0]} deg, then ~60 deg while the velocity "
            f"is constant): at hover the pendulum's stiffness entry d(phi_L'')/d(phi_L) is "
            f"{zt['stiffness_hover']:.3f} 1/s^2; our linear-plant swing peaks at {_swing(lin_off[1]):.1f} deg "
            f"(limits off) and is back to {facts['hover_linear_theta_at_34_9']:.2f} deg at 34.9 s. At zero thrust "
            f"(the authors' linmod point) the entry is {zt['stiffness_zero']:.2g}: no restoring force. Our synthesis "
            "on that model (full order, since a 7-state reduction fails there: the swing modes at s = 0 are "
            f"unobservable from velocity) holds theta_L at {zt['theta_at_34_9']:.1f} deg at 34.9 s (peak "
            f"{zt['peak_theta']:.1f} deg): the paper's plateau is what a zero-thrust linearisation does."
        )
        if other:
            o_off = self.runs[(other, False, "linear")][1]
            o_ov = [_pulse(o_off, a).overshoot for a in _AXES]
            o_se = [_pulse(o_off, a).settling_time for a in _AXES]
            edges = [p.start for p in sorted(scenario.pulses, key=lambda p: p.axis)]
            paper_after = [q - e for q, e in zip(PAPER["linear"]["settling"], edges)]
            items.append(
                f"**Overshoot and settling**: with the printed weights our loop is far faster than the paper's "
                f"(limits off, linear: vz rises 10-90 % in {facts['rise_vz_off']:.2f} s and settles in "
                f"{facts['settle_vz_off']:.2f} s, peak force {nl_off[1].peak_force:.0f} N = "
                f"{nl_off[1].peak_force / ((cfg.plant.m_c + cfg.plant.m_L) * cfg.plant.g):.1f} x hover weight) and "
                f"overshoots by at most {facts['max_overshoot'][key0]:.3f} m/s. The '{other}' weights reproduce the "
                f"paper's shape: overshoot {_triple(o_ov, '.2f')} m/s (paper {_triple(PAPER['linear']['overshoot'], '.1f')}) "
                f"and settling {_triple(o_se, '.1f')} s after the edges (paper, read as absolute times: "
                f"{_triple(paper_after, '.1f')} s after the edges). Together with the slopes this suggests the "
                "paper's simulations used the authors' code's weights, not the printed ones."
            )
        on_txt = []
        for preset in self.presets:
            for sat in (False, True):
                m = self.runs[(preset, sat, "nonlinear")][1]
                on_txt.append(f"'{preset}' limits {'on' if sat else 'off'}: " + ", ".join(
                    f"{a.name} {a.peak_deg:.1f} deg {_edge_phrase(a.peak_time, scenario)}" for a in m.angles))
        pq = PAPER["nonlinear"]
        items.append(
            f"**Nonlinear swing** (paper: phi_L {pq['phi'][0]} deg {_edge_phrase(pq['phi'][1], scenario)}, theta_L "
            f"{pq['theta'][0]} deg {_edge_phrase(pq['theta'][1], scenario)}): " + "; ".join(on_txt) + ". pygen's "
            f"force limits cap the horizontal acceleration at "
            f"{force_limits(cfg.plant, cfg.limits)[1][0] / (cfg.plant.m_c + cfg.plant.m_L):.1f} m/s^2 per axis, "
            "which is what brings the printed-weights swing down; the sign convention of our angles is NED."
        )
        red = facts["reduction"]
        items.append(
            f"**Reduction and discretisation** are not the cause: the full-order controller ({main.discrete.method} "
            f"at {main.discrete.dt:g} s, float64, no limits) swings the load {red['swing_full']:.2f} deg on the "
            f"nonlinear plant, the reduced one {red['swing_reduced']:.2f} deg; sigma_max(S) of the reduced discrete "
            f"loop stays within {red['max_dS_db']:.2f} dB of the full continuous one up to {red['w_max']:.0f} rad/s "
            "(0.3 x Nyquist)."
        )
        gx, gy = facts["reduced_xy_gain_100"]
        if abs(gx - gy) > 1.0 and cfg.weights.w_bs[0] == cfg.weights.w_bs[1] and cfg.weights.w_bt[0] == cfg.weights.w_bt[1]:
            cut = facts["hsv_cut"]
            pair = cut is not None and abs(cut[0] - cut[1]) <= 1e-3 * cut[0]
            items.append(
                f"**Odd: x/y asymmetry after reduction.** Plant and weights are symmetric in x and y, yet the "
                f"reduced controller's x and y diagonal gains at 100 rad/s are {gx:.1f} and {gy:.1f} dB"
                + (f"; the cut at order {n_red} falls inside a pair of equal Hankel singular values "
                   f"({cut[0]:.4g}, {cut[1]:.4g}), so only one of the pair is kept." if pair else ".")
            )
        self.doc.h(3, "Why the numbers differ (each reason measured)")
        self.doc.ul(items)

    # -- 4. LQR

    def lqr(self) -> None:

        self.log("LQR baseline")
        cfg = self.cfg
        main = self.designs["main"]
        key = self.presets[0]
        ref_lin = self.runs[(key, False, "linear")][0]
        target = rise_time(ref_lin.time, ref_lin.velocity[:, 0], 20.0, 5.0)
        design = tune_lqr(main.plant, cfg.plant, cfg.limits, main.discrete.dt, target)
        rows, runs, out = [], {}, []
        scenarios = (("paper", True), ("paper", False), ("wind", True))
        # rise-time check on the simulated linear plant, limits off
        sf_off = StateFeedback.from_design(design, cfg.plant, dataclasses.replace(cfg.limits, saturation=False))
        lq_lin = simulate_state_feedback(sf_off, linear_plant(main.plant, cfg.plant), get_scenario("paper"))
        lqr_rise_sim = rise_time(lq_lin.time, lq_lin.velocity[:, 0], 20.0, 5.0)
        for name, sat in scenarios:
            scen = get_scenario(name)
            lim = dataclasses.replace(cfg.limits, saturation=sat)
            sf = StateFeedback.from_design(design, cfg.plant, lim)
            lq = simulate_state_feedback(sf, nonlinear_plant(cfg.plant), scen)
            hi = (self.runs[(key, sat, "nonlinear")] if name == "paper"
                  else self.run_c("main", sat, "nonlinear", scen))
            runs[(name, sat)] = (hi[0], lq)
            for label, res in (("H-infinity (C, velocity feedback)", hi[0]), ("LQR (full state)", lq)):
                m = compute_metrics(res, cfg.plant)
                by = {p.axis: p for p in m.pulses}
                peak = max(abs(a.peak_deg) for a in m.angles)
                rms = math.sqrt(m.angles[0].rms_deg**2 + m.angles[1].rms_deg**2)
                rise = rise_time(res.time, res.velocity[:, 0], 20.0, 5.0)
                out.append({"scenario": name, "saturation": sat, "controller": label, "peak_swing": peak,
                            "rms_swing": rms, "overshoot": [by[a].overshoot for a in _AXES],
                            "settling": [by[a].settling_time for a in _AXES], "rise_vx": rise,
                            "peak_force": m.peak_force})
                rows.append([name, _limits_label(cfg, sat), label, f"{peak:.2f}", f"{rms:.2f}",
                             _triple([by[a].overshoot for a in _AXES], ".4f"),
                             _triple([by[a].settling_time for a in _AXES], ".2f"), f"{rise:.3f}",
                             f"{m.peak_force:.1f}"])
            h, l = out[-2], out[-1]
            rows.append([name, _limits_label(cfg, sat), "**ratio H-infinity / LQR**",
                         f"**{h['peak_swing'] / l['peak_swing']:.3f}**", f"**{h['rms_swing'] / l['rms_swing']:.3f}**",
                         "", "", "", ""])
        self.data["lqr"] = {
            "v_max": design.v_max, "K": design.K.tolist(), "target_rise": target, "rise_exact": design.rise_time,
            "rise_simulated": lqr_rise_sim, "tolerance": design.tolerance, "iterations": design.iterations,
            "max_abs_z": float(np.abs(design.closed_loop_poles).max()), "u_max": list(design.u_max),
            "rows": out,
        }
        doc = self.doc
        doc.h(2, "4. LQR baseline")
        xm = design.x_max
        doc.p(
            "Same 7-state hover model, **full-state feedback** (all seven states measured; velocity with the "
            "same sensor noise as the H-infinity loop, swing angles and rates exact), tracking with the trim: "
            "`u = trim + K (x_ref - x)`, `x_ref = [0, 0, r, 0, 0]` (no integrator, so a constant force is not "
            "rejected). Discrete LQR on the ZOH-sampled plant at the same dt "
            f"({main.discrete.dt:g} s), output clamped to the same force limits when limits are on. "
            f"**Tuning rule**: Bryson's rule, Q = diag(1/x_max^2) with x_max = {math.degrees(xm[0]):.0f} deg for "
            f"the load angles, {math.degrees(xm[5]):.0f} deg/s for their rates and v_max for the velocity errors; "
            f"R = diag(1/u_max^2) with u_max = {_triple(design.u_max, '.2f')} N (force range to the nearest "
            "limit around trim). The one scalar v_max is bisected (log scale) until the LQR loop's vx 10-90 % "
            "rise time on the exact sampled linear loop equals the H-infinity loop's on the linear plant "
            f"(C controller, limits off, paper pulse): target {target:.4f} s, LQR {design.rise_time:.4f} s "
            f"(tolerance {design.tolerance:g} s, {design.iterations} bisection steps) -> v_max = "
            f"{design.v_max:.4g} m/s; on the simulated linear plant the LQR's rise time is {lqr_rise_sim:.4f} s. "
            f"Closed-loop max |z| = {np.abs(design.closed_loop_poles).max():.5f}. Runs below: nonlinear plant."
        )
        doc.table(["scenario", "limits", "controller", "peak swing [deg]", "RMS swing [deg]",
                   "overshoot vx / vy / vz [m/s]", "2% settling vx / vy / vz [s]", "vx rise 10-90% [s]",
                   "peak abs(F) [N]"], rows)
        paper_rows = [r for r in out if r["scenario"] == "paper"]
        ratios = [paper_rows[i]["peak_swing"] / paper_rows[i + 1]["peak_swing"] for i in range(0, len(paper_rows), 2)]
        doc.p(
            f"The paper claims up to {PAPER['lqr_reduction']:.0%} less load oscillation than an LQR (quoted). "
            "Peak swing ratio H-infinity / LQR measured here at equal vx rise time (paper pulses, nonlinear "
            "plant): " + ", ".join(f"{r:.3f}" for r in ratios) + " (limits on, off); a ratio of 0.5 would be "
            "the paper's claim. Swing = largest |phi_L| or |theta_L|; RMS swing = sqrt(rms(phi_L)^2 + rms(theta_L)^2)."
        )
        self._lqr_figure(runs)

    def _lqr_figure(self, runs: dict) -> None:
        plt = self.plt
        fig, axes = plt.subplots(2, 2, figsize=(13, 7.5), sharex=True, sharey="row", constrained_layout=True)
        colors = ("tab:blue", "tab:orange", "tab:green")
        for col, sat in enumerate((True, False)):
            hi, lq = runs[("paper", sat)]
            for i, axis in enumerate(_AXES):
                axes[0, col].plot(hi.time, hi.velocity[:, i], color=colors[i], label=f"V_{axis} H-inf")
                axes[0, col].plot(lq.time, lq.velocity[:, i], color=colors[i], ls="--", label=f"V_{axis} LQR")
            for j, name in enumerate(("phi_L", "theta_L")):
                axes[1, col].plot(hi.time, hi.angles_deg[:, j], color=colors[j], label=f"{name} H-inf")
                axes[1, col].plot(lq.time, lq.angles_deg[:, j], color=colors[j], ls="--", label=f"{name} LQR")
            axes[0, col].set_title(f"paper pulses, nonlinear plant, limits {_limits_label(self.cfg, sat)}", fontsize=10)
            for ax in axes[:, col]:
                ax.grid(True, alpha=0.3)
                ax.legend(fontsize=8, ncol=2, loc="upper right")
            axes[1, col].set_xlabel("time [s]")
        axes[0, 0].set_ylabel("velocity [m/s] (NED)")
        axes[1, 0].set_ylabel("load angle [deg]")
        caption = "H-infinity (C, solid) vs LQR (full state, dashed) at equal vx rise time"
        fig.suptitle(caption)
        self.doc.img(self.save(fig, "fig_lqr.png"), caption)

    # -- 5. Monte Carlo

    def robustness(self) -> None:
        where = f"scheduler {self.scheduler}" if self.scheduler else f"{self.jobs} job(s)"
        self.log(f"Monte Carlo, {self.mc} samples x 2 controllers, {where}")
        cfg = self.cfg
        cases = {key: (self.code(key, cfg.limits.saturation), self.designs[key].discrete)
                 for key in ("main", "alt_form")}
        results: dict[str, McResult] = run_monte_carlo(cases, cfg.plant, self.mc, self.seed, self.jobs,
                                                       progress=self.progress, scheduler=self.scheduler)
        self.mc_results = results
        doc = self.doc
        doc.h(2, "5. Robustness (Monte Carlo)")
        lo_m, hi_m = RANGES["m_L"]
        lo_l, hi_l = RANGES["L"]
        lo_d, hi_d = RANGES["d_factor"]
        doc.p(
            f"{self.mc} samples per controller, seed {self.seed}: m_L ~ U({lo_m}, {hi_m}) kg, L ~ U({lo_l}, {hi_l}) m, "
            f"d ~ U({lo_d}, {hi_d}) x {cfg.plant.d:g}; each flies the `wind` scenario (paper pulses, Gauss-Markov "
            "wind force, velocity sensor noise) with a fresh seed on the nonlinear plant, with the C controller "
            f"designed for the nominal plant (limits {_limits_label(cfg, cfg.limits.saturation)}). "
            f"**Stable**: {STABILITY_RULE}. **Tracking**: {TRACKING_RULE}. Each sample also records a quadrotor "
            "inner loop (" + ", ".join(f"{k} ~ U({lo:g}, {hi:g})" for k, (lo, hi) in VEHICLE_RANGES.items())
            + "; rad/s and s), which has no effect yet: the simulator flies the ideal vehicle."
        )
        rows = []
        mcdata = {}
        results_by_form = {}
        for key, r in results.items():
            d = self.designs[key]
            form = d.config.synthesis.formulation
            results_by_form[form] = r
            sw = percentiles(r.column("peak_swing_deg"))
            fe = percentiles(r.column("final_error"))
            re = percentiles(r.column("rms_error"))
            worst = max(r.outcomes, key=lambda o: o.max_abs_z)
            rows.append([form, f"{r.n}", f"{r.fraction_stable:.3f}", f"{r.fraction_tracking:.3f}",
                         _triple(sw, ".1f"), _triple(fe, ".3f"), _triple(re, ".3f"),
                         f"{worst.max_abs_z:.6f} (m_L {worst.sample.m_L:.3f}, L {worst.sample.L:.2f}, d {worst.sample.d:.2f})"])
            mcdata[form] = {"n": r.n, "fraction_stable": r.fraction_stable, "fraction_tracking": r.fraction_tracking,
                            "peak_swing_pct": sw, "final_error_pct": fe, "rms_error_pct": re,
                            "max_abs_z": worst.max_abs_z, "jobs": r.jobs,
                            "failed": [o.sample.index for o in r.failed],
                            "samples": [dataclasses.asdict(o) for o in r.outcomes]}
        self.data["monte_carlo"] = mcdata
        for form, m in mcdata.items():
            if m["failed"]:  # counted as not stable above; say which and why
                bad = [o for o in results_by_form[form].failed][:5]
                doc.p(f"**{len(m['failed'])} sample(s) failed** ({form}): "
                      + "; ".join(f"sample {o.sample.index}: {o.reason}" for o in bad))
        doc.table(["formulation", "samples", "fraction stable", "fraction tracking",
                   "peak swing [deg] p5 / p50 / p95 / max", f"final error (last {FINAL_WINDOW:g} s) [m/s] p5 / p50 / p95 / max",
                   "RMS velocity error [m/s] p5 / p50 / p95 / max", "worst linearised max abs(z)"], rows)
        worse_form = min(mcdata, key=lambda f: mcdata[f]["fraction_tracking"])
        nominal_err = self._nominal_wind_error()
        any_r = next(iter(results.values()))
        self.data["monte_carlo_seconds"] = any_r.seconds
        doc.p(
            f"Both controllers flew the same samples (same plants, same wind and noise), "
            f"{2 * self.mc} runs in {any_r.seconds:.1f} s with {any_r.jobs} worker process(es). For reference, the nominal plant on the `wind` scenario's own seed ends with a final error of "
            + ", ".join(f"{v:.3f} m/s ({k})" for k, v in nominal_err.items())
            + f": the {ERROR_BOUND:g} m/s tracking bound is mostly a wind-rejection test, which the "
            f"'{worse_form}' formulation passes less often"
            + (" because it does not reject a slowly varying force (section 6)." if worse_form == "paper" else ".")
        )
        self.data["monte_carlo_nominal_final_error"] = nominal_err
        self._mc_figure(results)

    def _nominal_wind_error(self) -> dict[str, float]:

        out = {}
        for key in ("main", "alt_form"):
            res, _ = self.run_c(key, self.cfg.limits.saturation, "nonlinear", get_scenario("wind"))
            err = np.abs(res.reference - res.velocity).max(axis=1)
            out[self.designs[key].config.synthesis.formulation] = float(
                err[res.time >= res.time[-1] - FINAL_WINDOW + 0.5 * res.dt].max())
        return out

    def _mc_figure(self, results: dict[str, McResult]) -> None:
        plt = self.plt
        fig, axes = plt.subplots(1, 3, figsize=(15, 4.8), constrained_layout=True)
        colors = {"main": "tab:blue", "alt_form": "tab:red"}
        bins = None
        for key, r in results.items():
            form = self.designs[key].config.synthesis.formulation
            sw = r.column("peak_swing_deg")
            sw = sw[np.isfinite(sw)]
            if bins is None:
                bins = np.linspace(0.0, max(5.0, float(np.nanmax(sw)) * 1.05), 30)
            axes[0].hist(sw, bins=bins, histtype="step", lw=2, color=colors[key], label=f"formulation '{form}'")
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
        axes[1].set_title(f"peak swing vs m_L ('{self.designs['main'].config.synthesis.formulation}')")
        for key, rr in results.items():
            form = self.designs[key].config.synthesis.formulation
            axes[2].scatter(rr.column("m_L"), rr.column("final_error"), s=12, alpha=0.7, color=colors[key],
                            label=f"'{form}': {rr.fraction_tracking:.0%} tracking")
        axes[2].axhline(ERROR_BOUND, color="k", ls="--", lw=1, label=f"{ERROR_BOUND:g} m/s bound")
        axes[2].set_yscale("log")
        axes[2].set_xlabel("payload mass m_L [kg]")
        axes[2].set_ylabel(f"max abs(r - v), last {FINAL_WINDOW:g} s [m/s]")
        axes[2].set_title("final velocity error vs m_L")
        axes[2].legend(fontsize=8)
        for ax in axes:
            ax.grid(True, alpha=0.3)
        caption = f"Monte Carlo ({self.mc} samples per formulation): swing and final velocity error"
        fig.suptitle(caption)
        self.doc.img(self.save(fig, "fig_monte_carlo.png"), caption)

    # -- 6. disturbance rejection

    def disturbance(self) -> None:

        self.log("disturbance rejection")
        cfg = self.cfg
        gust = get_scenario("gust")
        onset = min(s.start for s in gust.steps)
        short = Scenario(name="gust 5 N, 1 s", duration=gust.duration,
                         steps=(ForceStep(axis=0, amplitude=5.0, start=_GUST_START),
                                ForceStep(axis=0, amplitude=-5.0, start=_GUST_START + 1.0)))
        cases = ((f"constant {gust.steps[0].amplitude:g} N in x from {onset:g} s (`gust`)", gust, onset),
                 (f"5 N in x for 1 s from {_GUST_START:g} s", short, _GUST_START))
        rows, runs, out = [], {}, []
        for label, scen, t0 in cases:
            for key in ("main", "alt_form"):
                d = self.designs[key]
                res, m = self.run_c(key, cfg.limits.saturation, "nonlinear", scen)
                err = np.abs(res.reference - res.velocity).max(axis=1)
                rec = recovery_time(res.time, err, t0)
                form = d.config.synthesis.formulation
                slowest = float(d.reduction.closed_loop_poles.real.max())
                runs[(label, form)] = (res.time, err)
                out.append({"case": label, "formulation": form, "recovery": rec, "peak_error": float(err.max()),
                            "final_error": float(err[-1]), "slowest_pole": slowest})
                rows.append([label, form, f"{err.max():.4f}", f"{err[-1]:.2e}",
                             _fmt(rec, ".2f", none=f"never (within {scen.duration:g} s)"),
                             f"{slowest:.3g}"])
        self.data["disturbance"] = out
        doc = self.doc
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
        plt = self.plt
        fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), sharey=True, constrained_layout=True)
        styles = {"paper": ("tab:blue", "-"), "disturbance": ("tab:red", "--")}
        for ax, (label, _, t0) in zip(axes, cases):
            for (lab, form), (t, err) in runs.items():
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
        self.doc.img(self.save(fig, "fig_disturbance.png"), caption)

    # -- assembly

    def build(self) -> None:
        cfg = self.cfg
        self.log("designs")
        self.make_designs()
        doc = self.doc
        main = self.designs["main"]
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
        self.frequency()
        self.time_domain()
        self.comparison_table()
        self.differences()
        self.lqr()
        self.robustness()
        self.disturbance()


def build_report(
    cfg: DesignConfig,
    out: Path,
    mc: int = 200,
    seed: int = 0,
    jobs: int = 2,
    log: Callable[[str], None] | None = None,
    progress: Callable[[int, int], None] | None = None,
    scheduler: str | None = None,
) -> Report:
    """Run every analysis, draw the figures into ``out`` and return the document and its data.

    Parameters
    ----------
    cfg : DesignConfig
        The main design (its weight preset is listed first; the other presets
        and the other synthesis formulation are derived from it).
    out : Path
        Existing directory for the figures.
    mc, seed, jobs : int
        Monte Carlo samples per controller, their seed, worker processes.
    scheduler : str, optional
        Address of an existing dask scheduler for the Monte Carlo (``jobs`` is then unused).
    log, progress : callable, optional
        ``log(section)`` and ``progress(done, total)`` for the Monte Carlo.
    """
    start = time.perf_counter()
    b = _Builder(cfg, Path(out), mc, seed, jobs, log or (lambda s: None), progress, scheduler)
    b.build()
    elapsed = time.perf_counter() - start
    workers = next(iter(b.mc_results.values())).jobs if getattr(b, "mc_results", None) else jobs
    b.doc.p(f"Analyses, simulations and figures took {elapsed:.1f} s (Monte Carlo with {workers} worker process(es)).")
    b.data["seconds"] = elapsed
    b.data["figures"] = list(b.figures)
    return Report(doc=b.doc, data=b.data, figures=list(b.figures), seconds=elapsed)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if dataclasses.is_dataclass(o):
        return dataclasses.asdict(o)
    raise TypeError(f"not JSON-able: {type(o).__name__}")


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def write_report(report: Report, out: Path) -> list[str]:
    """Write ``report.md``, ``report.html`` and ``report.json`` into ``out``; returns the names."""
    out = Path(out)
    (out / "report.md").write_text(render_markdown(report.doc), encoding="utf-8")
    (out / "report.html").write_text(render_html(report.doc, "pygen reproduction report"), encoding="utf-8")
    data = json.loads(json.dumps(report.data, default=_json_default))
    (out / "report.json").write_text(json.dumps(_clean(data), indent=1, sort_keys=True) + "\n", encoding="utf-8")
    return ["report.md", "report.html", "report.json"]
