"""Generalised plant for the S / KS / T problem (paper Fig. 1) and gamma iteration.

``z = [W_S e; W_C u; W_T y]``, ``w = r`` (plus an input force disturbance in the
``disturbance`` formulation), measurement ``e = r - y``, control ``u`` (force
deviation from trim). SLICOT SB10AD computes the central controller for one
gamma; the bisection over gamma is done here so its tolerance is ours.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import slycot
from slycot.exceptions import SlycotError

from pygen.core.config import SynthesisSpec
from pygen.core.errors import DesignError
from pygen.core.linearise import LinearPlant
from pygen.design.weights import WeightSet
from pygen.core.ss import SS

__all__ = [
    "GeneralisedPlant",
    "SynthesisResult",
    "generalised_plant",
    "synthesise",
    "central_controller",
    "check_gamma_max",
    "closed_loop_hinf_norm",
]


@dataclass(frozen=True)
class GeneralisedPlant:
    """``P = [A | B1 B2; C1 | D11 D12; C2 | D21 D22]`` with explicit partition sizes."""

    sys: SS
    n_w: int
    n_u: int
    n_z: int
    n_y: int
    regularisation: str


@dataclass(frozen=True)
class SynthesisResult:
    """The H-infinity controller and how the bisection reached it.

    Attributes
    ----------
    controller : SS
    gamma, gamma_lower : float
        The achieved gamma and the highest infeasible one tried.
    iterations : int
    rcond : tuple of float
        SB10AD's condition estimates: control/measurement transforms, X and Y Riccati.
    closed_loop_poles : ndarray
        Of the generalised loop, as SB10AD returns them.
    block_gammas : tuple of float
        Optimal gamma of each decoupled block (structure ``"decoupled"``).
    """

    controller: SS
    gamma: float
    gamma_lower: float
    iterations: int
    rcond: tuple[float, ...]  # SB10AD: control/measurement transforms, X and Y Riccati (SB10FD: same order)
    closed_loop_poles: np.ndarray  # of the generalised loop, as SB10AD returns it
    block_gammas: tuple[float, ...] = ()  # optimal gamma of each decoupled block (structure "decoupled")


def generalised_plant(plant: LinearPlant, weights: WeightSet, spec: SynthesisSpec,
                      disturbance_input: np.ndarray | None = None) -> GeneralisedPlant:
    """Assemble P from the plant and the weights.

    State order: plant, W_S, W_C, W_T. The plant's A is shifted by ``-shift I``
    when ``spec.regularisation == "shift"`` (the only place the shift enters).
    ``disturbance_input`` is where the ``disturbance`` formulation's force
    disturbance enters the plant's states (default: with the control, ``plant.B``);
    for a plant with the inner loop in series it is the point mass's own force
    input (``pygen.design.inner_loop.point_mass_input``), behind the attitude loop.

    Parameters
    ----------
    plant : LinearPlant
    weights : WeightSet
    spec : SynthesisSpec
    disturbance_input : ndarray, optional
        Input matrix of the force disturbance (states x 3).

    Returns
    -------
    GeneralisedPlant
    """
    n_g = plant.A.shape[0]
    ny = plant.C.shape[0]
    nu = plant.B.shape[1]
    shift = spec.shift if spec.regularisation == "shift" else 0.0
    Ag = plant.A - shift * np.eye(n_g)
    Bg, Cg = plant.B, plant.C
    WS, WC, WT = weights.S, weights.C, weights.T
    ns, nc, nt = WS.nstates, WC.nstates, WT.nstates
    n = n_g + ns + nc + nt
    n_r = ny
    n_d = nu if spec.formulation == "disturbance" else 0
    n_w = n_r + n_d
    i_s, i_c, i_t = n_g, n_g + ns, n_g + ns + nc

    A = np.zeros((n, n))
    B1 = np.zeros((n, n_w))
    B2 = np.zeros((n, nu))
    A[:n_g, :n_g] = Ag
    B2[:n_g] = Bg
    if n_d:
        B1[:n_g, n_r:] = spec.disturbance_gain * (Bg if disturbance_input is None else disturbance_input)
    # W_S driven by e = r - y
    A[i_s:i_c, i_s:i_c] = WS.A
    A[i_s:i_c, :n_g] = -WS.B @ Cg
    B1[i_s:i_c, :n_r] = WS.B
    # W_C driven by u
    A[i_c:i_t, i_c:i_t] = WC.A
    B2[i_c:i_t] = WC.B
    # W_T driven by y
    A[i_t:, i_t:] = WT.A
    A[i_t:, :n_g] = WT.B @ Cg

    nz = 3 * ny
    C1 = np.zeros((nz, n))
    D11 = np.zeros((nz, n_w))
    D12 = np.zeros((nz, nu))
    C1[:ny, i_s:i_c] = WS.C
    C1[:ny, :n_g] = -WS.D @ Cg
    D11[:ny, :n_r] = WS.D
    C1[ny : 2 * ny, i_c:i_t] = WC.C
    D12[ny : 2 * ny] = WC.D
    C1[2 * ny :, i_t:] = WT.C
    C1[2 * ny :, :n_g] = WT.D @ Cg

    C2 = np.zeros((ny, n))
    C2[:, :n_g] = -Cg
    D21 = np.zeros((ny, n_w))
    D21[:, :n_r] = np.eye(ny)
    D22 = np.zeros((ny, nu))

    sys = SS(
        A=A,
        B=np.hstack([B1, B2]),
        C=np.vstack([C1, C2]),
        D=np.block([[D11, D12], [D21, D22]]),
    )
    reg = f"plant A - {shift:g} I in P" if shift else "none"
    return GeneralisedPlant(sys=sys, n_w=n_w, n_u=nu, n_z=nz, n_y=ny, regularisation=reg)


def _balanced(P: GeneralisedPlant) -> SS:
    """Diagonal state scaling of P (SLICOT TB01ID); leaves every transfer function unchanged."""
    s = P.sys
    n, m, p = s.nstates, s.B.shape[1], s.C.shape[0]
    _, A, B, C, _ = slycot.tb01id(n, m, p, 10.0, s.A.copy(), s.B.copy(), s.C.copy(), job="A")
    return SS(A, B, C, s.D)


# Frequencies at which every accepted controller's closed loop is checked.
_CHECK_GRID = np.logspace(-6, 6, 400)


def _freqresp(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, w: np.ndarray) -> np.ndarray:
    """C (jw I - A)^-1 B + D for every w at once, shape (len(w), ny, nu)."""
    n = A.shape[0]
    M = 1j * np.asarray(w)[:, None, None] * np.eye(n) - A
    return C @ np.linalg.solve(M, np.broadcast_to(B, (len(w),) + B.shape)) + D


def _peak_gain(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, w: np.ndarray) -> float:
    """H-infinity norm of a stable system: the larger of SLICOT AB13DD's value
    (Hamiltonian bisection, exact to 1e-10) and a sweep over the grid ``w``;
    a sweep alone misses sharp or flat peaks near the optimal gamma."""
    n = A.shape[0]
    eye = np.eye(n)
    sweep = float(np.linalg.svd(_freqresp(A, B, C, D, w), compute_uv=False)[:, 0].max())
    try:
        exact, _ = slycot.ab13dd("C", "I", "S", "D", n, B.shape[1], C.shape[0], A, eye, B, C, D, 1e-10)
    except (SlycotError, ValueError, ArithmeticError):
        return sweep
    return max(sweep, float(exact))


def _try_gamma(P: GeneralisedPlant, sys: SS, gamma: float):
    """Central controller at one gamma; None unless the loop is stable *and* its norm is below gamma.

    SB10AD (modified Glover-Doyle formulas) is tried first and SB10FD (the
    classical ones) when it refuses: on single-axis problems with a disturbance
    channel SB10AD reports "not admissible" for every gamma below 100 although
    SB10FD's controllers meet far smaller bounds. Whatever routine answered,
    the closed loop is formed here and checked on a frequency grid, because on
    badly scaled plants both can return controllers that violate the bound.
    """
    n, m, p = sys.nstates, sys.B.shape[1], sys.C.shape[0]
    try:
        out = slycot.sb10ad(n, m, p, P.n_u, P.n_y, gamma, sys.A, sys.B, sys.C, sys.D, job=4)
        K, rcond = SS(*out[1:5]), out[9]
    except (SlycotError, ValueError, ArithmeticError):
        try:
            out = slycot.sb10fd(n, m, p, P.n_u, P.n_y, gamma, sys.A, sys.B, sys.C, sys.D)
        except (SlycotError, ValueError, ArithmeticError):
            return None
        K, rcond = SS(*out[:4]), out[4]
    Ac, Bc, Cc, Dc = _lower_lft(P, sys, K)
    poles = np.linalg.eigvals(Ac)
    if not np.all(poles.real < 0):
        return None
    if _peak_gain(Ac, Bc, Cc, Dc, _CHECK_GRID) > gamma * (1 + 1e-6):
        return None
    return K, rcond, poles


def _lower_lft(P: GeneralisedPlant, s: SS, K: SS) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State-space of F_l(P, K) for the realisation ``s`` of P (D22 = 0)."""
    nw, nz = P.n_w, P.n_z
    B1, B2 = s.B[:, :nw], s.B[:, nw:]
    C1, C2 = s.C[:nz], s.C[nz:]
    D11, D12 = s.D[:nz, :nw], s.D[:nz, nw:]
    D21 = s.D[nz:, :nw]
    # u = Ck xk + Dk (C2 x + D21 w)
    A = np.block([[s.A + B2 @ K.D @ C2, B2 @ K.C], [K.B @ C2, K.A]])
    B = np.vstack([B1 + B2 @ K.D @ D21, K.B @ D21])
    C = np.hstack([C1 + D12 @ K.D @ C2, D12 @ K.C])
    D = D11 + D12 @ K.D @ D21
    return A, B, C, D


