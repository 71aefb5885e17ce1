"""Controller order reduction with a stability check against the true plant."""
from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np
import scipy.linalg as sla

from pygen.core.config import REDUCTION_METHODS, ReductionSpec
from pygen.core.errors import DesignError, shown
from pygen.core.linearise import LinearPlant
from pygen.core.ss import SS, from_control, to_control

__all__ = ["ReductionResult", "reduce_controller", "is_stable", "unstable_controller_error", "hankel_singular_values", "loop_poles"]


@dataclass(frozen=True)
class ReductionResult:
    """The reduced controller and how it was reached.

    Attributes
    ----------
    controller : SS
    hankel_singular_values : ndarray
        Of the full controller, descending.
    error_bound : float
        2 x the sum of the discarded Hankel singular values.
    method : str
    closed_loop_poles : ndarray
        Of the reduced controller with the unregularised plant.
    block_orders, block_methods : tuple
        States and method per decoupled block (structure ``"decoupled"``).
    rejected : tuple of str
        Candidates (block, order, method) that failed a check, and why.
    """

    controller: SS
    hankel_singular_values: np.ndarray
    error_bound: float  # 2 * sum of discarded Hankel singular values (both methods)
    method: str
    closed_loop_poles: np.ndarray  # reduced controller with the unregularised plant
    block_orders: tuple[int, ...] = ()  # states per decoupled block (structure "decoupled")
    block_methods: tuple[str, ...] = ()  # reduction method each block got
    rejected: tuple[str, ...] = ()  # (block, order, method) candidates that failed a check, and why


def loop_poles(plant: LinearPlant, K: SS) -> np.ndarray:
    """Poles of the unity negative-feedback loop u = K (r - y), y = G u (D_G = 0).

    Parameters
    ----------
    plant : LinearPlant
    K : SS

    Returns
    -------
    ndarray
        s-plane poles.
    """
    A, B, C = plant.A, plant.B, plant.C
    Acl = np.block([[A - B @ K.D @ C, B @ K.C], [-K.B @ C, K.A]])
    return np.linalg.eigvals(Acl)


def hankel_singular_values(K: SS) -> np.ndarray:
    """Hankel singular values of a stable ``K`` from its two Gramians (descending).

    Tiny negative eigenvalues from rounding are clipped to zero instead of
    producing NaN.

    Parameters
    ----------
    K : SS

    Returns
    -------
    ndarray
    """
    Wc = sla.solve_continuous_lyapunov(K.A, -K.B @ K.B.T)
    Wo = sla.solve_continuous_lyapunov(K.A.T, -K.C.T @ K.C)
    ev = np.clip(np.linalg.eigvals(Wc @ Wo).real, 0.0, None)
    return np.sort(np.sqrt(ev))[::-1]


def is_stable(K: SS) -> bool:
    """Every pole of the continuous ``K`` in the open left half-plane.

    Parameters
    ----------
    K : SS

    Returns
    -------
    bool
    """
    return bool(np.all(np.linalg.eigvals(K.A).real < 0))


def unstable_controller_error(full_order: int) -> DesignError:
    """The error for reducing an unstable controller: balanced reduction needs a stable one.

    Parameters
    ----------
    full_order : int
        States of the unstable controller.

    Returns
    -------
    DesignError
    """
    return DesignError(
        f"full controller is not stable, so balanced reduction does not apply; "
        f"set reduction.order = {full_order} (the full order) or change the weights"
    )


def reduce_controller(K: SS, plant: LinearPlant, spec: ReductionSpec) -> ReductionResult:
    """Reduce ``K`` to ``spec.order`` states.

    Parameters
    ----------
    K : SS
        The full-order controller.
    plant : LinearPlant
        The true plant, for the closed-loop check.
    spec : ReductionSpec

    Returns
    -------
    ReductionResult

    Raises
    ------
    DesignError
        When ``K`` is unstable or the loop with the reduced controller is.
    """
    n = K.nstates
    if spec.order > n:
        raise DesignError(
            f"reduction.order: {shown(spec.order)} is larger than the full controller's {n} states"
        )
    stable = is_stable(K)
    if spec.order == n:
        Kr = K  # nothing to reduce; Hankel values exist only for a stable controller
        hsv = hankel_singular_values(K) if stable else np.zeros(0)
    elif not stable:
        raise unstable_controller_error(n)
    else:
        hsv = hankel_singular_values(K)
        Kr = from_control(ct.balanced_reduction(to_control(K), spec.order, method=spec.method))
    poles = loop_poles(plant, Kr)
    if not np.all(poles.real < 0):
        worst = poles[np.argmax(poles.real)]
        others = [m for m in REDUCTION_METHODS if m != spec.method]
        raise DesignError(
            f"reduced controller ({spec.method}, order {spec.order}) destabilises the true plant: "
            f"closed-loop pole at {worst.real:.4g}{worst.imag:+.4g}j; try reduction.method = "
            f"'{others[0]}' or a higher reduction.order"
        )
    return ReductionResult(
        controller=Kr,
        hankel_singular_values=hsv,
        error_bound=float(2 * hsv[spec.order :].sum()),
        method=spec.method,
        closed_loop_poles=poles,
    )
