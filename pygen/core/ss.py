"""The one state-space type of pygen, and its conversions at the python-control boundary.

Every stage passes :class:`SS` (plain numpy matrices, continuous time unless a stage says
otherwise) and samples and reduces it with :mod:`pygen.design.sampling`; python-control
objects appear only where a caller asks for one (the ``Design``'s views, the API), via
:func:`to_control` and :func:`from_control`, which import python-control when first used.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as sla

if TYPE_CHECKING:  # python-control is imported by to_control, when a caller crosses the boundary
    import control as ct

__all__ = ["SS", "ss_series", "ss_blockdiag", "ss_freqresp", "to_control", "from_control"]


@dataclass(frozen=True)
class SS:
    """A plain continuous state-space quadruple (kept free of python-control)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @property
    def nstates(self) -> int:
        """The number of states."""
        return self.A.shape[0]


def ss_series(first: SS, second: SS) -> SS:
    """``second * first`` (signal passes through ``first`` then ``second``).

    Parameters
    ----------
    first, second : SS

    Returns
    -------
    SS
        States of ``first`` then of ``second``.
    """
    n1, n2 = first.nstates, second.nstates
    A = np.block([[first.A, np.zeros((n1, n2))], [second.B @ first.C, second.A]])
    B = np.vstack([first.B, second.B @ first.D])
    C = np.hstack([second.D @ first.C, second.C])
    return SS(A, B, C, second.D @ first.D)


def ss_blockdiag(blocks: list[SS]) -> SS:
    """The block-diagonal (parallel, separate inputs and outputs) system of ``blocks``.

    Parameters
    ----------
    blocks : list of SS

    Returns
    -------
    SS
    """
    return SS(*(sla.block_diag(*[getattr(b, k) for b in blocks]) for k in "ABCD"))


def ss_freqresp(sys: SS, w: np.ndarray) -> np.ndarray:
    """Frequency response at every ``w`` at once.

    Parameters
    ----------
    sys : SS
    w : ndarray
        Frequencies [rad/s].

    Returns
    -------
    ndarray
        Complex, shape ``(len(w), ny, nu)``.
    """
    w = np.asarray(w, dtype=float)
    if sys.nstates == 0:
        return np.broadcast_to(sys.D.astype(complex), (len(w),) + sys.D.shape).copy()
    M = 1j * w[:, None, None] * np.eye(sys.nstates) - sys.A
    return sys.C @ np.linalg.solve(M, np.broadcast_to(sys.B, (len(w),) + sys.B.shape)) + sys.D


def to_control(sys: SS, dt: float | None = None) -> ct.StateSpace:
    """``sys`` as a python-control ``StateSpace`` (the boundary to that library).

    Parameters
    ----------
    sys : SS
    dt : float, optional
        Sample time of a discrete system; None: continuous time.

    Returns
    -------
    control.StateSpace
    """
    import control as ct  # about 1.5 s (scipy.signal, matplotlib): only for callers that want its type

    if dt is None:
        return ct.ss(sys.A, sys.B, sys.C, sys.D)
    return ct.ss(sys.A, sys.B, sys.C, sys.D, dt)


def from_control(sys: ct.StateSpace) -> SS:
    """A python-control ``StateSpace`` as :class:`SS` (float64 matrices).

    Parameters
    ----------
    sys : control.StateSpace

    Returns
    -------
    SS
    """
    return SS(*(np.asarray(getattr(sys, k), dtype=float) for k in "ABCD"))
