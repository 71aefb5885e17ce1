"""The text of "Why the numbers differ (each reason measured)", report section 3.

One function per reason, each formatting what
:func:`~pygen.analysis.report.differences.differences_data` measured (and the
section 1 and 2 numbers it refers to) into one bullet; :func:`differences_prose`
writes the heading and the list.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from host_sim.scenarios import Scenario, get_scenario
from pygen.analysis.report.document import Doc, triple
from pygen.analysis.report.paper import AXES, PAPER, T_BAND_CONT
from pygen.analysis.report.study import Runs, Study, pulse, swing
from pygen.core.limits import force_limits

__all__ = ["edge_phrase", "differences_prose"]


def edge_phrase(t: float, scenario: Scenario) -> str:
    """'1.6 s after vy rises': the latest reference edge at or before ``t``."""
    edges = []
    for p in scenario.pulses:
        edges.append((p.start, f"v{AXES[p.axis]} rises"))
        edges.append((p.start + p.width, f"v{AXES[p.axis]} falls"))
    before = [e for e in edges if e[0] <= t + 1e-9]
    if not before:
        return f"at {t:.1f} s"
    t0, what = max(before)
    return f"{t - t0:.1f} s after {what}"


def _other(study: Study) -> str | None:
    """The preset the paper's simulated shape is compared with: the authors' code's weights."""
    others = study.presets[1:]
    return "authors-code" if "authors-code" in others else (others[0] if others else None)


def _block_text(study: Study) -> str:
    """Per-block gammas of a decoupled design; empty for a coupled one."""
    main = study.designs["main"]
    bg, blocks = tuple(main.synthesis.block_gammas), tuple(main.blocks)
    if len(bg) <= 1 or len(bg) != len(blocks):
        return ""
    names = ["/".join(AXES[a] for a in b.axes) for b in blocks]
    least = min(bg)
    return (
        " Synthesised per block (structure '" + str(study.cfg.synthesis.structure) + "'), the optimal gammas are "
        + ", ".join(f"{n} {g:.5f}" for n, g in zip(names, bg))
        + f": without the worst block, gamma would be {least:.5f}, "
        f"{abs(least - PAPER['gamma']) / PAPER['gamma']:.0%} from the paper's value."
    )


def _gamma_item(study: Study, facts: dict[str, Any], freq: dict[str, Any]) -> str:
    cfg, main, other = study.cfg, study.designs["main"], _other(study)
    s = cfg.synthesis
    fm = freq[study.presets[0]]["full"]
    sens_txt = ", ".join(f"{k} -> {v:.5f}" if isinstance(v, float) else f"{k} {v}"
                         for k, v in facts["gamma_sensitivity"].items())
    gl = facts["gamma_linearisation"]
    per_axis = fm["peak_WsS_per_axis"]
    worst_axis = int(np.argmax(per_axis))
    return (
        f"**gamma** ({main.synthesis.gamma:.5f} vs the paper's {PAPER['gamma']}): ours is set by "
        f"sigma(W_S S), which peaks at {fm['peak_WsS']:.5f} near {fm['peak_WsS_w']:.3g} rad/s; per axis the "
        f"peaks of |W_S,ii S_ii| are {triple(per_axis, '.5f')}, so the {AXES[worst_axis]} axis (W_S corner "
        f"{cfg.weights.w_bs[worst_axis]:g} rad/s) sets it.{_block_text(study)} The shift ({s.shift:g} rad/s) and the pole "
        f"cap ({s.max_weight_pole:g} rad/s) are far from that frequency; the whole design with them changed "
        f"10x: {sens_txt}. The linearisation point "
        f"neither: one coupled synthesis gives {gl['hover']:.5f} at hover and {gl['zero_thrust']:.5f} at zero "
        "thrust."
        + (f" The '{other}' weights give {study.designs[other].synthesis.gamma:.5f}." if other else "")
        + " So the printed gamma is not explained by our regularisation, pole cap or plant; state scaling "
        "(MATLAB's) does not change the optimal norm of a given problem, so it most likely belongs to other "
        "weights than the printed ones. The pole cap does matter for what is guaranteed: with the paper's "
        f"uncapped weights the same controller has ||T_zw|| = {main.norm_uncapped:.3f}."
    )


