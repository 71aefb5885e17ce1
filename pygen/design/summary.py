"""A design's summary: the plain JSON data other tools read and the text ``pygen design`` prints.

:func:`design_to_json` and :func:`margins_to_json` turn a
:class:`pygen.design.pipeline.Design` into JSON-able data (no infinity or NaN);
:func:`format_summary` and :func:`format_margins` into lines for a terminal.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from pygen.core.config import config_hash, config_to_dict
from pygen.core.jsonfile import json_finite
from pygen.core.ss import SS
from pygen.design.pipeline import Design

__all__ = ["design_to_json", "margins_to_json", "format_summary", "format_margins"]


def _mat(a: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.atleast_2d(a)]


def _ss(sys: SS) -> dict[str, Any]:
    return {k: _mat(getattr(sys, k)) for k in "ABCD"}


def _poles(p: np.ndarray) -> list[list[float]]:
    order = np.lexsort((p.imag, -p.real))
    return [[float(v.real), float(v.imag)] for v in p[order]]


def margins_to_json(d: Design) -> dict[str, Any]:
    """The sampled-loop margins and the bandwidth search as plain data."""
    loops = []
    for m in d.margins:
        axes = [{k: json_finite(v) for k, v in dataclasses.asdict(a).items()} for a in m.axes]
        loops.append({"label": m.label, "inner_loop": m.inner_loop, "delay": m.delay, "stable": m.stable,
                      "spectral_radius": m.spectral_radius, "axes": axes})
    search = {k: json_finite(v) for k, v in dataclasses.asdict(d.bandwidth).items()}
    return {"loops": loops, "attitude_bandwidth_search": search}


def design_to_json(d: Design) -> dict[str, Any]:
    """Plain JSON-able data: the matrices other tools consume, plus the report.

    Parameters
    ----------
    d : Design

    Returns
    -------
    dict
        What ``pygen design --json`` prints (``pygen build --controller`` reads it back).
    """
    disc = d.discrete
    return {
        "gamma": d.synthesis.gamma,
        "plant": _ss(SS(d.plant.A, d.plant.B, d.plant.C, d.plant.D)),
        "controller_full": _ss(d.synthesis.controller),
        "controller_reduced": _ss(d.reduction.controller),
        "controller": {**_ss(disc.sys), "dt": disc.dt, "method": disc.method, "prewarp": disc.prewarp},
        "trim_force": [float(v) for v in d.plant.trim_force],
        "config": config_to_dict(d.config),
        "config_hash": config_hash(d.config),
        "report": {
            "gamma_lower_bound": d.synthesis.gamma_lower,
            "gamma_rtol": d.config.synthesis.gamma_rtol,
            "gamma_iterations": d.synthesis.iterations,
            "hinf_norm_uncapped_weights": d.norm_uncapped,
            "riccati_rcond": dict(
                zip(("control", "measurement", "X", "Y"), d.synthesis.rcond)
            ),
            "regularisation": d.generalised.regularisation,
            "structure": [{"axes": list(b.axes), "states": list(b.states)} for b in d.blocks],
            "block_gammas": list(d.synthesis.block_gammas),
            "weight_pole_caps": list(d.weights.pole_caps),
            "order_full": d.synthesis.controller.nstates,
            "order_reduced": d.reduction.controller.nstates,
            "hankel_singular_values": [float(v) for v in d.reduction.hankel_singular_values],
            "reduction_error_bound": d.reduction.error_bound,
            "reduction_block_orders": list(d.reduction.block_orders),
            "reduction_block_methods": list(d.reduction.block_methods),
            "reduction_rejected": list(d.reduction.rejected),
            "closed_loop_poles_full": _poles(d.full_loop_poles),
            "closed_loop_poles_reduced": _poles(d.reduction.closed_loop_poles),
            "slowest_pole_reduced": float(d.reduction.closed_loop_poles.real.max()),
            "discrete_loop_max_abs_z": float(np.abs(disc.closed_loop_poles).max()),
            "crossover_rad_s": disc.crossover,
            "peak_S": d.loop.peak_S,
            "peak_T": d.loop.peak_T,
            "disk_gain_margin": d.loop.gain_margin,
            "disk_phase_margin_deg": d.loop.phase_margin_deg,
            "inner_loop": d.config.synthesis.inner_loop,
            "synthesis_plant_states": d.synthesis_plant.A.shape[0],
            "sampled_margins": margins_to_json(d),
            "warnings": list(disc.warnings),
            "seconds": d.seconds,
        },
    }


def _ms(seconds: float) -> str:
    return "none" if not math.isfinite(seconds) else f"{seconds * 1e3:.1f} ms"


def format_margins(d: Design) -> list[str]:
    """Summary lines of the sampled-loop margins per axis and of the bandwidth search."""
    lines = [f"  sampled-loop margins (dt {d.discrete.dt:g} s; loop broken at each plant input; "
             "disk: symmetric; delay margin PM/crossover, exact: by eigenvalues)"]
    for m in d.margins:
        lines.append(f"    {m.label}: " + ("stable" if m.stable else "UNSTABLE") + f", max |z| {m.spectral_radius:.6f}")
        for a in m.axes:
            if not a.stable:
                lines.append(f"      {a.axis}  unstable: no margins")
                continue
            cross = ", ".join(f"{w:.3g} rad/s PM {p:.1f} deg" for w, p in zip(a.crossovers, a.phase_margins_deg))
            lines.append(f"      {a.axis}  disk alpha {a.disk_alpha:.3f}: gain x{a.disk_gain_margin:.3g}, "
                         f"phase {a.disk_phase_margin_deg:.1f} deg | delay margin {_ms(a.delay_margin)} "
                         f"(exact {_ms(a.critical_delay)}) | crossover {cross or 'none'}")
    b = d.bandwidth
    head = f"  attitude bandwidth for disk phase >= {b.required_phase_deg:g} deg on every axis:"
    if not math.isfinite(b.bandwidth):
        lines.append(f"{head} none ({b.note})")
    else:
        low = f"<= {b.bandwidth:.3g}" if b.at_floor else f"{b.bandwidth:.3g}"
        lines.append(f"{head} {low} rad/s (passing up to {b.bandwidth_max:.3g} rad/s)")
    return lines


def _shaper_lines(d: Design) -> list[str]:
    """The reference shaper (NAME_track) the build ships: its budgets and the LP's predicted figures."""
    r, sh = d.config.reference, d.shaper
    if sh is None:
        return [f"  reference shaper   off (reference.enabled = false: no {d.config.target.name}_track)"]
    p = sh.predicted
    loop = "through the [vehicle] loop" if d.config.vehicle.model == "quadrotor" else "on the point mass"
    return [f"  reference shaper   {d.config.target.name}_track, preset '{r.preset}', {p['taps']} taps, designed {loop} over "
            f"the payload corners",
            f"    predicted        {r.step:g} m/s step: swing {p['peak_swing_deg']:.2f} deg nominal "
            f"(<= {r.max_swing_deg:g}), {p['off_nominal_swing_deg']:.2f} deg on the corners, rise {p['rise_s']:.3g} s, "
            f"overshoot {p['overshoot']:.3g} m/s, residual {p['residual_deg'][0]:.2f} deg after "
            f"{sh.spec.residual_after[0]:g} s (linear model)"]


