"""LQR baseline on the same 7-state hover model: full-state feedback, tuned to match a rise time.

The paper compares its H-infinity loop with an LQR (abstract: "up to a 50 %
reduction in load oscillations"). This module builds that baseline so the
comparison can be measured:

- **Model.** The 7-state plant of :mod:`pygen.core.linearise`,
  ``x = [phi_L, theta_L, vx, vy, vz, phi_L_dot, theta_L_dot]``, sampled with a
  zero-order hold at the controller period ``dt`` (the same ``dt`` as the
  H-infinity controller).
- **Control law.** Full-state feedback (every state measured; the H-infinity
  controller only measures the three velocities):
  ``u = trim + K (x_ref - x)`` with ``x_ref = [0, 0, r, 0, 0]``. At a
  constant velocity the hover model needs no force deviation, so this tracks
  ``r`` without an integrator; a constant force disturbance is *not* rejected.
  In terms of the measured velocity error ``e = r - v_meas`` (the same noisy
  measurement the H-infinity controller gets) this is
  ``u = trim + K_v e - K_p x_pend``. The output is clamped to the force limits
  when given (no integrator, so no wind-up).
- **Gain.** Discrete LQR (``scipy.linalg.solve_discrete_are``) with Bryson's
  rule: ``Q = diag(1 / x_max^2)``, ``R = diag(1 / u_max^2)``, with
  ``x_max = [20 deg, 20 deg, v_max, v_max, v_max, 20 deg/s, 20 deg/s]``
  (:data:`BRYSON_X_MAX`: the paper's 20 deg swing target) and ``u_max`` the
  vehicle's force range around trim per axis (:func:`force_scale`). The one
  free scalar, the velocity-error scale ``v_max``, is found by bisection on
  ``log10 v_max`` so that the vx 10-90 % rise time of the exact sampled linear
  loop equals a target (the H-infinity loop's, measured by the caller on the
  linear plant). A scalar on ``R`` alone cannot do this: with the swing
  weighted, the loop's speed is set by the ratio of the velocity and swing
  weights and stays above 1 s however cheap the force.

:func:`simulate_state_feedback` runs the law in the host simulator's C loop
(:func:`host_sim.simulate.simulate`, the law itself in C), the same loop as the
H-infinity controller's, and returns a ``SimResult``, so
:func:`host_sim.metrics.compute_metrics` applies unchanged.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
import numpy as np
import scipy.linalg as sla

from host_sim.controllers import StateFeedbackController
from host_sim.plant_fast import FastPlant
from host_sim.scenarios import Scenario
from host_sim.simulate import SimResult, simulate
from pygen.analysis.frequency import zoh_plant
from pygen.core.config import LimitsSpec
from pygen.core.errors import DesignError
from pygen.core.limits import force_limits
from pygen.core.linearise import LinearPlant
from pygen.core.model import PlantParams

__all__ = [
    "BRYSON_X_MAX",
    "LqrDesign",
    "StateFeedback",
    "force_scale",
    "bryson_weights",
    "dlqr",
    "rise_time",
    "step_response",
    "tune_lqr",
    "simulate_state_feedback",
]

#: Bryson's-rule state scales: 20 deg load angles (the paper's swing target),
#: 1 m/s velocity error (replaced by the tuned ``v_max``), 20 deg/s swing rates.
BRYSON_X_MAX = (
    math.radians(20.0), math.radians(20.0), 1.0, 1.0, 1.0, math.radians(20.0), math.radians(20.0),
)
_VELOCITY = slice(2, 5)


@dataclass(frozen=True)
class LqrDesign:
    """A tuned discrete LQR: ``u = trim + K (x_ref - x)``."""

    K: np.ndarray  # 3 x 7
    Q: np.ndarray
    R: np.ndarray
    v_max: float  # tuned Bryson scale of the velocity error [m/s]
    dt: float
    trim: np.ndarray
    closed_loop_poles: np.ndarray  # z-plane, ZOH plant
    rise_time: float  # vx 10-90 % rise time of the exact sampled loop [s]
    target_rise_time: float
    tolerance: float  # |rise_time - target| achieved is below this [s]
    iterations: int
    x_max: tuple[float, ...]
    u_max: tuple[float, float, float]


def force_scale(params: PlantParams, limits: LimitsSpec) -> np.ndarray:
    """Per-axis force range around trim [N]: the smaller distance from trim to a force limit."""
    u_min, u_max = force_limits(params, limits)
    trim = np.array([0.0, 0.0, -(params.m_c + params.m_L) * params.g])
    return np.minimum(u_max - trim, trim - u_min)


def bryson_weights(u_max: np.ndarray, v_max: float, x_max: tuple[float, ...] = BRYSON_X_MAX) -> tuple[np.ndarray, np.ndarray]:
    """``Q = diag(1/x_max^2)`` with the velocity scales set to ``v_max``; ``R = diag(1/u_max^2)``."""
    scales = np.asarray(x_max, float).copy()
    scales[_VELOCITY] = v_max
    Q = np.diag(1.0 / scales**2)
    R = np.diag(1.0 / np.asarray(u_max, float) ** 2)
    return Q, R


def dlqr(plant: LinearPlant, Q: np.ndarray, R: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR gain for the ZOH-sampled plant; returns ``(K, closed-loop z-poles)``."""
    G = zoh_plant(plant, dt)
    try:
        P = sla.solve_discrete_are(G.A, G.B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"LQR: discrete Riccati equation has no stabilising solution ({exc})") from None
    K = np.linalg.solve(R + G.B.T @ P @ G.B, G.B.T @ P @ G.A)
    poles = np.linalg.eigvals(G.A - G.B @ K)
    return K, poles