def synthesise(P: GeneralisedPlant, spec: SynthesisSpec) -> SynthesisResult:
    """Bisect gamma until ``(hi - lo) / hi <= spec.gamma_rtol``; return the controller at hi.

    Parameters
    ----------
    P : GeneralisedPlant
    spec : SynthesisSpec

    Returns
    -------
    SynthesisResult

    Raises
    ------
    DesignError
        When no gamma up to ``spec.gamma_max`` is feasible.
    """
    sys = _balanced(P)
    iterations = 0
    hi = 1.0
    best = _try_gamma(P, sys, hi)
    iterations += 1
    while best is None:
        hi *= 10.0
        if hi > spec.gamma_max:
            raise DesignError(
                f"no stabilising H-infinity controller for gamma <= {spec.gamma_max:g}; "
                "try synthesis.regularisation = 'shift' with a larger synthesis.shift, "
                "or a lower synthesis.max_weight_pole"
            )
        best = _try_gamma(P, sys, hi)
        iterations += 1
    lo = hi / 10.0
    while (trial := _try_gamma(P, sys, lo)) is not None:
        hi, best = lo, trial
        lo /= 10.0
        iterations += 1
        if lo < 1e-12:
            break
    iterations += 1
    while (hi - lo) / hi > spec.gamma_rtol:
        mid = 0.5 * (lo + hi)
        trial = _try_gamma(P, sys, mid)
        iterations += 1
        if trial is None:
            lo = mid
        else:
            hi, best = mid, trial
    check_gamma_max(hi, spec)
    K, rcond, poles = best
    return SynthesisResult(
        controller=K,
        gamma=hi,
        gamma_lower=lo,
        iterations=iterations,
        rcond=tuple(float(v) for v in rcond),
        closed_loop_poles=poles,
    )


