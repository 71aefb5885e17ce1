"""Reference shaper: a per-axis FIR prefilter designed by linear programming.

The 1-DOF loop accelerates at the force limit on a velocity step, so the
payload swing is set by the limit, not by a choice. A prefilter ``r_f = h * r``
(FIR, taps ``h``) in front of the loop makes the swing a design choice: every
sampled closed-loop response to ``r`` is linear in ``h``, so bounds on the
swing, the force and the velocity overshoot over several plants at once are
linear constraints, and the tracking error of the nominal plant is a linear
objective (:func:`design_shaper`, ``scipy.optimize.linprog``).

The constraints, per unit step of the reference scaled to the design step
``spec.step`` (m/s):

- the payload angle stays within ``max_swing_deg`` (nominal plant) and
  ``max_swing_off_nominal_deg`` (the corners of the ``m_L`` x ``L`` ranges);
- after the edge, the nominal angle is back within ``residual_deg[0]`` from
  ``residual_after[0]`` s and within ``residual_deg[1]`` from ``residual_after[1]`` s;
- the velocity never exceeds the step by more than ``max_overshoot``;
- the force stays inside the vehicle's lateral limit (with ``force_margin``),
  so the nonlinear loop does not saturate and the linear design holds;
- ``h >= 0`` (a monotone shaped reference) and ``sum h = 1`` (unit DC gain).

The linear model's swing differs from the nonlinear plant's by a few per cent
at hover (``pygen report``), so the budgets are applied with ``swing_margin``.
The vertical axis carries no payload swing at hover; its filter is the identity.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import control as ct
import numpy as np
from scipy.optimize import linprog

from pygen.core.errors import DesignError
from pygen.core.linearise import hover_linearisation, reduce_to_velocity_model
from pygen.core.model import PlantParams
from pygen.core.ss import SS

__all__ = ["ShaperSpec", "Shaper", "design_shaper", "loop_step_responses", "identity_shaper"]

_SWING_STATE = {0: 1, 1: 0}  # x motion swings theta_L (state 1), y motion phi_L (state 0)


@dataclass(frozen=True)
class ShaperSpec:
    """What the shaper must achieve (``[reference]`` in the design file)."""

    max_swing_deg: float = 15.0
    max_swing_off_nominal_deg: float = 16.5
    step: float = 5.0  # m/s: the design step, and the velocity envelope of the reference
    m_L_range: tuple[float, float] = (0.1, 0.4)
    L_range: tuple[float, float] = (1.5, 2.5)
    duration: float = 2.5  # s of FIR taps
    max_overshoot: float = 0.01  # m/s
    residual_deg: tuple[float, float] = (0.3, 0.02)
    residual_after: tuple[float, float] = (3.0, 5.0)  # s after the edge
    swing_margin: float = 0.97
    force_margin: float = 0.9


@dataclass(frozen=True)
class Shaper:
    """Taps per axis (x, y, z), float64, each summing to 1; ``taps[a][0]`` multiplies the newest sample."""

    taps: tuple[np.ndarray, np.ndarray, np.ndarray]
    dt: float
    spec: ShaperSpec
    predicted: dict  # linear-model figures of the nominal plant at the design step

    @property
    def lengths(self) -> tuple[int, ...]:
        """Taps per axis."""
        return tuple(len(t) for t in self.taps)


def identity_shaper(dt: float, spec: ShaperSpec | None = None) -> Shaper:
    """Unshaped reference (one tap of 1 per axis).

    Parameters
    ----------
    dt : float
        Sample time [s].
    spec : ShaperSpec, optional

    Returns
    -------
    Shaper
    """
    one = np.ones(1)
    return Shaper(taps=(one, one.copy(), one.copy()), dt=dt, spec=spec or ShaperSpec(), predicted={})


def loop_step_responses(params: PlantParams, Kd: SS, dt: float, axis: int, n: int) -> dict[str, np.ndarray]:
    """Unit reference step on ``axis`` through the sampled loop (ZOH plant at hover, ``Kd``).

    Parameters
    ----------
    params : PlantParams
    Kd : SS
        The discrete controller.
    dt : float
        Sample time [s].
    axis : int
        0, 1 or 2 (x, y, z).
    n : int
        Samples to return.

    Returns
    -------
    dict
        The velocity on that axis, the swing angle it excites [rad] and the
        force deviation on that axis [N], each ``n`` samples from the step
        (sample 0 is the period of the edge).
    """
    plant = reduce_to_velocity_model(*hover_linearisation(params), params)
    Gd = ct.sample_system(ct.ss(plant.A, plant.B, plant.C, plant.D), dt, method="zoh")
    A, B, C = np.asarray(Gd.A), np.asarray(Gd.B), np.asarray(Gd.C)
    nx, nk = A.shape[0], Kd.A.shape[0]
    x = np.zeros(nx)
    xk = np.zeros(nk)
    r = np.zeros(Kd.B.shape[1])
    r[axis] = 1.0
    v = np.empty(n)
    ang = np.empty(n)
    f = np.empty(n)
    for k in range(n):
        e = r - C @ x
        u = Kd.C @ xk + Kd.D @ e
        v[k] = (C @ x)[axis]
        ang[k] = x[_SWING_STATE.get(axis, 0)] if axis in _SWING_STATE else 0.0
        f[k] = u[axis]
        x = A @ x + B @ u
        xk = Kd.A @ xk + Kd.B @ e
    return {"v": v, "angle": ang, "force": f}


def _toeplitz(s: np.ndarray, n_taps: int) -> np.ndarray:
    """``T[k, i] = s[k - i]`` (0 for ``k < i``): the response to the FIR taps."""
    n = len(s)
    T = np.zeros((n, n_taps))
    for i in range(n_taps):
        T[i:, i] = s[: n - i]
    return T


def _corner_plants(nominal: PlantParams, spec: ShaperSpec) -> list[PlantParams]:
    out = []
    for m in spec.m_L_range:
        for L in spec.L_range:
            out.append(dataclasses.replace(nominal, m_L=m, L=L))
    for m in spec.m_L_range:
        out.append(dataclasses.replace(nominal, m_L=m))
    for L in spec.L_range:
        out.append(dataclasses.replace(nominal, L=L))
    return out


def design_shaper(nominal: PlantParams, Kd: SS, dt: float, lateral_limit: float, spec: ShaperSpec) -> Shaper:
    """FIR taps for x and y from one linear program over the nominal and the corner plants.

    The LP variables are the shaped unit-step reference ``g[k]`` over the FIR span
    (``0 <= g <= 1``, ``g = 1`` from the last tap on); the taps are its differences,
    so the shaped reference never leaves the range the raw reference spans.

    Parameters
    ----------
    nominal : the plant the controller was designed for.
    Kd : the discrete controller ``e -> u`` (force deviation).
    dt : its sample time.
    lateral_limit : the horizontal force limit per axis [N] (deviation from trim).
    spec : the budgets.

    Raises
    ------
    DesignError
        when the budgets cannot be met with ``spec.duration`` s of taps.
    """
    n_taps = max(1, int(round(spec.duration / dt)))
    horizon = n_taps + int(math.ceil((spec.residual_after[1] + 3.0) / dt))
    A = spec.step
    diff = np.eye(n_taps) - np.eye(n_taps, k=-1)  # taps h = diff @ g
    t = np.arange(horizon) * dt
    rows: list[np.ndarray] = []
    bounds: list[np.ndarray] = []

    def bound(T: np.ndarray, upper: float, sel: np.ndarray | None = None, both: bool = True) -> None:
        if sel is not None:
            T = T[sel]
        rows.append(T)
        bounds.append(np.full(T.shape[0], upper))
        if both:
            rows.append(-T)
            bounds.append(np.full(T.shape[0], upper))

    def responses(p: PlantParams) -> dict[str, np.ndarray]:
        # x and y are the same problem (the reduction keeps them identical): solve x
        step = loop_step_responses(p, Kd, dt, 0, horizon)
        return {k: _toeplitz(v, n_taps) @ diff for k, v in step.items()}

    nom = responses(nominal)
    force = spec.force_margin * lateral_limit / A
    bound(nom["angle"], math.radians(spec.max_swing_deg) * spec.swing_margin / A)
    for after, lim in zip(spec.residual_after, spec.residual_deg):
        bound(nom["angle"], math.radians(lim) / A, sel=t >= after)
    bound(nom["v"], 1.0 + spec.max_overshoot / A, both=False)
    bound(nom["force"], force)
    for p in _corner_plants(nominal, spec):
        other = responses(p)
        bound(other["angle"], math.radians(spec.max_swing_off_nominal_deg) * spec.swing_margin / A)
        bound(other["force"], force)
    last = np.zeros((1, n_taps))
    last[0, -1] = 1.0
    res = linprog(-nom["v"].sum(axis=0), A_ub=np.vstack(rows), b_ub=np.concatenate(bounds),
                  A_eq=last, b_eq=[1.0], bounds=[(0.0, 1.0)] * n_taps, method="highs")
    if res.status != 0:
        raise DesignError(
            f"reference.max_swing_deg: no {spec.duration:g} s prefilter meets the budgets on this loop "
            f"({res.message.split('.')[0].strip()}); raise reference.max_swing_deg or reference.duration"
        )
    h = np.diff(np.concatenate([[0.0], res.x]))
    h[np.abs(h) < 1e-12] = 0.0
    h /= h.sum()
    n_used = int(np.nonzero(h)[0].max()) + 1  # drop trailing zero taps
    h = h[:n_used]
    step = loop_step_responses(nominal, Kd, dt, 0, horizon)
    v = _toeplitz(step["v"], n_used) @ h
    ang = np.degrees(_toeplitz(step["angle"], n_used) @ h) * A
    predicted = {
        "peak_swing_deg": float(np.abs(ang).max()),
        "rise_s": float(t[np.argmax(v >= 0.9)] - t[np.argmax(v >= 0.1)]),
        "overshoot": float((v.max() - 1.0) * A),
        "residual_deg": [float(np.abs(ang[t >= a]).max()) for a in spec.residual_after],
        "taps": n_used,
    }
    return Shaper(taps=(h, h.copy(), np.ones(1)), dt=dt, spec=spec, predicted=predicted)