def rise_time(t: np.ndarray, y: np.ndarray, start: float, amplitude: float, lo: float = 0.1, hi: float = 0.9) -> float:
    """10-90 % rise time after a step of ``amplitude`` at ``start`` (linear interpolation).

    The crossing times are the first after ``start`` where ``y / amplitude``
    reaches ``lo`` and ``hi``; ``nan`` when ``hi`` is never reached.
    """
    sel = t >= start - 1e-9
    ts, ys = t[sel], np.asarray(y, float)[sel] / amplitude

    def crossing(level: float) -> float:
        idx = np.nonzero(ys >= level)[0]
        if len(idx) == 0:
            return math.nan
        k = int(idx[0])
        if k == 0:
            return float(ts[0])
        y0, y1 = ys[k - 1], ys[k]
        return float(ts[k - 1] + (level - y0) / (y1 - y0) * (ts[k] - ts[k - 1]))

    return crossing(hi) - crossing(lo)


def step_response(plant: LinearPlant, K: np.ndarray, dt: float, amplitude: float = 5.0, axis: int = 0,
                  duration: float = 15.0) -> tuple[np.ndarray, np.ndarray]:
    """Exact sampled response of velocity ``axis`` to a reference step (ZOH plant, no limits)."""
    G = zoh_plant(plant, dt)
    Acl = G.A - G.B @ K
    x_ref = np.zeros(7)
    x_ref[2 + axis] = amplitude
    b = G.B @ K @ x_ref
    n = int(round(duration / dt))
    x = np.zeros(7)
    y = np.empty(n)
    for k in range(n):
        y[k] = x[2 + axis]
        x = Acl @ x + b
    return np.arange(n) * dt, y


def _design(plant: LinearPlant, u_max: np.ndarray, v_max: float, dt: float) -> tuple[np.ndarray, np.ndarray, float]:
    Q, R = bryson_weights(u_max, v_max)
    K, poles = dlqr(plant, Q, R, dt)
    t, y = step_response(plant, K, dt)
    r = rise_time(t, y, 0.0, 5.0)
    return K, poles, (math.inf if math.isnan(r) else r)