def format_summary(d: Design) -> str:
    """Human-readable design summary for ``pygen design``.

    Parameters
    ----------
    d : Design

    Returns
    -------
    str
    """
    c = d.config
    syn, red, disc, loop = d.synthesis, d.reduction, d.discrete, d.loop
    rc = syn.rcond
    lines = [
        f"pygen design: weights '{c.weights.preset}', formulation '{c.synthesis.formulation}'",
        f"  plant              7 states, hover trim force {d.plant.trim_force[2]:.4g} N (z, NED)"
        + (f"; synthesised with the inner loop: {d.synthesis_plant.A.shape[0]} states "
           f"(Pade order {c.synthesis.delay_pade_order} for the {c.vehicle.delay:g} s delay)"
           if c.synthesis.inner_loop else ""),
        f"  regularisation     {d.generalised.regularisation}",
        f"  structure          {c.synthesis.structure}: "
        + ", ".join("/".join("xyz"[a] for a in b.axes) for b in d.blocks)
        + (f" (block gammas {', '.join(f'{g:.6g}' for g in syn.block_gammas)})" if syn.block_gammas else ""),
    ]
    for cap in d.weights.pole_caps:
        lines.append(f"  weight pole cap    {cap}")
    lines += [
        f"  gamma              {syn.gamma:.6g}  (bracket [{syn.gamma_lower:.6g}, {syn.gamma:.6g}], "
        f"rtol {c.synthesis.gamma_rtol:g}, {syn.iterations} SLICOT calls)",
        f"  ||Tzw|| uncapped   {d.norm_uncapped:.6g}  (same controller, weights before the pole cap)",
        f"  Riccati rcond      X {rc[2]:.3g}, Y {rc[3]:.3g}",
        f"  controller order   {syn.controller.nstates} -> {red.controller.nstates} ({red.method}); "
        f"error bound {red.error_bound:.4g}",
        f"  Hankel SV          " + (" ".join(f"{v:.3g}" for v in red.hankel_singular_values)
                                    or "none (the full controller is unstable; kept at full order)"),
    ]
    if red.block_orders:
        lines.append("  block orders       " + ", ".join(
            f"{'/'.join('xyz'[a] for a in b.axes)} {o} ({m})"
            for b, o, m in zip(d.blocks, red.block_orders, red.block_methods)))
        for why in red.rejected:
            lines.append(f"    rejected         {why}")
    lines += [
        f"  discretisation     dt {disc.dt:g} s, {disc.method}"
        + (f", prewarp {disc.prewarp:g} rad/s" if disc.prewarp else ""),
        f"  crossover          {disc.crossover:.4g} rad/s ({disc.crossover / (2 * math.pi):.3g} Hz)",
        f"  peak |S|, |T|      {loop.peak_S:.4g} at {loop.peak_S_freq:.3g} rad/s, "
        f"{loop.peak_T:.4g} at {loop.peak_T_freq:.3g} rad/s",
        f"  disk margins       gain x{loop.gain_margin:.3g}, phase {loop.phase_margin_deg:.1f} deg (from peak |S|)",
        f"  discrete loop      max |z| {np.abs(disc.closed_loop_poles).max():.8f}",
    ]
    lines += format_margins(d)
    lines += [
        "  closed-loop poles (reduced controller, "
        + ("synthesis plant with the inner loop):" if c.synthesis.inner_loop else "true plant):"),
    ]
    poles = red.closed_loop_poles
    seen = set()
    for p in poles[np.lexsort((p_im := poles.imag, -poles.real))]:
        if p.imag < 0:
            continue
        key = (round(p.real, 9), round(p.imag, 9))
        if key in seen:
            continue
        seen.add(key)
        wn = abs(p)
        zeta = -p.real / wn if wn else 1.0
        lines.append(f"    {p.real:12.5g} {'+-' if p.imag else '  '}{abs(p.imag):10.5g}j   "
                     f"wn {wn:9.4g} rad/s  zeta {zeta:6.3f}")
    del p_im
    lines += _shaper_lines(d)
    for w in disc.warnings:
        lines.append(f"  warning: {w}")
    lines.append(f"  time               {d.seconds:.2f} s")
    return "\n".join(lines)