def _slopes_item(study: Study, other: str, freq: dict[str, Any]) -> str:
    key0 = study.presets[0]
    fm, fo = freq[key0]["full"], freq[other]["full"]
    return (
        f"**S and T slopes**: with the printed first-order W_S our S rises at "
        f"{triple(fm['slope_S'][0], '.1f')} dB/dec (0.01-0.1 rad/s); the '{other}' preset (squared W_S) "
        f"gives {triple(fo['slope_S'][0], '.1f')} dB/dec there (z: {fo['slope_S'][1][2]:.1f} at 0.1-1 rad/s), "
        f"matching the paper's {triple(PAPER['slope_S'], '.2f')}. T at {T_BAND_CONT[0]:g}-"
        f"{T_BAND_CONT[1]:g} rad/s falls at {triple(fo['slope_T'], '.1f')} ('{other}') and "
        f"{triple(fm['slope_T'], '.1f')} ('{key0}') dB/dec against the paper's "
        f"{triple(PAPER['slope_T'], '.2f')}: z matches, x and y fall 20 dB/dec faster in both presets "
        f"because our x/y controller channels roll off faster (KS: {triple(fm['slope_KS'], '.1f')} "
        "dB/dec in the same band)."
    )


def _linear_swing_item(study: Study, runs: Runs, facts: dict[str, Any]) -> str:
    zt = facts["zero_thrust"]
    lin_off = runs.by_preset[(study.presets[0], False, "linear")]
    return (
        f"**Linear-model swing** (paper: {PAPER['linear']['theta'][0]} deg, then ~60 deg while the velocity "
        f"is constant): at hover the pendulum's stiffness entry d(phi_L'')/d(phi_L) is "
        f"{zt['stiffness_hover']:.3f} 1/s^2; our linear-plant swing peaks at {swing(lin_off[1]):.1f} deg "
        f"(limits off) and is back to {facts['hover_linear_theta_at_34_9']:.2f} deg at 34.9 s. At zero thrust "
        f"(the authors' linmod point) the entry is {zt['stiffness_zero']:.2g}: no restoring force. Our synthesis "
        "on that model (full order, since a 7-state reduction fails there: the swing modes at s = 0 are "
        f"unobservable from velocity) holds theta_L at {zt['theta_at_34_9']:.1f} deg at 34.9 s (peak "
        f"{zt['peak_theta']:.1f} deg): the paper's plateau is what a zero-thrust linearisation does."
    )


def _overshoot_item(study: Study, other: str, runs: Runs, facts: dict[str, Any]) -> str:
    cfg, key0 = study.cfg, study.presets[0]
    nl_off = runs.by_preset[(key0, False, "nonlinear")][1]
    o_off = runs.by_preset[(other, False, "linear")][1]
    o_ov = [pulse(o_off, a).overshoot for a in AXES]
    o_se = [pulse(o_off, a).settling_time for a in AXES]
    edges = [p.start for p in sorted(get_scenario("paper").pulses, key=lambda p: p.axis)]
    paper_after = [q - e for q, e in zip(PAPER["linear"]["settling"], edges)]
    return (
        f"**Overshoot and settling**: with the '{key0}' weights our loop is far faster than the paper's "
        f"(limits off, linear: vz rises 10-90 % in {facts['rise_vz_off']:.2f} s and settles in "
        f"{facts['settle_vz_off']:.2f} s, peak force {nl_off.peak_force:.0f} N = "
        f"{nl_off.peak_force / ((cfg.plant.m_c + cfg.plant.m_L) * cfg.plant.g):.1f} x hover weight) and "
        f"overshoots by at most {facts['max_overshoot'][key0]:.3f} m/s. The '{other}' weights reproduce the "
        f"paper's shape: overshoot {triple(o_ov, '.2f')} m/s (paper {triple(PAPER['linear']['overshoot'], '.1f')}) "
        f"and settling {triple(o_se, '.1f')} s after the edges (paper, read as absolute times: "
        f"{triple(paper_after, '.1f')} s after the edges). Together with the slopes this suggests the "
        "paper's simulations used the authors' code's weights, not the printed ones."
    )


