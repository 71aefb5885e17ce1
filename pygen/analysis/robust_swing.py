"""``python -m pygen.analysis.robust_swing``: what issue 12's robust targets cost, at the controller's period.

Prints, for the default design (or ``--config``):

- the bound for the issue's criterion (:func:`pygen.analysis.swing_bound.fraction_bound`):
  the least nominal rise at which a shaper in front of an ideal velocity loop
  keeps the nominal swing within ``max_swing_deg`` and ``--fraction`` of the
  plants ``pygen report`` flies (``--mc``, ``--seed``) within ``max_swing_off_nominal_deg``;
- with ``--corners``, the corner bound of the report (:func:`robust_transfer_bound`);
- with ``--loops``, what real loops do: the least nominal rise of the shaper LP
  (:func:`pygen.design.shaper.design_shaper`, robust mode) that keeps the
  corners within ``max_swing_off_nominal_deg``, behind the H-infinity loop and
  behind full-state LQR loops that also feed back the swing, damped more and
  more (a loop that measures the swing yields to it, unlike the ideal one).

The report computes the same bounds at 50 ms periods, where each LP is a few
times smaller; at the default 10 ms period this takes a few minutes.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Iterator

import numpy as np

from pygen.analysis.lqr import BRYSON_X_MAX, bryson_weights, dlqr, force_scale
from pygen.analysis.module_command import config_command
from pygen.analysis.shaped import shaped_plants
from pygen.analysis.swing_bound import fraction_bound, least_rise_text, robust_transfer_bound
from pygen.core.config import REFERENCE_PRESETS, DesignConfig
from pygen.core.errors import ConfigError, DesignError
from pygen.core.linearise import LinearPlant
from pygen.design.pipeline import run_design
from pygen.design.shaper import (box_corners, design_shaper, lateral_force_limit, loop_responses, spec_from_config,
                                 state_feedback_responses)

__all__ = ["SWING_RATE_SCALES", "loop_rises", "main"]

#: deg/s: Bryson scales of the swing rates for the swing-feedback LQR loops (BRYSON_X_MAX has 20).
SWING_RATE_SCALES = (20.0, 2.0, 0.5)
_SWING_RATES = (5, 6)
#: s: periods of the bound's LPs; finer ones make LPs of hours, coarser say nothing of a 10 ms loop.
_DT_RANGE = (0.005, 0.1)


def _lqr_gain(cfg: DesignConfig, plant: LinearPlant, dt: float, rate_scale_deg: float) -> np.ndarray:
    x_max = list(BRYSON_X_MAX)
    for i in _SWING_RATES:
        x_max[i] = math.radians(rate_scale_deg)
    Q, R = bryson_weights(force_scale(cfg.plant, cfg.limits), 1.0, tuple(x_max))
    return dlqr(plant, Q, R, dt)[0]


def loop_rises(cfg: DesignConfig) -> list[tuple[str, float]]:
    """``(loop, nominal rise [s])`` of the robust-mode shaper LP behind each loop (``inf``: infeasible
    with the ``robust`` preset's taps)."""
    design = run_design(cfg)
    Kd, dt = design.discrete.sys, design.discrete.dt
    robust = REFERENCE_PRESETS["robust"]  # its mode and taps; the budget stays the config's
    spec = dataclasses.replace(spec_from_config(cfg), max_rise=robust["max_rise_s"], duration=robust["duration"])
    limit = lateral_force_limit(cfg.plant, cfg.limits.max_tilt_deg)
    loops = [("H-infinity (the design)", lambda p, axis, n: loop_responses(p, Kd, dt, axis, n))]
    for scale in SWING_RATE_SCALES:
        K = _lqr_gain(cfg, design.plant, dt, scale)
        loops.append((f"LQR, full state, swing rates at {scale:g} deg/s",
                      lambda p, axis, n, K=K: state_feedback_responses(p, K, dt, axis, n)))
    out = []
    for label, loop in loops:
        try:
            rise = design_shaper(cfg.plant, None, dt, limit, spec, loop=loop).predicted["rise_s"]
        except DesignError:
            rise = math.inf
        out.append((label, rise))
    return out


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dt", type=float, default=None,
                        help="period of the bound's LPs [s] (default: the controller's, discretisation.dt)")
    parser.add_argument("--mc", type=int, default=100, help="plants (pygen report flies min(--mc, 100) of them)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fraction", type=float, default=0.95)
    parser.add_argument("--corners", action="store_true", help="also the corner bound (slow at 10 ms)")
    parser.add_argument("--loops", action="store_true", help="also the real loops' robust shapers")


