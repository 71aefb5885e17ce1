"""State-space realisations of the discrete controller and their step programs.

A realisation fixes the coordinates and the update formula:

``dense``  x+ = A x + B e                (the form a user would hand-write)
``delta``  x+ = x + ((A - I) x + B e)    (A - I formed in float64: keeps poles near z = 1)
``modal``  like ``delta`` in real block-diagonal (modal) coordinates: fewer terms

The output is ``u = (C x + D e) + trim`` in every form. A realisation's
:func:`step_sums` are plain data: for each output and state, the ordered list
of (coefficient, variable) terms. The C templates and the numpy float32
reference both execute exactly that list left to right, which is what makes
them bit-identical (:class:`pygen.codegen.program.StepProgram` adds the
safety sums to them).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pygen.core.errors import DesignError
from pygen.core.graph import connected_components

__all__ = [
    "REALISATIONS",
    "Realisation",
    "Term",
    "Assignment",
    "realise",
    "step_sums",
]

REALISATIONS = ("modal", "delta", "dense")


@dataclass(frozen=True)
class Realisation:
    """Controller matrices in the chosen coordinates (float64).

    ``F`` is the state matrix as used by the update: ``A`` for ``dense``,
    ``A - I`` for ``delta`` and ``modal``. ``T`` maps these coordinates to the
    input realisation's: ``x_input = T x``.
    """

    kind: str
    F: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    trim: np.ndarray
    T: np.ndarray

    @property
    def incremental(self) -> bool:
        """True for the increment forms (``delta``, ``modal``): ``x+ = x + (F x + B e)``."""
        return self.kind != "dense"

    @property
    def A(self) -> np.ndarray:
        """The state-transition matrix x+ = A x + B e in these coordinates."""
        return self.F + np.eye(len(self.F)) if self.incremental else self.F


@dataclass(frozen=True)
class Term:
    """One product ``table[row][col] * var[col]`` of a sum in the step."""

    table: str  # "F", "B", "C" or "D": which matrix the coefficient comes from
    row: int
    col: int
    var: str  # "x" or "e"


@dataclass(frozen=True)
class Assignment:
    """``target[index] = sum of terms``, evaluated left to right."""

    target: str  # "u" or "x"
    index: int
    terms: tuple[Term, ...]


def _modal_transform(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, dict[tuple[int, int], float]]:
    """Real T with T^-1 A T block diagonal (1x1 real, 2x2 [[a, b], [-b, a]] blocks).

    The scale of each real mode, and the scale and rotation of each complex
    pair (matrices ``[[p, -q], [q, p]]`` commute with its block), are free. They
    are spent on the input couplings ``T^-1 B``: a real mode's largest entry
    becomes exactly +-1, a pair's largest column becomes exactly ``[1, 0]``. So
    one multiplication per real mode and a whole term plus a multiplication per
    pair drop out of the step, and ``x * 1.0f`` is exact, so the float32 step
    changes only in which products it forms. Returns T and those exact entries.
    """
    lam, V = np.linalg.eig(A)
    order = np.lexsort((np.abs(lam.imag), -np.abs(lam)))
    lam, V = lam[order], V[:, order]
    cols = []
    widths = []
    i = 0
    n = len(lam)
    while i < n:
        if abs(lam[i].imag) > 1e-12 * max(1.0, abs(lam[i])):
            k = i + 1 if i + 1 < n and abs(lam[i + 1] - np.conj(lam[i])) < 1e-9 * abs(lam[i]) else None
            if k is None:
                raise DesignError("modal realisation: unpaired complex eigenvalue; use realisation 'delta'")
            v = V[:, i] if lam[i].imag > 0 else V[:, k]
            cols += [v.real, v.imag]
            widths.append(2)
            i += 2
        else:
            cols.append(V[:, i].real)
            widths.append(1)
            i += 1
    T = np.column_stack(cols)
    cond = np.linalg.cond(T)
    if cond > 1e8:
        raise DesignError(
            f"modal realisation: eigenvectors nearly dependent (cond {cond:.3g}); use realisation 'delta'"
        )
    Bm = np.linalg.solve(T, B)
    exact: dict[tuple[int, int], float] = {}
    j = 0
    for width in widths:
        rows = Bm[j : j + width]
        k = int(np.argmax(np.linalg.norm(rows, axis=0)))
        if width == 1 and rows[0, k] != 0.0:
            T[:, j] *= abs(rows[0, k])
            exact[(j, k)] = float(np.sign(rows[0, k]))
        elif width == 2 and np.any(rows[:, k] != 0.0):
            p, q = rows[:, k]
            T[:, j : j + 2] = T[:, j : j + 2] @ np.array([[p, -q], [q, p]])
            exact[(j, k)], exact[(j + 1, k)] = 1.0, 0.0
        j += width
    return T, exact


def _state_groups(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> list[list[int]]:
    """States that A, B and C connect (through shared inputs or outputs): the
    controller's decoupled parts, each a modal transform of its own."""
    edges = [(i, j) for i, j in zip(*np.nonzero(A))]
    for members in [np.nonzero(col)[0] for col in B.T] + [np.nonzero(row)[0] for row in C]:
        edges += [(members[0], m) for m in members[1:]]
    return connected_components(A.shape[0], edges)


