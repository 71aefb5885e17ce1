"""Reference shaper: a per-axis two-degree-of-freedom FIR designed by linear programming.

The 1-DOF loop accelerates at the force limit on a velocity step, so the
payload swing is set by the limit, not by a choice. With the integral action
of the default (disturbance) formulation a reference prefilter alone cannot
meet the budgets: the loop's zero makes every shaped reference overshoot or
leave swing behind. The shaper therefore drives the loop from two FIR filters
of the raw reference ``r`` (clamped to +-``step``):

- ``r_f = h_r * r``, the shaped velocity reference the feedback tracks, and
- ``u_ff = h_f * r``, a feed-forward force added to the feedback's output,

so ``u = K (r_f - v) + u_ff`` (:func:`design_shaper`). Every sampled
closed-loop response to ``r`` is linear in the taps ``(h_r, h_f)``: bounds on
the swing, the force and the velocity overshoot over several plants at once
are linear constraints, and the tracking error of the nominal plant is a
linear objective (``scipy.optimize.linprog``).

The constraints, per unit step of the reference scaled to the design step
``spec.step`` (m/s):

- the payload angle stays within ``max_swing_deg`` (nominal plant) and
  ``max_swing_off_nominal_deg`` (corners of the ``m_L`` x ``L`` x ``d`` ranges);
- after the edge, the nominal angle is back within ``residual_deg[0]`` from
  ``residual_after[0]`` s and within ``residual_deg[1]`` from ``residual_after[1]`` s;
- the nominal velocity never exceeds the step by more than ``max_overshoot``;
- the total force stays inside the vehicle's lateral limit (with ``force_margin``)
  on every plant, so the nonlinear loop does not saturate and the linear design holds;
- ``0 <= r_f <= 1`` per unit step (the shaped reference stays inside the range
  the raw one spans), ``sum h_r = 1`` and ``sum h_f = 0`` (no force is needed to
  hold a constant velocity at hover).

The linear model's swing differs from the nonlinear plant's by a few per cent
at hover, so the budgets are applied with ``swing_margin``. The vertical axis
carries no payload swing at hover; its filters are the identity and zero.

Two modes, because speed and robustness pull apart (the feedback measures
velocity only, so a payload the feed-forward was not designed for swings freely):

- ``max_rise > 0`` (default 1.52 s, ``[reference] preset = "fast"``): the nominal 10-90 % rise is bounded and the
  LP minimises the worst swing over the off-nominal plants. Measured on the
  paper's pulses with the default (``mission``) loop (nonlinear plant, limits on,
  generated C, ``python -m pygen.analysis.shaped --mc 100``): nominal 14.89 deg,
  rise 1.523 s, overshoot 0.014 m/s, residual 0.47 / 0.037 deg; over 100 plants
  from the Monte Carlo ranges 48 % stay within 16.5 deg (95th percentile 21.8,
  worst 23.4 deg).
- ``max_rise = 0`` (``preset = "robust"``): the off-nominal swing is bounded by
  ``max_swing_off_nominal_deg`` and the rise is minimised. With 17 deg and 3.5 s
  of taps: nominal 14.70 deg, rise 1.785 s, overshoot 0.013 m/s, residual 0.42 /
  0.046 deg; 98 % of 100 plants within 16.5 deg (95th percentile 16.0, worst
  17.3 deg), rise at most 1.79 s.

No shaper meets both in front of a stiff velocity loop:
:func:`pygen.analysis.swing_bound.fraction_bound` needs a nominal rise of at least
1.59 s for 16.5 deg on 95 of ``pygen report``'s 100 plants
(``python -m pygen.analysis.robust_swing``). With a vehicle
(``[vehicle] model = "quadrotor"``) the loop model has its inner loop and delay
(:func:`loop_responses`), see :func:`shaper_for`.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import sparse
from scipy.optimize import linprog

from pygen.core.config import DesignConfig, VehicleSpec
from pygen.core.errors import DesignError
from pygen.core.linearise import hover_linearisation, reduce_to_velocity_model
from pygen.core.model import PlantParams
from pygen.core.ss import SS
from pygen.design.sampling import sample_system
from pygen.design.inner_loop import with_inner_loop
from pygen.design.lp_cache import lp_key, solved_once

__all__ = ["ShaperSpec", "Shaper", "design_shaper", "loop_step_responses", "loop_responses",
           "state_feedback_responses", "box_corners", "corner_plants", "identity_shaper", "shaped_step", "shaper_for",
           "spec_from_config", "lateral_force_limit"]

_SWING_STATE = {0: 1, 1: 0}  # x motion swings theta_L (state 1), y motion phi_L (state 0)


@dataclass(frozen=True)
class ShaperSpec:
    """What the shaper must achieve (``[reference]`` in the design file)."""

    max_swing_deg: float = 15.0
    max_swing_off_nominal_deg: float = 16.5
    step: float = 5.0  # m/s: the design step, and the velocity envelope of the reference
    m_L_range: tuple[float, float] = (0.1, 0.4)
    L_range: tuple[float, float] = (1.5, 2.5)
    d_range: tuple[float, float] = (0.5, 1.5)  # factors on the nominal swing damping
    duration: float = 2.5  # s of FIR taps
    knot: float = 0.05  # s between the LP's unknowns (linear in between)
    row_stride: int = 2  # the off-nominal plants are bounded every row_stride samples
    max_rise: float = 1.52  # s; > 0: a hard nominal 10-90 % rise bound, and the LP minimises the off-nominal swing
    rise_start: float = 0.11  # s: with max_rise, the nominal velocity stays below 10 % until then
    hold_off: float = 0.0  # s: the velocity stays below 10 % of the step this long (0: no such bound)
    max_overshoot: float = 0.012  # m/s
    residual_deg: tuple[float, float] = (0.4, 0.04)
    residual_after: tuple[float, float] = (3.0, 5.0)  # s after the edge
    swing_margin: float = 0.995  # the nonlinear plant swings ~0.3 % less than the linear model here
    force_margin: float = 0.9


@dataclass(frozen=True)
class Shaper:
    """Taps per axis (x, y, z), float64; ``taps[a][0]`` multiplies the newest sample.

    ``taps[a]`` (the reference filter) sums to 1, ``ff_taps[a]`` (the feed-forward
    force per m/s of reference, N s/m) to 0. Both have the same length.
    """

    taps: tuple[np.ndarray, np.ndarray, np.ndarray]
    ff_taps: tuple[np.ndarray, np.ndarray, np.ndarray]
    dt: float
    spec: ShaperSpec
    predicted: dict  # linear-model figures of the nominal plant at the design step

    @property
    def lengths(self) -> tuple[int, ...]:
        """Taps per axis."""
        return tuple(len(t) for t in self.taps)


def identity_shaper(dt: float, spec: ShaperSpec | None = None) -> Shaper:
    """Unshaped reference (one tap of 1 per axis, no feed-forward)."""
    one, zero = np.ones(1), np.zeros(1)
    return Shaper(taps=(one, one.copy(), one.copy()), ff_taps=(zero, zero.copy(), zero.copy()),
                  dt=dt, spec=spec or ShaperSpec(), predicted={})


def loop_responses(params: PlantParams, Kd: SS, dt: float, axis: int, n: int,
                   vehicle: VehicleSpec | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Unit steps on ``axis`` through the sampled loop (ZOH plant at hover, ``Kd``).

    ``"r"``: a unit step of the reference; ``"f"``: a unit step of force added to
    the controller's output. Each gives the velocity on that axis, the swing
    angle it excites [rad], the total force on that axis [N] and the feedback
    controller's part of it (``NAME_step`` clamps that part on its own), ``n``
    samples from the step (sample 0 is the period of the edge). With a
    ``vehicle`` (``model = "quadrotor"``) the force command goes through its
    linear inner loop (:func:`pygen.design.inner_loop.with_inner_loop`) and the
    controller sees the velocity ``vehicle.delay`` late (whole samples).
    """
    plant = reduce_to_velocity_model(*hover_linearisation(params), params)
    lag = 0
    if vehicle is not None:
        plant = with_inner_loop(plant, vehicle)
        lag = int(round(vehicle.delay / dt))
    Gd = sample_system(SS(plant.A, plant.B, plant.C, plant.D), dt, "zoh")
    A, B, C = np.asarray(Gd.A), np.asarray(Gd.B), np.asarray(Gd.C)
    KA, KB, KC, KD = (np.asarray(m, float) for m in (Kd.A, Kd.B, Kd.C, Kd.D))
    x = np.zeros((A.shape[0], 2))
    xk = np.zeros((KA.shape[0], 2))
    r = np.zeros((KB.shape[1], 2))
    r[axis, 0] = 1.0
    f = np.zeros((B.shape[1], 2))
    f[axis, 1] = 1.0
    swing = _SWING_STATE.get(axis)
    out = {key: np.empty((n, 2)) for key in ("v", "angle", "force", "feedback")}
    measured = [np.zeros((C.shape[0], 2)) for _ in range(lag)]
    for k in range(n):
        y = C @ x
        measured.append(y)
        e = r - measured.pop(0)
        u = KC @ xk + KD @ e + f
        out["v"][k] = y[axis]
        out["angle"][k] = x[swing] if swing is not None else 0.0
        out["force"][k] = u[axis]
        out["feedback"][k] = u[axis] - f[axis]
        x = A @ x + B @ u
        xk = KA @ xk + KB @ e
    return {src: {key: val[:, j].copy() for key, val in out.items()} for j, src in enumerate("rf")}