def check_gamma_max(gamma: float, spec: SynthesisSpec) -> None:
    """Raise :class:`DesignError` when the achieved ``gamma`` is above ``spec.gamma_max``.

    The bisection starts at gamma = 1, so a ``gamma_max`` below the optimum
    is only known to be infeasible once the optimum is found.

    Parameters
    ----------
    gamma : float
    spec : SynthesisSpec
    """
    if gamma > spec.gamma_max:
        raise DesignError(
            f"synthesis.gamma_max: infeasible: the best achievable gamma is {gamma:.6g} (to rtol "
            f"{spec.gamma_rtol:g}), above gamma_max = {spec.gamma_max:g}; raise gamma_max or relax the weights"
        )


def central_controller(P: GeneralisedPlant, gamma: float) -> SynthesisResult:
    """The central controller of ``P`` at a given (feasible) ``gamma``.

    Parameters
    ----------
    P : GeneralisedPlant
    gamma : float

    Returns
    -------
    SynthesisResult
    """
    trial = _try_gamma(P, _balanced(P), gamma)
    if trial is None:
        raise DesignError(f"no admissible controller at gamma = {gamma:.6g} for this block")
    K, rcond, poles = trial
    return SynthesisResult(
        controller=K, gamma=gamma, gamma_lower=gamma, iterations=1,
        rcond=tuple(float(v) for v in rcond), closed_loop_poles=poles,
    )


def closed_loop_hinf_norm(P: GeneralisedPlant, K: SS, w: np.ndarray) -> float:
    """Peak over ``w`` of the largest singular value of the lower LFT F_l(P, K).

    An independent check of SB10AD's gamma, computed by frequency sweep.

    Parameters
    ----------
    P : GeneralisedPlant
    K : SS
    w : ndarray
        Frequency grid [rad/s].

    Returns
    -------
    float
    """
    return _peak_gain(*_lower_lft(P, P.sys, K), w)
