"""Controller order reduction with a stability check against the true plant."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from slycot import ab09ad

from pygen.core.config import REDUCTION_METHODS, ReductionSpec
from pygen.core.errors import DesignError, shown
from pygen.core.linearise import LinearPlant
from pygen.core.ss import SS
from pygen.design.sampling import balanced_reduction

__all__ = ["ReductionResult", "reduce_controller", "is_stable", "unstable_controller_error", "hankel_singular_values", "loop_poles"]


@dataclass(frozen=True)
class ReductionResult:
    """The reduced controller and how it was reached.

    Attributes
    ----------
    controller : SS
    hankel_singular_values : ndarray
        Of the full controller, descending (SLICOT's square-root method, see
        :func:`hankel_singular_values`; per block for structure ``"decoupled"``).
    error_bound : float
        2 x the sum of the discarded Hankel singular values: a bound on
        ``||K - Kr||_inf`` for the controller returned (balanced truncation and
        singular perturbation alike). For structure ``"decoupled"`` it is the largest
        block's, since ``K - Kr`` is block diagonal. The bound can be attained (the z
        blocks of the ``disturbance`` designs do, to 1e-13), so a measured error may
        exceed it by rounding.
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
    """Hankel singular values of a stable ``K`` (descending), by SLICOT's square-root method.

    SLICOT AB09AD - the routine ``control.balanced_reduction`` truncates with, called
    with its options (``job="B"``, ``equil="N"``) on this very realisation - gets
    the Cholesky factors of the two Gramians by Hammarling's method and the values
    as the singular values of their product. It never forms the Gramians or the
    product ``Wc @ Wo``. That product was what ``scipy.linalg.solve_continuous_lyapunov``
    plus ``eig`` used to compute here, and on a badly scaled controller it is wrong:
    the paper design's z block has poles from -1.6e-3 to -5.3e5 rad/s,
    ``||A|| = 6.7e6`` and ``cond(A) = 5e12``. Its observability Gramian came out with a
    relative error of 1e-5 and its second Hankel value as 13.16 (OpenBLAS Haswell and
    Zen kernels) or 12.48 (Prescott), where the exact value is 15.778 (80-digit
    arithmetic, and AB09AD on every kernel). So the reported bound
    ``2 * sum(discarded)`` was smaller than the error of the returned controller
    (26.44 < 31.44).

    A value at most ``n * eps * sigma_1`` is below what double precision resolves
    (SLICOT's own tolerance for the minimal order) and is returned as 0. That way the
    uncontrollable or unobservable directions of two identical blocks tie exactly
    instead of as rounding noise.

    Parameters
    ----------
    K : SS
        Stable (every pole in the open left half-plane).

    Returns
    -------
    ndarray
        ``K.nstates`` values.

    Raises
    ------
    slycot.exceptions.SlycotArithmeticError
        When ``K`` is not stable or the Schur form fails (a ``RuntimeError`` raised by
        SLICOT, which the pipeline's numerical stages report as a design error).
    """
    n = K.nstates
    if n == 0:
        return np.zeros(0)
    m, p = K.B.shape[1], K.C.shape[0]
    A, B, C = (np.array(M, dtype=float, order="F") for M in (K.A, K.B, K.C))  # SLICOT overwrites them
    # nr=None: SLICOT picks the minimal order, so a non-minimal K does not warn; the
    # values of the full realisation come back either way
    *_, hsv = ab09ad("C", "B", "N", n, m, p, A, B, C, tol=0.0)
    hsv = np.sort(np.asarray(hsv, dtype=float))[::-1]
    hsv[hsv <= n * np.finfo(float).eps * hsv[0]] = 0.0
    return hsv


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
        Kr = balanced_reduction(K, spec.order, spec.method)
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