def loop_step_responses(params: PlantParams, Kd: SS, dt: float, axis: int, n: int) -> dict[str, np.ndarray]:
    """The unit reference step of :func:`loop_responses` (the unshaped 1-DOF loop)."""
    return loop_responses(params, Kd, dt, axis, n)["r"]


def state_feedback_responses(params: PlantParams, K: np.ndarray, dt: float, axis: int,
                             n: int) -> dict[str, dict[str, np.ndarray]]:
    """:func:`loop_responses` of a full-state feedback ``u = K (x_ref - x)`` (the LQR baseline).

    ``x_ref`` holds the reference velocity on ``axis`` and zero elsewhere; ``K``
    (3 x 7) acts on the 7-state hover model of ``params`` (ZOH at ``dt``).
    """
    plant = reduce_to_velocity_model(*hover_linearisation(params), params)
    Gd = sample_system(SS(plant.A, plant.B, plant.C, plant.D), dt, "zoh")
    A, B = np.asarray(Gd.A), np.asarray(Gd.B)
    K = np.asarray(K, float)
    x = np.zeros((A.shape[0], 2))
    x_ref = np.zeros((A.shape[0], 2))
    x_ref[2 + axis, 0] = 1.0
    f = np.zeros((B.shape[1], 2))
    f[axis, 1] = 1.0
    swing = _SWING_STATE.get(axis)
    out = {key: np.empty((n, 2)) for key in ("v", "angle", "force", "feedback")}
    for k in range(n):
        u_fb = K @ (x_ref - x)
        u = u_fb + f
        out["v"][k] = x[2 + axis]
        out["angle"][k] = x[swing] if swing is not None else 0.0
        out["force"][k] = u[axis]
        out["feedback"][k] = u_fb[axis]
        x = A @ x + B @ u
    return {src: {key: val[:, j].copy() for key, val in out.items()} for j, src in enumerate("rf")}