def _nonlinear_swing_item(study: Study, runs: Runs) -> str:
    cfg = study.cfg
    scenario = get_scenario("paper")
    on_txt = []
    for preset in study.presets:
        for sat in (False, True):
            m = runs.by_preset[(preset, sat, "nonlinear")][1]
            on_txt.append(f"'{preset}' limits {'on' if sat else 'off'}: " + ", ".join(
                f"{a.name} {a.peak_deg:.1f} deg {edge_phrase(a.peak_time, scenario)}" for a in m.angles))
    pq = PAPER["nonlinear"]
    return (
        f"**Nonlinear swing** (paper: phi_L {pq['phi'][0]} deg {edge_phrase(pq['phi'][1], scenario)}, theta_L "
        f"{pq['theta'][0]} deg {edge_phrase(pq['theta'][1], scenario)}): " + "; ".join(on_txt) + ". pygen's "
        f"force limits cap the horizontal acceleration at "
        f"{force_limits(cfg.plant, cfg.limits)[1][0] / (cfg.plant.m_c + cfg.plant.m_L):.1f} m/s^2 per axis, "
        "which is what brings the printed-weights swing down; the sign convention of our angles is NED."
    )


def _reduction_item(study: Study, facts: dict[str, Any]) -> str:
    main = study.designs["main"]
    red = facts["reduction"]
    return (
        f"**Reduction and discretisation** are not the cause: the full-order controller ({main.discrete.method} "
        f"at {main.discrete.dt:g} s, float64, no limits) swings the load {red['swing_full']:.2f} deg on the "
        f"nonlinear plant, the reduced one {red['swing_reduced']:.2f} deg; sigma_max(S) of the reduced discrete "
        f"loop stays within {red['max_dS_db']:.2f} dB of the full continuous one up to {red['w_max']:.0f} rad/s "
        "(0.3 x Nyquist)."
    )


def _asymmetry_item(study: Study, facts: dict[str, Any]) -> str | None:
    """Only when the plant and weights are x/y symmetric and the reduced gains are not."""
    w = study.cfg.weights
    gx, gy = facts["reduced_xy_gain_100"]
    if not (abs(gx - gy) > 1.0 and w.w_bs[0] == w.w_bs[1] and w.w_bt[0] == w.w_bt[1]):
        return None
    n_red = study.designs["main"].reduction.controller.nstates
    cut = facts["hsv_cut"]
    pair = cut is not None and abs(cut[0] - cut[1]) <= 1e-3 * cut[0]
    return (
        f"**Odd: x/y asymmetry after reduction.** Plant and weights are symmetric in x and y, yet the "
        f"reduced controller's x and y diagonal gains at 100 rad/s are {gx:.1f} and {gy:.1f} dB"
        + (f"; the cut at order {n_red} falls inside a pair of equal Hankel singular values "
           f"({cut[0]:.4g}, {cut[1]:.4g}), so only one of the pair is kept." if pair else ".")
    )


def differences_prose(doc: Doc, study: Study, runs: Runs, facts: dict[str, Any], freq: dict[str, Any]) -> None:
    """The heading and one bullet per measured reason.

    Parameters
    ----------
    doc : Doc
        The document to append to.
    study, runs :
        The designs and the paper-pulse runs (sections 2 and 3).
    facts : dict
        :func:`~pygen.analysis.report.differences.differences_data`.
    freq : dict
        Section 1's ``FrequencyData.data``.
    """
    other = _other(study)
    items = [_gamma_item(study, facts, freq)]
    if other:
        items.append(_slopes_item(study, other, freq))
    items.append(_linear_swing_item(study, runs, facts))
    if other:
        items.append(_overshoot_item(study, other, runs, facts))
    items.append(_nonlinear_swing_item(study, runs))
    items.append(_reduction_item(study, facts))
    odd = _asymmetry_item(study, facts)
    if odd is not None:
        items.append(odd)
    doc.h(3, "Why the numbers differ (each reason measured)")
    doc.ul(items)