def _structured_modal_transform(A: np.ndarray, B: np.ndarray, C: np.ndarray):
    """:func:`_modal_transform` per decoupled group, so structural zeros stay exact zeros."""
    n = A.shape[0]
    T = np.zeros((n, n))
    Ti = np.zeros((n, n))
    exact: dict[tuple[int, int], float] = {}
    offset = 0
    for group in _state_groups(A, B, C):
        g = np.array(group)
        Tg, exact_g = _modal_transform(A[np.ix_(g, g)], B[g, :], C[:, g])
        cols = np.arange(offset, offset + len(g))
        T[np.ix_(g, cols)] = Tg
        Ti[np.ix_(cols, g)] = np.linalg.inv(Tg)
        exact.update({(i + offset, k): v for (i, k), v in exact_g.items()})
        offset += len(g)
    return T, Ti, exact


def realise(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, trim: np.ndarray, kind: str) -> Realisation:
    """Build the ``kind`` realisation of the discrete controller (A, B, C, D).

    Parameters
    ----------
    A, B, C, D : ndarray
        The discrete controller in its given coordinates.
    trim : ndarray
        Output trim, carried along unchanged.
    kind : str
        One of :data:`REALISATIONS`.

    Returns
    -------
    Realisation

    Raises
    ------
    DesignError
        For an unknown ``kind``, or a modal transform that is ill-conditioned
        (then ``delta`` is the choice to make).
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (A, B, C, D))
    n = A.shape[0]
    eye = np.eye(n)
    if kind == "dense":
        return Realisation(kind, A.copy(), B.copy(), C.copy(), D.copy(), np.asarray(trim, float), eye)
    if kind == "delta":
        return Realisation(kind, A - eye, B.copy(), C.copy(), D.copy(), np.asarray(trim, float), eye)
    if kind == "modal":
        T, Ti, exact = _structured_modal_transform(A, B, C)
        Am = Ti @ A @ T
        # exact block structure: zero everything outside the 1x1 / 2x2 blocks
        mask = np.zeros_like(Am, dtype=bool)
        j = 0
        while j < n:
            width = 2 if j + 1 < n and abs(Am[j, j + 1]) > 1e-12 * max(1.0, abs(Am[j, j])) else 1
            mask[j : j + width, j : j + width] = True
            j += width
        Fm = np.where(mask, Am - eye, 0.0)
        # (A - I) in modal coordinates computed from the float64 product, then
        # the diagonal recomputed as (lambda - 1) directly to avoid cancellation
        lam = np.linalg.eigvals(A)
        for j in range(n):
            if mask[j].sum() == 1:
                nearest = lam[np.argmin(np.abs(lam - Am[j, j]))]
                Fm[j, j] = (nearest.real - 1.0) if abs(nearest.imag) < 1e-12 else Fm[j, j]
        Bm = Ti @ B
        for (i, k), value in exact.items():  # equal in exact arithmetic; make them exact
            if abs(Bm[i, k] - value) > 1e-9:
                raise DesignError("modal realisation: mode normalisation failed; use realisation 'delta'")
            Bm[i, k] = value
        return Realisation(kind, Fm, Bm, C @ T, D.copy(), np.asarray(trim, float), T)
    raise DesignError(f"unknown realisation {kind!r}; choose one of {', '.join(REALISATIONS)}")


def step_sums(r: Realisation, keep_zeros: bool = False) -> tuple[tuple[Assignment, ...], tuple[Assignment, ...]]:
    """The ordered sums of one step: ``(outputs, states)``.

    Parameters
    ----------
    r : Realisation
        The coordinates and tables the sums read.
    keep_zeros : bool
        Keep zero coefficients (table-loop code multiplies every entry);
        otherwise they are dropped.

    Returns
    -------
    outputs : tuple of Assignment
        ``u[i] = C[i] x + D[i] e`` per output, from the old state.
    states : tuple of Assignment
        ``x[i] = F[i] x + B[i] e`` per state.
    """

    def terms(pairs):
        return tuple(
            Term(table, row, col, var)
            for table, row, col, var, value in pairs
            if keep_zeros or value != 0.0
        )

    n, ne = r.B.shape
    nu = r.C.shape[0]

    def rows(target: str, on_x: str, on_e: str, count: int) -> tuple[Assignment, ...]:
        """``target[i] = on_x[i] x + on_e[i] e`` for ``i < count``."""
        mx, me = getattr(r, on_x), getattr(r, on_e)
        return tuple(
            Assignment(target, i, terms([(on_x, i, j, "x", mx[i, j]) for j in range(n)]
                                        + [(on_e, i, k, "e", me[i, k]) for k in range(ne)]))
            for i in range(count)
        )

    outputs = rows("u", "C", "D", nu)
    states = rows("x", "F", "B", n)
    return outputs, states