def _toeplitz(s: np.ndarray, n_taps: int) -> np.ndarray:
    """``T[k, i] = s[k - i]`` (0 for ``k < i``): the response to the FIR taps."""
    n = len(s)
    T = np.zeros((n, n_taps))
    for i in range(n_taps):
        T[i:, i] = s[: n - i]
    return T


def shaped_step(resp: dict[str, dict[str, np.ndarray]], h_r: np.ndarray, h_f: np.ndarray) -> dict[str, np.ndarray]:
    """The loop's response to a unit reference step through the shaper taps ``(h_r, h_f)``."""
    n = len(resp["r"]["v"])
    return {key: np.convolve(resp["r"][key], h_r)[:n] + np.convolve(resp["f"][key], h_f)[:n]
            for key in ("v", "angle", "force", "feedback")}


def box_corners(nominal: PlantParams, m_L: tuple[float, float], L: tuple[float, float],
                d_factor: tuple[float, float]) -> list[PlantParams]:
    """The 8 corners of the ``m_L`` x ``L`` x ``d`` box (``d`` as factors on ``nominal.d``)."""
    return [dataclasses.replace(nominal, m_L=m, L=length, d=nominal.d * f)
            for m in m_L for length in L for f in d_factor]


def corner_plants(nominal: PlantParams, spec: ShaperSpec) -> list[PlantParams]:
    """The corners of the m_L x L x d box and the middles of its edges through the nominal."""
    out = box_corners(nominal, spec.m_L_range, spec.L_range, spec.d_range)
    for m in spec.m_L_range:
        out.append(dataclasses.replace(nominal, m_L=m))
    for L in spec.L_range:
        out.append(dataclasses.replace(nominal, L=L))
    return out


