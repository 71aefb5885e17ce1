"""Flight-safety data for the generated step: limits, anti-windup, guards.

Everything here is computed once, in float64, in the realisation's
coordinates, and handed to the templates and the host references as plain
data. The step's behaviour (documented in ``docs/safety.md``):

1. **Input guard.** If any ``e[k]`` is NaN, infinite or ``|e[k]| > max_error``,
   the state is not updated and the last valid output is held
   (status ``INVALID_INPUT``). After ``fault_after`` bad samples in a row the
   status becomes ``FAULT``, the output is the hover trim (clamped to the
   limits) and the state is reset, so the next valid sample resumes from hover.
2. **Saturation** of each output to ``[u_min, u_max]`` (status ``SATURATED``).
3. **Anti-windup** by conditional integration: while any output saturates,
   the controller's integrator-like modes (eigenvalues within
   ``integrator_cutoff`` rad/s of s = 0, i.e. the W_S poles) are not advanced;
   the other modes run unchanged. In modal coordinates this freezes those
   states exactly; in other realisations the increment is projected off the
   slow modal subspace (``x+ = x+ - Q (x+ - x)``). Unsaturated, the design is
   untouched. An observer-form (Hanus) gain was tried first and rejected on
   measurement: it shifted the near-integrator states, which then took tens of
   seconds to recover (see ``docs/safety.md``).
4. **State bound.** A state outside ``x_bound`` (or non-finite) is reset to
   zero (status ``STATE_RESET``); the bound is ``state_bound_factor`` times the
   per-mode reach of the executed float32 matrices (:func:`reach`), which no
   input sequence with ``|e| <= max_error`` exceeds, whatever anti-windup
   freezes. Coordinates an unstable mode reaches (``allow_unstable``) get the
   largest bound for which no sum of the step can overflow float32.
5. **Bumpless transfer.** ``NAME_set_output(s, u0, e0)`` clamps ``u0`` to the
   limits and sets ``x = P (u0 - trim - D e0)`` with ``P`` the pseudo-inverse
   of ``C``, so the next output with error ``e0`` is ``u0``; a state beyond
   ``x_bound`` is refused.

Output limits are always finite: the user's, the vehicle's, or (none given)
:func:`derived_limits` from the coefficients. An unstable or marginal A
(spectral radius ``>= 1 - MARGINAL_TOLERANCE``) is refused unless
``allow_unstable``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pygen.core.config import LimitsSpec
from pygen.core.errors import DesignError
from pygen.codegen.realise import Assignment, Realisation, Term

__all__ = [
    "FLOAT32_MAX",
    "FLOAT32_TINY",
    "MARGINAL_TOLERANCE",
    "Reach",
    "Safety",
    "SafetyProgram",
    "derived_limits",
    "reach",
    "safety_for",
    "safety_program",
    "spectral_radius",
]


FLOAT32_MAX = float(np.finfo(np.float32).max)
FLOAT32_TINY = float(np.finfo(np.float32).tiny)  # smallest normal float32
# A discrete A whose spectral radius is at least 1 - MARGINAL_TOLERANCE counts as
# marginal: at 10 ms that is a pole slower than 1e-7 rad/s (a time constant of
# 116 days), far below the controller's slowest wanted mode (2.4e-4 rad/s).
MARGINAL_TOLERANCE = 1e-9
# No sum in the step may exceed this bound for any reachable state: float32
# overflows at 3.4e38, and the rounding of a few dozen terms needs no more room.
SUM_LIMIT = 1.0e36
_MODAL_COND_LIMIT = 1e10


@dataclass(frozen=True)
class Safety:
    """The safety data of one realisation, in its coordinates (float64).

    Attributes
    ----------
    u_min, u_max : ndarray
        Absolute output limits (trim included), always finite.
    u_safe : ndarray
        The output after a fault: the trim, clamped to the limits.
    saturation : bool
        The limits are the vehicle's or the user's (False: derived from the coefficients).
    anti_windup : str
        ``"conditional"`` or ``"none"``.
    Q : ndarray
        nx x nx projection onto the integrator-like modes (zeros without anti-windup).
    freeze : tuple of int
        States frozen exactly while saturated (when Q is a 0/1 diagonal, as in modal form).
    P : ndarray
        nx x nu pseudo-inverse of C (bumpless transfer).
    x_bound : ndarray
        Per-state bound; beyond it the step resets the state.
    max_error : float
        Largest accepted ``|e|``.
    fault_after : int
        Rejected inputs in a row before ``FAULT``.
    limits_source : str
        ``"user"``, ``"vehicle"`` or ``"reach"`` (derived from the coefficients).
    spectral_radius : float
        Of the executed float32 state matrix (or the float64 one, if larger).
    unstable : bool
        Spectral radius ``>= 1 - MARGINAL_TOLERANCE``, accepted with ``allow_unstable``.
    """

    u_min: np.ndarray  # absolute output limits (trim included), always finite
    u_max: np.ndarray
    u_safe: np.ndarray  # output after a fault: the trim, clamped to the limits
    saturation: bool  # the limits are the vehicle's or the user's (False: derived from the coefficients)
    anti_windup: str
    Q: np.ndarray  # nx x nx projection onto the integrator-like modes (zeros without anti-windup)
    freeze: tuple[int, ...]  # states frozen exactly (when Q is a 0/1 diagonal, as in modal form)
    P: np.ndarray  # nx x nu, pseudo-inverse of C
    x_bound: np.ndarray  # nx
    max_error: float
    fault_after: int
    limits_source: str = "user"  # "user", "vehicle" or "reach" (derived from the coefficients)
    spectral_radius: float = 0.0  # of the executed float32 state matrix (or the float64 one, if larger)
    unstable: bool = False  # spectral radius >= 1 - MARGINAL_TOLERANCE, accepted with allow_unstable


@dataclass(frozen=True)
class SafetyProgram:
    """Limits plus the ordered sums for the anti-windup correction and the bumpless set-output."""

    limits: Safety
    antiwindup: tuple[Assignment, ...]  # per state: terms Q[i][j] * dx[j] (empty when freezing exactly)
    feedthrough: tuple[Assignment, ...]  # per output: terms D[i][k] * e[k]
    set_state: tuple[Assignment, ...]  # per state: terms P[i][j] * d[j]


@dataclass(frozen=True)
class Reach:
    """What the step can reach with every ``|e[k]| <= max_error``, any anti-windup freezing.

    ``state`` is per realisation coordinate (``inf`` where an unstable or marginal
    mode contributes); ``output`` is the bound on ``|u - trim|`` per output.
    """

    state: np.ndarray
    output: np.ndarray
    spectral_radius: float
    per_mode: bool = True  # False: defective A, bound by doubling (valid without freezing only)


def _float32(m: np.ndarray) -> np.ndarray:
    """The float32 values the C stores, as float64 (so products below are exact enough)."""
    return np.asarray(m, dtype=np.float64).astype(np.float32).astype(np.float64)


def spectral_radius(A: np.ndarray) -> float:
    """Largest eigenvalue magnitude of ``A`` (float64).

    Parameters
    ----------
    A : ndarray
        Square.

    Returns
    -------
    float
    """
    return float(np.abs(np.linalg.eigvals(np.asarray(A, float))).max())


def reach(r: Realisation, max_error: float) -> Reach:
    """Bound of the state the executed (float32) step can reach with ``|e| <= max_error``.

    In the eigenbasis of the executed state matrix, ``x = V z``, each mode obeys
    ``z+ = lam z + b e`` while it runs and ``z+ = z`` while anti-windup freezes it
    (conditional integration stops whole modes). Either way ``|z|`` never exceeds
    ``M = max_error * sum|b| / (1 - |lam|)`` once it starts inside: a running step
    gives ``|lam| M + (1 - |lam|) M``. The bound is attained (for a real positive
    mode by a constant error, otherwise by the signs of the impulse response), so
    it is the tightest per-mode bound; ``|x_j| <= sum_i |V_ji| M_i``. A defective
    A (eigenvectors nearly dependent, e.g. a Jordan block of repeated poles) has
    no such basis; it gets :func:`_doubling_reach`, which holds without freezing.

    Parameters
    ----------
    r : Realisation
        Its tables are rounded to float32 first, as the C holds them.
    max_error : float
        The input guard's bound on every ``|e[k]|``.

    Returns
    -------
    Reach
    """
    e_max = float(np.float32(max_error))  # the C accepts |e| up to the float32 bound
    F, B = _float32(r.F), _float32(r.B)
    C, D = _float32(r.C), _float32(r.D)
    mu, V = np.linalg.eig(F)
    if r.incremental:
        lam = 1.0 + mu
        # 1 - |1 + mu| without cancellation when mu is tiny
        gap = -(2.0 * mu.real + np.abs(mu) ** 2) / (1.0 + np.abs(lam))
    else:
        lam = mu
        gap = 1.0 - np.abs(lam)
    radius = float(np.abs(lam).max())
    per_mode = bool(np.linalg.cond(V) <= _MODAL_COND_LIMIT)
    if per_mode:
        drive = np.abs(np.linalg.solve(V, B.astype(complex))).sum(axis=1) * e_max
        with np.errstate(divide="ignore", invalid="ignore"):
            modes = np.where(drive == 0.0, 0.0, np.where(gap > 0.0, drive / np.where(gap > 0.0, gap, 1.0), np.inf))
        absV = np.abs(V)
        state = np.array([sum(absV[j, i] * modes[i] for i in range(len(modes)) if absV[j, i] != 0.0 and modes[i] != 0.0)
                          for j in range(len(modes))], dtype=float)
    else:
        A = F + np.eye(len(F)) if r.incremental else F
        state = _doubling_reach(A, B, e_max) if radius < 1.0 else np.full(len(F), np.inf)
    with np.errstate(invalid="ignore"):
        output = np.array([sum(abs(C[i, j]) * state[j] for j in range(C.shape[1]) if C[i, j] != 0.0)
                           for i in range(C.shape[0])], dtype=float) + np.abs(D).sum(axis=1) * e_max
    return Reach(state=state, output=output, spectral_radius=radius, per_mode=per_mode)


def _doubling_reach(A: np.ndarray, B: np.ndarray, e_max: float) -> np.ndarray:
    """``sum_m |A^m B| 1 e_max`` bounded by doubling: ``S_2N <= S_N + |A^N| S_N``
    (elementwise), until ``q = ||A^N||_inf <= 1/2``; the tail adds ``q / (1 - q) max S_N``.
    Holds for a stable A without anti-windup freezing; ``inf`` if it does not converge."""
    S = np.abs(B).sum(axis=1) * e_max
    P = A.copy()
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(64):
            q = float(np.abs(P).sum(axis=1).max())
            if not np.isfinite(q):
                break
            if q <= 0.5:
                return S + q / (1.0 - q) * S.max()
            S = S + np.abs(P) @ S
            P = P @ P
    return np.full(len(A), np.inf)


def derived_limits(r: Realisation, rch: Reach, factor: float) -> tuple[np.ndarray, np.ndarray]:
    """Output bounds from the coefficients: ``trim -+ factor * reach`` (never met by a valid input).

    Parameters
    ----------
    r : Realisation
    rch : Reach
        From :func:`reach`.
    factor : float
        ``limits.state_bound_factor``.

    Returns
    -------
    u_min, u_max : ndarray

    Raises
    ------
    DesignError
        For an unstable or marginal controller (no finite reach), or bounds
        too close to the float32 range.
    """
    if not np.all(np.isfinite(rch.output)):
        raise DesignError(
            "controller: unstable or marginal and no u_min/u_max given, so its output has no bound to derive; "
            "give u_min and u_max"
        )
    trim = np.asarray(r.trim, float)
    half = np.maximum(factor * rch.output, 1e-3 * (1.0 + np.abs(trim)))
    u_min, u_max = trim - half, trim + half
    if not (np.all(np.abs(u_min) <= SUM_LIMIT) and np.all(np.abs(u_max) <= SUM_LIMIT)):
        raise DesignError(
            f"controller: with |e| <= the input range its output reaches {rch.output.max():.3g}, "
            "too close to the float32 range; scale the controller or give u_min/u_max"
        )
    return u_min, u_max


def _sum_bounds(r: Realisation, Q: np.ndarray, P: np.ndarray, xb: np.ndarray, e_max: float,
                u_abs: np.ndarray) -> np.ndarray:
    """Largest magnitude any sum of the step or the set-output can take with ``|x| <= xb``."""
    F, B, C, D = (_float32(m) for m in (r.F, r.B, r.C, r.D))
    Q32, P32, trim = _float32(Q), _float32(P), np.abs(_float32(r.trim))
    xb = np.asarray(xb, float)
    outputs = np.abs(C) @ xb + np.abs(D).sum(axis=1) * e_max + trim
    states = np.abs(F) @ xb + np.abs(B).sum(axis=1) * e_max + (xb if r.incremental else 0.0)
    dx = states + xb
    correction = np.abs(Q32) @ dx + states
    d = u_abs + trim + np.abs(D).sum(axis=1) * e_max
    set_state = np.abs(P32) @ d
    return np.concatenate([outputs, states, dx, correction, d, set_state])


def _state_bound(r: Realisation, rch: Reach, factor: float, Q: np.ndarray, P: np.ndarray, e_max: float,
                 u_abs: np.ndarray) -> np.ndarray:
    """``factor`` times the reach; coordinates an unstable mode reaches get the largest
    bound for which no sum of the step can overflow float32."""
    finite = np.isfinite(rch.state)
    base = np.where(finite, factor * rch.state, 0.0)
    base = np.where(base > 0.0, base, 0.0)
    fixed = _sum_bounds(r, Q, P, base, e_max, u_abs)
    if fixed.max() > SUM_LIMIT:
        raise DesignError(
            f"controller: coefficients too large for float32: with |e| <= {e_max:g} and the limits, "
            f"sums in the step reach {fixed.max():.3g} (float32 overflows at 3.4e38); scale the controller"
        )
    if finite.all():
        xb = base
    else:
        slope = _sum_bounds(r, Q, P, np.where(finite, base, 1.0), e_max, u_abs) - fixed
        room = np.where(slope > 0.0, (SUM_LIMIT - fixed) / np.where(slope > 0.0, slope, 1.0), np.inf)
        xb = np.where(finite, base, min(float(room.min()), SUM_LIMIT))
    # a coordinate nothing drives stays at zero; any non-zero value there is corruption,
    # but set_output may write it, so it gets the room the sums leave
    return np.where(xb > 0.0, xb, max(_free_room(r, Q, P, xb, e_max, u_abs), 0.0))


def _free_room(r: Realisation, Q: np.ndarray, P: np.ndarray, xb: np.ndarray, e_max: float,
               u_abs: np.ndarray) -> float:
    """The common bound the zero entries of ``xb`` can take before any sum passes ``SUM_LIMIT``."""
    fixed = _sum_bounds(r, Q, P, xb, e_max, u_abs)
    unit = _sum_bounds(r, Q, P, np.where(xb > 0.0, xb, 1.0), e_max, u_abs) - fixed
    room = np.where(unit > 0.0, (SUM_LIMIT - fixed) / np.where(unit > 0.0, unit, 1.0), np.inf)
    return float(min(room.min(), SUM_LIMIT))


def _integrator_projection(r: Realisation, dt: float, cutoff: float) -> np.ndarray:
    """Projection (realisation coordinates) onto the modes with |ln z| / dt < cutoff."""
    lam, V = np.linalg.eig(r.A)
    slow = np.abs(np.log(lam.astype(complex))) / dt < cutoff
    if not slow.any():
        return np.zeros_like(r.A)
    W = np.linalg.inv(V)
    Q = (V[:, slow] @ W[slow, :]).real
    Q[np.abs(Q) < 1e-12] = 0.0
    return Q


def safety_for(r: Realisation, lim: LimitsSpec, u_min: np.ndarray | None, u_max: np.ndarray | None, dt: float,
               *, source: str = "user", allow_unstable: bool = False, radius: float = 0.0) -> Safety:
    """Limits, anti-windup gain and state bound for realisation ``r``.

    Without ``u_min``/``u_max`` the output bounds are derived from the
    coefficients (:func:`derived_limits`) and there is no anti-windup: a valid
    input never reaches them.

    Parameters
    ----------
    r : Realisation
    lim : LimitsSpec
        Anti-windup, input guard, fault count and state-bound factor.
    u_min, u_max : ndarray or None
        Absolute output limits, or None for both.
    dt : float
        Sample time [s] (sets which modes count as integrators).
    source : str
        Where the limits come from (``"user"`` or ``"vehicle"``).
    allow_unstable : bool
        Accept a marginal or unstable controller.
    radius : float
        The float64 design's spectral radius; the larger of it and the
        executed float32 matrix's decides whether the controller is marginal
        or unstable.

    Returns
    -------
    Safety

    Raises
    ------
    DesignError
        An unstable or marginal controller without ``allow_unstable``, or
        anti-windup that cannot freeze the integrator-like modes exactly.
    """
    n = r.F.shape[0]
    rch = reach(r, lim.max_error)
    rho = max(float(radius), rch.spectral_radius)
    unstable = rho >= 1.0 - MARGINAL_TOLERANCE
    if unstable and not allow_unstable:
        raise DesignError(
            f"controller A is unstable or marginal: spectral radius {rho:.9g} >= 1 - {MARGINAL_TOLERANCE:g} "
            f"(float32 {r.kind} realisation included); pass --allow-unstable to emit it anyway"
        )
    factor = lim.state_bound_factor
    if u_min is None or u_max is None:
        u_min, u_max = derived_limits(r, rch, factor)
        source, saturation = "reach", False
    else:
        saturation = lim.saturation or source == "user"
    u_min, u_max = np.asarray(u_min, float), np.asarray(u_max, float)
    if not np.all(u_min < u_max):
        raise DesignError("limits: every lower force limit must be below the upper one")
    if not (np.all(r.trim >= u_min) and np.all(r.trim <= u_max)):
        raise DesignError("limits: the hover trim force lies outside the force limits")
    aw = lim.anti_windup if saturation else "none"
    Q = _integrator_projection(r, dt, lim.integrator_cutoff) if aw == "conditional" else np.zeros((n, n))
    if Q.any() and not rch.per_mode:
        raise DesignError(
            f"controller A ({r.kind} realisation): integrator-like modes with nearly dependent eigenvectors; "
            "conditional anti-windup cannot freeze them exactly; set limits.anti_windup = \"none\" or perturb the poles"
        )
    diag01 = np.all(Q == np.diag(np.diag(Q))) and np.all(np.isin(np.diag(Q), (0.0, 1.0)))
    freeze = tuple(int(i) for i in np.nonzero(np.diag(Q) == 1.0)[0]) if diag01 else ()
    P = np.linalg.pinv(r.C)
    u_abs = np.maximum(np.abs(_float32(u_min)), np.abs(_float32(u_max)))
    x_bound = _state_bound(r, rch, factor, Q, P, float(np.float32(lim.max_error)), u_abs)
    return Safety(
        u_min=u_min, u_max=u_max,
        u_safe=np.clip(r.trim, u_min, u_max), saturation=saturation,
        anti_windup=aw, Q=Q, freeze=freeze, P=P, x_bound=x_bound,
        max_error=lim.max_error, fault_after=lim.fault_after,
        limits_source=source, spectral_radius=rho, unstable=unstable,
    )


def safety_program(r: Realisation, s: Safety, keep_zeros: bool) -> SafetyProgram:
    """The ordered sums of the safety code, zero terms dropped unless ``keep_zeros``.

    Parameters
    ----------
    r : Realisation
    s : Safety
    keep_zeros : bool
        Keep zero coefficients (table-loop code multiplies every entry).

    Returns
    -------
    SafetyProgram
    """
    n, nu = s.P.shape
    ne = r.B.shape[1]

    def terms(table, mat, row, ncols, var):
        return tuple(
            Term(table, row, j, var) for j in range(ncols) if keep_zeros or mat[row, j] != 0.0
        )

    projecting = s.anti_windup != "none" and not s.freeze and s.Q.any()
    aw = tuple(Assignment("x", i, terms("Q", s.Q, i, n, "dx")) for i in range(n)) if projecting else ()
    feed = tuple(Assignment("d", i, terms("D", r.D, i, ne, "e")) for i in range(nu))
    setx = tuple(Assignment("x", i, terms("P", s.P, i, nu, "d")) for i in range(n))
    return SafetyProgram(limits=s, antiwindup=aw, feedthrough=feed, set_state=setx)