def main(argv: list[str] | None = None) -> int:
    """Print the bounds (see the module)."""
    return config_command("pygen.analysis.robust_swing", argv, _report, add_arguments=_add_arguments)


def _bad_argument(args: argparse.Namespace) -> str:
    """The first argument out of range, as one line ('' when all are fine)."""
    if args.dt is not None and not _DT_RANGE[0] <= args.dt <= _DT_RANGE[1]:
        return f"--dt must be in [{_DT_RANGE[0]:g}, {_DT_RANGE[1]:g}] s, got {args.dt!r}"
    if not 1 <= args.mc <= 1000:
        return f"--mc must be in [1, 1000], got {args.mc!r}"
    if not 0.0 < args.fraction <= 1.0:
        return f"--fraction must be in (0, 1], got {args.fraction!r}"
    if args.seed < 0:  # numpy's generator refuses negative seeds with a traceback
        return f"--seed must be >= 0, got {args.seed!r}"
    return ""


def _report(cfg: DesignConfig, args: argparse.Namespace) -> Iterator[str]:
    """The bounds asked for, one line each as it is computed."""
    problem = _bad_argument(args)
    if problem:
        raise ConfigError(problem)
    if args.dt is None:
        args.dt = cfg.discretisation.dt
        if not _DT_RANGE[0] <= args.dt <= _DT_RANGE[1]:
            raise ConfigError(f"the controller's period (discretisation.dt = {args.dt:g} s) is outside "
                              f"[{_DT_RANGE[0]:g}, {_DT_RANGE[1]:g}] s; pass --dt")
    spec = spec_from_config(cfg)
    limit = lateral_force_limit(cfg.plant, cfg.limits.max_tilt_deg)
    fb = fraction_bound(cfg.plant, shaped_plants(cfg.plant, args.mc, args.seed), args.fraction, limit, args.dt,
                        spec.max_swing_deg, spec.max_swing_off_nominal_deg)
    budget = spec.max_swing_off_nominal_deg
    groups = [None if r is None else round(r, 2) for r in fb["group_rise_s"]]
    yield (f"{100 * args.fraction:g} % of {args.mc} plants (seed {args.seed}) within {budget:g} deg, "
           f"nominal within {spec.max_swing_deg:g} deg, {1e3 * args.dt:g} ms: "
           f"nominal rise {least_rise_text(fb, '>=', '>')} (group bounds {groups})")
    if args.corners:
        corners = box_corners(cfg.plant, spec.m_L_range, spec.L_range, spec.d_range)
        cb = robust_transfer_bound(cfg.plant, corners, limit, args.dt, spec.max_swing_deg, budget)
        yield f"all {len(corners)} corners within {budget:g} deg: nominal rise {least_rise_text(cb, '>=', '>')}"
    if args.loops:
        for label, rise in loop_rises(cfg):
            taps = REFERENCE_PRESETS["robust"]["duration"]
            shown = f"nominal rise {rise:.3f} s" if math.isfinite(rise) else f"no {taps:g} s shaper meets it"
            yield f"{label:45} corners within {budget:g} deg: {shown}"


if __name__ == "__main__":
    raise SystemExit(main())