def _knots(n: int, spacing: float) -> np.ndarray:
    """``P`` (n x m): linear interpolation of m knots ``spacing`` samples apart, the last at sample n - 1."""
    m = max(2, int(math.ceil((n - 1) / max(spacing, 1.0))) + 1)
    at = np.linspace(0.0, n - 1, m)
    P = np.zeros((n, m))
    for j in range(m):
        unit = np.zeros(m)
        unit[j] = 1.0
        P[:, j] = np.interp(np.arange(n), at, unit)
    return P


def _rise(t: np.ndarray, v: np.ndarray) -> float:
    return float(t[np.argmax(v >= 0.9)] - t[np.argmax(v >= 0.1)])


# HiGHS accepts a point whose rows exceed their bound by up to its primal feasibility tolerance
# (1e-7, in the LP's units: a response per unit step), and where it lands inside that band depends
# on the BLAS kernel. Every bound is tightened by ten times that, so the returned taps meet the
# stated bound when their response is computed again, on any machine: a rise of exactly
# ``max_rise`` is not read one period late because v came out 0.9 - 1e-10 at the bound's sample.
# The cost of the margin is 1e-6 of the step (5e-6 m/s, 3e-4 deg at the default step).
LP_BOUND_MARGIN = 1e-6


class _Rows:
    """The LP's inequality rows ``T z <= upper - LP_BOUND_MARGIN`` (and ``-T z <= ...`` when two-sided)."""

    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []
        self.bounds: list[np.ndarray] = []

    def bound(self, T: np.ndarray, upper: float, sel: np.ndarray | None = None, both: bool = True) -> None:
        if sel is not None:
            T = T[sel]
        for sign in ((1.0, -1.0) if both else (1.0,)):
            self.rows.append(sign * T)
            self.bounds.append(np.full(T.shape[0], upper - LP_BOUND_MARGIN))


def _constraints(nominal: PlantParams, loop: Any, dt: float, lateral_limit: float, spec: ShaperSpec,
                 diff: np.ndarray, horizon: int,
                 plants: list[PlantParams]) -> tuple[dict[str, np.ndarray], _Rows, np.ndarray]:
    """The nominal responses (per knot), the bounded rows, and the off-nominal swing rows (``<= tau``)."""
    n_taps = diff.shape[0]
    t = np.arange(horizon) * dt
    A = spec.step

    def responses(p: PlantParams) -> dict[str, np.ndarray]:
        # x and y are the same problem (the reduction keeps them identical): solve x
        resp = loop(p, 0, horizon)
        return {key: np.hstack([_toeplitz(resp[src][key], n_taps) @ diff for src in "rf"])
                for key in ("v", "angle", "force", "feedback")}

    rows = _Rows()
    nom = responses(nominal)
    force = spec.force_margin * lateral_limit / A
    rows.bound(nom["angle"], math.radians(spec.max_swing_deg) * spec.swing_margin / A)
    for after, lim in zip(spec.residual_after, spec.residual_deg):
        rows.bound(nom["angle"], math.radians(lim) / A, sel=t >= after)
    rows.bound(nom["v"], 1.0 + spec.max_overshoot / A, both=False)
    if spec.hold_off > 0:
        rows.bound(nom["v"], 0.1, sel=t < spec.hold_off, both=False)
    if spec.max_rise > 0:
        rows.bound(nom["v"], 0.1, sel=t < spec.rise_start, both=False)
        rows.bound(-nom["v"], -0.9, sel=t >= spec.rise_start + spec.max_rise, both=False)
    rows.bound(nom["force"], force)
    rows.bound(nom["feedback"], force)
    coarse = np.arange(horizon) % spec.row_stride == 0  # the corners' swing is slow: every few samples
    off_rows: list[np.ndarray] = []
    for p in plants:
        other = responses(p)
        off_rows += [other["angle"][coarse], -other["angle"][coarse]]
        rows.bound(other["force"], force, sel=coarse)
        rows.bound(other["feedback"], force, sel=coarse)
    n_z = nom["v"].shape[1]
    return nom, rows, np.vstack(off_rows) if off_rows else np.zeros((0, n_z))