def tune_lqr(
    plant: LinearPlant,
    params: PlantParams,
    limits: LimitsSpec,
    dt: float,
    target_rise_time: float,
    tolerance: float = 1e-4,
    log_v_range: tuple[float, float] = (-4.0, 3.0),
) -> LqrDesign:
    """Bisect ``log10 v_max`` until the vx rise time is within ``tolerance`` s of the target.

    The rise time grows with ``v_max`` (a more tolerated velocity error, a
    gentler loop); the bracket ``log_v_range`` must contain the target or
    :class:`DesignError` gives the reachable range.
    """
    if not (math.isfinite(target_rise_time) and target_rise_time > 0):
        raise DesignError(f"LQR: target rise time must be a positive number of seconds, got {target_rise_time!r}")
    u_max = force_scale(params, limits)
    lo, hi = log_v_range
    r_lo = _design(plant, u_max, 10.0**lo, dt)[2]
    r_hi = _design(plant, u_max, 10.0**hi, dt)[2]
    if not r_lo <= target_rise_time <= r_hi:
        raise DesignError(
            f"LQR: target rise time {target_rise_time:.4g} s outside [{r_lo:.4g}, {r_hi:.4g}] s "
            f"reachable with v_max in [1e{lo:g}, 1e{hi:g}] m/s"
        )
    iterations = 0
    while True:
        mid = 0.5 * (lo + hi)
        K, poles, r = _design(plant, u_max, 10.0**mid, dt)
        iterations += 1
        if abs(r - target_rise_time) <= tolerance:
            break
        if iterations >= 200:
            raise DesignError(f"LQR: bisection did not reach {tolerance:g} s in 200 steps (at {r:.6g} s)")
        if r > target_rise_time:
            hi = mid
        else:
            lo = mid
    if not np.all(np.abs(poles) < 1.0):
        raise DesignError("LQR: the tuned gain does not stabilise the sampled plant")
    Q, R = bryson_weights(u_max, 10.0**mid)
    return LqrDesign(
        K=K, Q=Q, R=R, v_max=10.0**mid, dt=dt, trim=np.asarray(plant.trim_force, float),
        closed_loop_poles=poles, rise_time=r, target_rise_time=target_rise_time,
        tolerance=tolerance, iterations=iterations, x_max=tuple(BRYSON_X_MAX),
        u_max=tuple(float(v) for v in u_max),
    )


@dataclass
class StateFeedback(StateFeedbackController):
    """The LQR law as a controller of the measured state, with optional output clamping.

    A :class:`host_sim.controllers.StateFeedbackController` (the simulator runs it
    in its C loop) made from an :class:`LqrDesign`.
    """

    @classmethod
    def from_design(cls, design: LqrDesign, params: PlantParams, limits: LimitsSpec) -> "StateFeedback":
        """With the force limits of ``limits`` when ``limits.saturation``, else unclamped.

        Parameters
        ----------
        design : LqrDesign
        params : pygen.core.model.PlantParams
            The vehicle (its force limits).
        limits : pygen.core.config.LimitsSpec

        Returns
        -------
        StateFeedback
        """
        if limits.saturation:
            u_min, u_max = force_limits(params, limits)
            return cls(design.K, design.trim, design.dt, u_min, u_max)
        return cls(design.K, design.trim, design.dt)


def simulate_state_feedback(controller: StateFeedback, plant: FastPlant, scenario: Scenario,
                            substeps: int | None = None) -> SimResult:
    """Closed loop of ``controller`` with ``plant`` through ``scenario``.

    The host simulator's loop (:func:`host_sim.simulate.simulate`): per period the
    measurement (``delay_periods`` old; velocity plus the scenario's noise,
    pendulum states exact) gives ``e = r - v_meas``, the force is held over the
    period and the C plant integrates it with RK4 (``substeps`` per period,
    default :func:`host_sim.simulate.default_substeps`) under ``f_env``.
    Status 1 (``SATURATED``) marks a clamped output.

    Parameters
    ----------
    controller : StateFeedback
    plant : host_sim.plant_fast.FastPlant
    scenario : host_sim.scenarios.Scenario
    substeps : int, optional

    Returns
    -------
    host_sim.simulate.SimResult
    """
    return simulate(controller, plant, scenario, substeps=substeps)
