"""Frequency-domain analysis of the loop: S, T, KS and the weighted W_S S (paper Figs. 3-5).

The loop is unity negative feedback ``u = K (r - y)``, ``y = G u`` with the
true (unregularised) 7-state plant ``G``; ``S = (I + G K)^-1``, ``T = I - S``
(= ``G K S``) and ``KS = K S`` (reference to force). Two loops are evaluated:

- **continuous**: ``G(jw)`` with a continuous controller ``K(jw)`` (the full
  synthesis result, or the reduced controller before sampling);
- **discrete**: the zero-order-hold sampled plant ``G_d(e^{jwT})`` with the
  discrete controller ``K_d(e^{jwT})``, for ``0 < w < pi / T``. This is the
  exact loop seen at the sampling instants (the same loop whose poles
  :func:`pygen.design.discretise.discrete_loop_poles` checks), ZOH delay included.

Slopes in dB per decade are least-squares fits of ``20 log10 |H(jw)|`` against
``log10 w`` over a stated frequency band.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from pygen.core.config import WeightSpec
from pygen.core.errors import DesignError
from pygen.core.linearise import LinearPlant
from pygen.design.weights import weight_factors
from pygen.core.ss import SS, ss_freqresp

__all__ = [
    "LoopResponse",
    "frequency_grid",
    "discrete_freqresp",
    "zoh_plant",
    "loop_response",
    "weight_diagonal",
    "singular_values",
    "db",
    "slope_db_per_decade",
    "weighted_peak",
]


@dataclass(frozen=True)
class LoopResponse:
    """Closed-loop frequency responses on the grid ``w`` (rad/s), each ``(len(w), 3, 3)``."""

    label: str
    w: np.ndarray
    S: np.ndarray
    T: np.ndarray
    KS: np.ndarray
    dt: float | None  # None: continuous loop


def frequency_grid(w_min: float, w_max: float, n: int, dt: float | None = None) -> np.ndarray:
    """Log-spaced grid; for a sampled loop it stops just below the Nyquist frequency ``pi/dt``."""
    if not 0 < w_min < w_max or n < 2:
        raise DesignError(f"frequency grid: need 0 < w_min < w_max and n >= 2, got {w_min}, {w_max}, {n}")
    if dt is not None:
        w_max = min(w_max, 0.999 * math.pi / dt)
        if w_max <= w_min:
            raise DesignError(f"frequency grid: Nyquist frequency {math.pi / dt:.4g} rad/s is below {w_min:g}")
    return np.logspace(math.log10(w_min), math.log10(w_max), n)


def discrete_freqresp(sys: SS, w: np.ndarray, dt: float) -> np.ndarray:
    """Frequency response of a discrete system at ``z = exp(j w dt)``, shape (len(w), ny, nu)."""
    n = sys.nstates
    eye = np.eye(n)
    out = np.empty((len(w), sys.C.shape[0], sys.B.shape[1]), dtype=complex)
    for k, wk in enumerate(w):
        z = np.exp(1j * wk * dt)
        out[k] = sys.C @ np.linalg.solve(z * eye - sys.A, sys.B) + sys.D
    return out


def zoh_plant(plant: LinearPlant, dt: float) -> SS:
    """Zero-order-hold equivalent of the plant (matrix exponential of the augmented system)."""
    n, m = plant.B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = plant.A
    M[:n, n:] = plant.B
    E = sla.expm(M * dt)
    return SS(E[:n, :n], E[:n, n:], plant.C, plant.D)


def loop_response(plant: LinearPlant, K: SS, w: np.ndarray, dt: float | None = None, label: str = "") -> LoopResponse:
    """S, T and KS of the unity-feedback loop; ``dt`` given: ``K`` is discrete (see module doc).

    Examples
    --------
    >>> from pygen.core.config import config_from_dict
    >>> from pygen.design.pipeline import run_design
    >>> d = run_design(config_from_dict({}))
    >>> r = loop_response(d.plant, d.synthesis.controller, np.array([1e-3, 1.0]))
    >>> r.S.shape
    (2, 3, 3)
    """
    if dt is None:
        G = ss_freqresp(SS(plant.A, plant.B, plant.C, plant.D), w)
        Kf = ss_freqresp(K, w)
    else:
        if np.any(w >= math.pi / dt):
            raise DesignError(f"discrete loop: frequencies must stay below Nyquist {math.pi / dt:.4g} rad/s")
        G = discrete_freqresp(zoh_plant(plant, dt), w, dt)
        Kf = discrete_freqresp(K, w, dt)
    eye = np.eye(G.shape[1])
    S = np.linalg.inv(eye[None] + G @ Kf)
    T = eye[None] - S
    KS = Kf @ S
    return LoopResponse(label=label, w=np.asarray(w, float), S=S, T=T, KS=KS, dt=dt)


def weight_diagonal(spec: WeightSpec, name: str, w: np.ndarray, max_pole: float | None = None) -> np.ndarray:
    """Per-axis response of weight ``name`` ("S", "C" or "T"), shape (len(w), 3).

    ``max_pole`` applies the same cap as :func:`pygen.design.weights.build_weights`
    (poles faster than it moved to it); ``None`` gives the paper's weights.
    """
    s = 1j * np.asarray(w, float)
    out = np.ones((len(w), 3), dtype=complex)
    for i, factors in enumerate(weight_factors(spec)[name]):
        for f in factors:
            c = f.c
            if max_pole is not None and -f.pole > max_pole:
                c = f.d / max_pole
            out[:, i] *= (f.a * s + f.b) / (c * s + f.d)
    return out


def singular_values(H: np.ndarray) -> np.ndarray:
    """Singular values per frequency, descending, shape (len(w), min(ny, nu))."""
    return np.linalg.svd(H, compute_uv=False)


def db(x: np.ndarray) -> np.ndarray:
    """``20 log10 |x|``."""
    return 20.0 * np.log10(np.abs(x))


def slope_db_per_decade(w: np.ndarray, mag: np.ndarray, w_lo: float, w_hi: float) -> float:
    """Least-squares slope of ``20 log10 mag`` versus ``log10 w`` over ``[w_lo, w_hi]`` (dB/dec)."""
    sel = (w >= w_lo) & (w <= w_hi)
    if sel.sum() < 2:
        raise DesignError(f"slope: fewer than two frequencies in [{w_lo:g}, {w_hi:g}] rad/s")
    x = np.log10(w[sel])
    y = db(mag[sel])
    return float(np.polyfit(x, y, 1)[0])


def weighted_peak(resp: LoopResponse, spec: WeightSpec, max_pole: float | None) -> tuple[np.ndarray, np.ndarray]:
    """``(sigma_max(W_S S), sigma_max([W_S S; W_C KS; W_T T]))`` per frequency.

    With ``max_pole`` equal to the synthesis cap, the second curve's peak is the
    closed-loop H-infinity norm that SB10AD bounded by gamma (for ``w = r``).
    """
    ws = weight_diagonal(spec, "S", resp.w, max_pole)
    wc = weight_diagonal(spec, "C", resp.w, max_pole)
    wt = weight_diagonal(spec, "T", resp.w, max_pole)
    WsS = ws[:, :, None] * resp.S
    stacked = np.concatenate([WsS, wc[:, :, None] * resp.KS, wt[:, :, None] * resp.T], axis=1)
    return singular_values(WsS)[:, 0], singular_values(stacked)[:, 0]