def _solve(nom: dict[str, np.ndarray], rows: _Rows, off: np.ndarray, n_z: int, dt: float,
           lateral_limit: float, spec: ShaperSpec, t: np.ndarray) -> np.ndarray:
    """``[knots of g, knots of w, slacks, tau]`` of the LP, or :class:`DesignError`.

    Objective: the time the nominal velocity spends below 90 % of the step, through
    slacks ``s >= 0.9 - v`` (``s >= 0``); unlike the integral error it leaves the last
    10 % free, which is what the 10-90 % rise time measures. With ``max_rise`` the
    worst off-nominal swing ``tau`` comes first; without, ``tau`` is bounded instead.
    """
    A = spec.step
    n_s = int(np.count_nonzero(t < spec.residual_after[1]))
    n_rows = sum(len(b) for b in rows.bounds)
    # Sparse blocks: half the columns (the slacks) are an identity or zero, and stacking them dense
    # cost as much as the solve. HiGHS gets the same nonzeros (linprog passes it CSC either way).
    n_off = off.shape[0]
    A_ub = sparse.bmat([
        [sparse.csr_matrix(np.vstack(rows.rows)), sparse.csr_matrix((n_rows, n_s)), sparse.csr_matrix((n_rows, 1))],
        [sparse.csr_matrix(-nom["v"][:n_s]), -sparse.identity(n_s, format="csr"), sparse.csr_matrix((n_s, 1))],
        [sparse.csr_matrix(off), sparse.csr_matrix((n_off, n_s)), sparse.csr_matrix(-np.ones((n_off, 1)))],
    ], format="csr")
    b_ub = np.concatenate(rows.bounds + [np.full(n_s, -0.9), np.zeros(off.shape[0])])
    ends = np.zeros((2, 2 * n_z + n_s + 1))
    ends[0, n_z - 1] = ends[1, 2 * n_z - 1] = 1.0  # g ends at 1, w at 0
    big = 10.0 * lateral_limit / A
    tau_max = math.radians(spec.max_swing_off_nominal_deg) * spec.swing_margin / A - LP_BOUND_MARGIN
    cost = np.concatenate([-1e-3 * nom["v"].sum(axis=0), np.ones(n_s) * dt, [1e3 if spec.max_rise > 0 else 0.0]])
    bounds = ([(0.0, 1.0)] * n_z + [(-big, big)] * n_z + [(0.0, None)] * n_s
              + [(0.0, None if spec.max_rise > 0 else tau_max)])
    b_eq = np.array([1.0, 0.0])
    failure = []

    def solve() -> np.ndarray | None:
        res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=ends, b_eq=b_eq, bounds=bounds, method="highs")
        if res.status != 0:
            failure.append(res.message)
            return None
        return res.x

    x = solved_once(lp_key(cost, A_ub, b_ub, ends, b_eq, bounds), solve)
    if x is None:
        raise DesignError(
            f"reference.max_swing_deg: no {spec.duration:g} s shaper meets the budgets on this loop "
            f"({failure[0].split('.')[0].strip()}); raise reference.max_swing_deg, reference.max_rise_s "
            "or reference.duration"
        )
    return x


