"""Discretisation of the reduced controller and the sample-rate checks."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pygen.core.config import DiscretisationSpec
from pygen.core.errors import DesignError
from pygen.core.linearise import LinearPlant
from pygen.design.reduction import loop_poles
from pygen.design.sampling import sample_system
from pygen.core.ss import SS, ss_freqresp

__all__ = ["DiscreteController", "discretise", "sample_controller", "crossover_frequency", "discrete_loop_poles"]

# A sample rate below this many times the loop crossover (a common rule for
# digital control is 20-30x) is a warning; the
# discrete loop going unstable is an error.
_MIN_RATE_PER_CROSSOVER = 20.0


@dataclass(frozen=True)
class DiscreteController:
    """The sampled controller and the checks of its rate.

    Attributes
    ----------
    sys : SS
        The discrete controller (matrices of ``x[k+1] = A x[k] + B e[k]``).
    dt : float
        Sample time [s].
    method, prewarp
        The discretisation method and its prewarping frequency [rad/s].
    crossover : float
        Highest unity-gain crossing of sigma_max(G K) [rad/s].
    closed_loop_poles : ndarray
        z-plane poles of the loop with the zoh-sampled true plant.
    warnings : tuple of str
        E.g. a sample rate too close to the crossover.
    """

    sys: SS
    dt: float
    method: str
    prewarp: float
    crossover: float  # rad/s, highest unity-gain crossing of sigma_max(G K)
    closed_loop_poles: np.ndarray  # z-plane, with the zoh-sampled true plant
    warnings: tuple[str, ...]


def crossover_frequency(plant: LinearPlant, K: SS, w: np.ndarray | None = None) -> float:
    """Highest frequency where the largest singular value of G(jw) K(jw) crosses 1.

    Parameters
    ----------
    plant : LinearPlant
    K : SS
        The continuous controller.
    w : ndarray, optional
        Frequency grid [rad/s] (default: a log grid wide enough for the paper's loop).

    Returns
    -------
    float
        [rad/s].
    """
    if w is None:
        w = np.logspace(-4, 5, 2000)
    G = ss_freqresp(SS(plant.A, plant.B, plant.C, plant.D), w)
    sv = np.linalg.svd(G @ ss_freqresp(K, w), compute_uv=False)[:, 0]
    above = np.nonzero(sv >= 1.0)[0]
    return float(w[above[-1]]) if len(above) else 0.0


def discrete_loop_poles(plant: LinearPlant, Kd: SS, dt: float) -> np.ndarray:
    """Poles of the sampled loop: zoh plant, controller Kd, u = Kd (r - y).

    Parameters
    ----------
    plant : LinearPlant
    Kd : SS
        The discrete controller.
    dt : float
        Sample time [s].

    Returns
    -------
    ndarray
        z-plane poles (stable when all lie inside the unit circle).
    """
    Gd = sample_system(SS(plant.A, plant.B, plant.C, plant.D), dt, "zoh")
    A, B, C = Gd.A, Gd.B, Gd.C
    Acl = np.block([[A - B @ Kd.D @ C, B @ Kd.C], [-Kd.B @ C, Kd.A]])
    return np.linalg.eigvals(Acl)


def _unstable_message(plant: LinearPlant, K: SS, dt: float, worst: float, wc: float, fastest: float) -> str:
    """Why the sampled loop is unstable: a slow rate only when dt breaks the crossover rule."""
    head = f"discretisation.dt: the loop sampled at {dt:g} s is unstable (|z| = {worst:.6g})"
    dt_max = 2 * math.pi / (wc * _MIN_RATE_PER_CROSSOVER) if wc > 0 else math.inf
    if dt > dt_max:
        return (f"{head}: {dt:g} s is too slow for the loop crossover {wc / (2 * math.pi):.4g} Hz; "
                f"use dt <= {dt_max:.3g} s")
    slowest = float(np.max(loop_poles(plant, K).real))
    if abs(slowest) * dt < 1e-12:
        return (f"{head}, and not because it is slow: the continuous loop's slowest pole "
                f"s = {slowest:.3g} rad/s maps to z = exp(s dt), which rounds to |z| = 1; "
                "the design itself is marginal (check the weights)")
    rate = (f"dt is within {_MIN_RATE_PER_CROSSOVER:g}x the loop crossover {wc / (2 * math.pi):.4g} Hz" if wc > 0
            else "the loop gain never reaches 1")
    return (f"{head}, and not because it is slow ({rate}); the controller's fastest pole is {fastest:.4g} rad/s "
            f"against the Nyquist frequency {math.pi / dt:.4g} rad/s: check the weights")


def sample_controller(K: SS, spec: DiscretisationSpec) -> SS:
    """``K`` sampled at ``spec.dt`` with ``spec.method`` (and ``spec.prewarp`` for tustin).

    The sampling step of :func:`discretise` without its loop checks, for
    analyses that sample a controller whose loop is marginal by construction
    (the report's zero-thrust model).
    """
    prewarp = spec.prewarp if spec.method == "tustin" and spec.prewarp else None
    return sample_system(K, spec.dt, spec.method, prewarp)


def discretise(K: SS, plant: LinearPlant, spec: DiscretisationSpec) -> DiscreteController:
    """Sample ``K`` at ``spec.dt`` and check the rate against the loop and the poles.

    Parameters
    ----------
    K : SS
        The reduced continuous controller.
    plant : LinearPlant
    spec : DiscretisationSpec

    Returns
    -------
    DiscreteController

    Raises
    ------
    DesignError
        When the sampled loop is unstable.
    """
    warnings: list[str] = []
    dt = spec.dt
    nyquist = math.pi / dt
    wc = crossover_frequency(plant, K)
    if wc * _MIN_RATE_PER_CROSSOVER > nyquist * 2:
        ratio = (2 * nyquist) / wc if wc else math.inf
        warnings.append(
            f"sample rate {1 / dt:.4g} Hz is only {ratio:.3g}x the loop crossover "
            f"{wc / (2 * math.pi):.4g} Hz (want >= {_MIN_RATE_PER_CROSSOVER:g}x)"
        )
    fastest = float(np.max(np.abs(np.linalg.eigvals(K.A)))) if K.nstates else 0.0
    if fastest > nyquist:
        warnings.append(
            f"fastest controller pole {fastest:.4g} rad/s is {fastest / nyquist:.3g}x above "
            f"the Nyquist frequency {nyquist:.4g} rad/s; it will be warped by {spec.method}"
        )
    Kd = sample_controller(K, spec)
    poles = discrete_loop_poles(plant, Kd, dt)
    worst = float(np.max(np.abs(poles)))
    if worst >= 1.0:
        raise DesignError(_unstable_message(plant, K, dt, worst, wc, fastest))
    return DiscreteController(
        sys=Kd,
        dt=dt,
        method=spec.method,
        prewarp=spec.prewarp,
        crossover=wc,
        closed_loop_poles=poles,
        warnings=tuple(warnings),
    )
