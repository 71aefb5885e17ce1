"""Sampling and balanced reduction of an :class:`~pygen.core.ss.SS`, without python-control.

python-control's ``sample_system`` and ``balanced_reduction`` are thin wrappers: the first
calls ``scipy.signal.cont2discrete``, the second SLICOT (``ab09ad``/``ab09md``/``ab09nd``
through slycot). Importing python-control, though, loads scipy.signal, scipy.stats and
matplotlib (about 1.5 s of CPU), which is most of ``pygen design``'s start-up. These are the
same operations, in the same order on the same float64 matrices, so the results are
bit-identical to python-control's (``tests/test_sampling.py`` compares them on the default
design and on random systems); the design stages call these instead.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from pygen.core.ss import SS

__all__ = ["SAMPLING_METHODS", "sample_system", "balanced_reduction"]

#: The methods :func:`sample_system` implements (those ``discretisation.method`` accepts).
SAMPLING_METHODS = ("zoh", "tustin")


def _matrices(sys: SS) -> tuple[np.ndarray, ...]:
    # python-control's StateSpace holds float64 2-D arrays; so do these
    return tuple(np.array(getattr(sys, k), dtype=float, ndmin=2) for k in "ABCD")


def sample_system(sys: SS, dt: float, method: str = "zoh", prewarp: float | None = None) -> SS:
    """``sys`` sampled at ``dt``: ``control.sample_system(sys, dt, method, prewarp_frequency=prewarp)``.

    Parameters
    ----------
    sys : SS
        Continuous-time system.
    dt : float
        Sample time [s].
    method : {'zoh', 'tustin'}
        Zero-order hold, or the bilinear (Tustin) transform.
    prewarp : float, optional
        Tustin only: the frequency [rad/s] at which the continuous and sampled responses agree.

    Returns
    -------
    SS
        The discrete system (its period is ``dt``).
    """
    a, b, c, d = _matrices(sys)
    if method == "zoh":  # scipy.signal.cont2discrete(method='zoh')
        em_upper = np.hstack((a, b))
        em_lower = np.hstack((np.zeros((b.shape[1], a.shape[0])), np.zeros((b.shape[1], b.shape[1]))))
        ms = sla.expm(dt * np.vstack((em_upper, em_lower)))[:a.shape[0], :]
        return SS(ms[:, 0:a.shape[1]], ms[:, a.shape[1]:], c, d)
    if method == "tustin":  # python-control's prewarp, then cont2discrete(method='gbt', alpha=0.5)
        if prewarp is not None:
            dt = 2 * np.tan(prewarp * dt / 2) / prewarp
        alpha = 0.5
        ima = np.eye(a.shape[0]) - alpha * dt * a
        ad = sla.solve(ima, np.eye(a.shape[0]) + (1.0 - alpha) * dt * a)
        bd = sla.solve(ima, dt * b)
        cd = sla.solve(ima.transpose(), c.transpose()).transpose()
        return SS(ad, bd, cd, d + alpha * np.dot(c, bd))
    raise ValueError(f"sample_system: method must be one of {SAMPLING_METHODS}, got {method!r}")


def balanced_reduction(sys: SS, order: int, method: str) -> SS:
    """``control.balanced_reduction(sys, order, method)``: SLICOT's balanced reduction to ``order`` states.

    Parameters
    ----------
    sys : SS
        Continuous-time system.
    order : int
        States to keep (SLICOT may keep fewer when fewer are minimal).
    method : {'truncate', 'matchdc'}
        Balanced truncation (``ab09ad``; ``ab09md`` for an unstable system), or singular
        perturbation, which keeps the DC gain (``ab09nd``).

    Returns
    -------
    SS
    """
    from slycot import ab09ad, ab09md, ab09nd  # slycot loads its Fortran library: only when reducing

    a, b, c, d = _matrices(sys)
    n, m, p = a.shape[0], b.shape[1], c.shape[0]
    if method == "truncate":
        if np.any(np.linalg.eigvals(a).real >= 0.0):
            _, ar, br, cr, _, _ = ab09md("C", "B", "N", n, m, p, a, b, c, alpha=0.0, nr=order, tol=0.0)
        else:
            _, ar, br, cr, _ = ab09ad("C", "B", "N", n, m, p, a, b, c, nr=order, tol=0.0)
        return SS(*(np.array(x, dtype=float, ndmin=2) for x in (ar, br, cr, d)))
    if method == "matchdc":
        _, ar, br, cr, dr, _, _ = ab09nd("C", "B", "N", n, m, p, a, b, c, d, alpha=0.0, nr=order, tol1=0.0, tol2=0.0)
        return SS(*(np.array(x, dtype=float, ndmin=2) for x in (ar, br, cr, dr)))
    raise ValueError(f"balanced_reduction: method must be 'truncate' or 'matchdc', got {method!r}")