def _clean_taps(h_r: np.ndarray, h_f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Round-off zeros removed, sums made exactly 1 and 0, trailing zero taps dropped."""
    h_r = np.where(np.abs(h_r) < 1e-12, 0.0, h_r)
    h_f = np.where(np.abs(h_f) < 1e-12 * max(1.0, float(np.abs(h_f).max())), 0.0, h_f)
    h_r = h_r / h_r.sum()
    nonzero = h_f != 0
    if nonzero.any():
        h_f = h_f - nonzero * (h_f.sum() / np.count_nonzero(nonzero))
    n_used = int(max(np.nonzero(h_r)[0].max(), np.nonzero(h_f)[0].max() if nonzero.any() else 0)) + 1
    return h_r[:n_used], h_f[:n_used]


def design_shaper(nominal: PlantParams, Kd: SS | None, dt: float, lateral_limit: float, spec: ShaperSpec,
                  plants: list[PlantParams] | None = None, loop: Any = None) -> Shaper:
    """FIR taps for x and y from one linear program over the nominal and the corner plants.

    The LP variables are the shaped unit-step reference ``g[k]`` and the
    feed-forward force's unit-step response ``w[k]``, at knots ``spec.knot`` s
    apart over the FIR span and linear in between (``g = 1`` and ``w = 0`` from
    the last tap on); the taps are their differences.

    Parameters
    ----------
    nominal : the plant the controller was designed for.
    Kd : the discrete controller ``e -> u`` (force deviation).
    dt : its sample time.
    lateral_limit : the horizontal force limit per axis [N] (deviation from trim).
    spec : the budgets.
    plants : the off-nominal plants the swing is bounded on (default :func:`corner_plants`;
        ``[]`` designs for the nominal plant alone).
    loop : ``loop(params, axis, n)`` giving :func:`loop_responses`' dict for another
        feedback law (e.g. :func:`state_feedback_responses` bound to an LQR gain); default ``Kd``'s loop.

    Raises
    ------
    DesignError
        when the budgets cannot be met with ``spec.duration`` s of taps.
    """
    n_taps = max(2, int(round(spec.duration / dt)))
    horizon = n_taps + int(math.ceil((spec.residual_after[1] + 3.0) / dt))
    diff = (np.eye(n_taps) - np.eye(n_taps, k=-1)) @ _knots(n_taps, spec.knot / dt)  # taps h = diff @ P z
    n_z = diff.shape[1]
    t = np.arange(horizon) * dt
    if loop is None:
        loop = lambda p, axis, n: loop_responses(p, Kd, dt, axis, n)  # noqa: E731
    plants = corner_plants(nominal, spec) if plants is None else list(plants)
    nom, rows, off = _constraints(nominal, loop, dt, lateral_limit, spec, diff, horizon, plants)
    x = _solve(nom, rows, off, n_z, dt, lateral_limit, spec, t)
    h_r, h_f = _clean_taps(diff @ x[:n_z], diff @ x[n_z:2 * n_z])
    step = shaped_step(loop(nominal, 0, horizon), h_r, h_f)
    v = step["v"]
    ang = np.degrees(step["angle"]) * spec.step
    predicted = {
        "peak_swing_deg": float(np.abs(ang).max()),
        "rise_s": _rise(t, v),
        "overshoot": float((v.max() - 1.0) * spec.step),
        "residual_deg": [float(np.abs(ang[t >= a]).max()) for a in spec.residual_after],
        "peak_force": float(np.abs(step["force"]).max() * spec.step),
        "taps": len(h_r),
        "off_nominal_swing_deg": float(np.degrees(x[-1]) * spec.step),
    }
    return Shaper(taps=(h_r, h_r.copy(), np.ones(1)), ff_taps=(h_f, h_f.copy(), np.zeros(1)), dt=dt,
                  spec=spec, predicted=predicted)


def lateral_force_limit(p: PlantParams, max_tilt_deg: float) -> float:
    """The horizontal force limit per axis [N] (deviation from trim), as ``pygen.core.limits``."""
    return (p.m_c + p.m_L) * p.g * math.tan(math.radians(max_tilt_deg)) / math.sqrt(2.0)


def spec_from_config(cfg: DesignConfig) -> ShaperSpec:
    """The :class:`ShaperSpec` of a design's ``[reference]`` section."""
    r = cfg.reference
    return ShaperSpec(max_swing_deg=r.max_swing_deg, max_swing_off_nominal_deg=r.max_swing_off_nominal_deg,
                      step=r.step, m_L_range=r.m_L_range, L_range=r.L_range, d_range=r.d_factor_range,
                      duration=r.duration, max_rise=r.max_rise_s, knot=r.knot_s, row_stride=r.row_stride)


def shaper_for(cfg: DesignConfig, Kd: SS, dt: float) -> Shaper:
    """Design the shaper of ``cfg.reference`` for the discrete controller ``Kd``.

    With ``cfg.vehicle.model = "quadrotor"`` the LP's loop has the vehicle's
    linear inner loop and measurement delay in it (issue 13): a shaper tuned for
    the ideal plant overshoots and swings more behind an attitude loop.
    """
    vehicle = cfg.vehicle if cfg.vehicle.model == "quadrotor" else None
    loop = lambda p, axis, n: loop_responses(p, Kd, dt, axis, n, vehicle=vehicle)  # noqa: E731
    return design_shaper(cfg.plant, Kd, dt, lateral_force_limit(cfg.plant, cfg.limits.max_tilt_deg),
                         spec_from_config(cfg), loop=loop)
