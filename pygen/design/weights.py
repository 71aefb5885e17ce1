"""Mixed-sensitivity weighting functions W_S, W_C, W_T as state-space blocks.

Each weight is diagonal (one SISO filter per axis), built from first-order
factors ``(a s + b) / (c s + d)`` so the realisation is explicit and minimal.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pygen.core.config import WeightSpec
from pygen.core.ss import SS, ss_blockdiag, ss_series

__all__ = ["WeightSet", "FirstOrder", "build_weights", "weight_factors"]


@dataclass(frozen=True)
class FirstOrder:
    """``(a s + b) / (c s + d)``."""

    a: float
    b: float
    c: float
    d: float

    @property
    def pole(self) -> float:
        """The pole ``-d / c`` [rad/s]."""
        return -self.d / self.c

    def ss(self) -> SS:
        """The realisation ``x' = -(d/c) x + u``, ``y = (b - a d / c) / c x + (a / c) u``.

        Returns
        -------
        SS
        """
        return SS(
            np.array([[-self.d / self.c]]),
            np.array([[1.0]]),
            np.array([[(self.b - self.a * self.d / self.c) / self.c]]),
            np.array([[self.a / self.c]]),
        )

    def __call__(self, s: complex) -> complex:
        return (self.a * s + self.b) / (self.c * s + self.d)


@dataclass(frozen=True)
class WeightSet:
    """The three weights as block-diagonal state-space systems over the axes.

    Attributes
    ----------
    S, C, T : SS
        W_S (sensitivity), W_C (control effort), W_T (complementary sensitivity).
    pole_caps : tuple of str
        One line per factor whose pole was moved down to the cap.
    """

    S: SS
    C: SS
    T: SS
    pole_caps: tuple[str, ...]  # one line per factor whose pole was moved


def weight_factors(spec: WeightSpec) -> dict[str, list[list[FirstOrder]]]:
    """The uncapped first-order factors of each weight, per axis (eqs. 14-16).

    Parameters
    ----------
    spec : WeightSpec

    Returns
    -------
    dict
        ``"S"``, ``"C"``, ``"T"`` -> per axis, the list of :class:`FirstOrder` factors.
    """
    ns, nt = spec.order_s, spec.order_t
    ms, es = spec.M_s ** (1 / ns), spec.eps_s ** (1 / ns)
    mt, et = spec.M_t ** (1 / nt), spec.eps_t ** (1 / nt)
    return {
        "S": [[FirstOrder(1 / ms, w, 1.0, w * es)] * ns for w in spec.w_bs],
        "C": [[FirstOrder(1.0, w / spec.M_c, spec.eps_c, w)] for w in spec.w_bc],
        "T": [[FirstOrder(1.0, w / mt, et, w)] * nt for w in spec.w_bt],
    }


def _capped(f: FirstOrder, cap: float) -> FirstOrder:
    """Move a pole faster than ``cap`` rad/s to ``cap``, keeping the low-frequency shape."""
    if -f.pole <= cap:
        return f
    return FirstOrder(f.a, f.b, f.d / cap, f.d)


def build_weights(spec: WeightSpec, max_pole: float | None = None, axes: tuple[int, ...] = (0, 1, 2)) -> WeightSet:
    """State-space W_S, W_C, W_T for ``axes``; poles above ``max_pole`` rad/s are capped.

    Parameters
    ----------
    spec : WeightSpec
    max_pole : float, optional
        Highest pole kept [rad/s]; None: no cap.
    axes : tuple of int
        The axes (0, 1, 2 = x, y, z) the weights cover.

    Returns
    -------
    WeightSet
    """
    caps: list[str] = []
    blocks: dict[str, SS] = {}
    for name, per_axis_factors in weight_factors(spec).items():
        per_axis = []
        for axis in axes:
            factors = per_axis_factors[axis]
            label = "xyz"[axis]
            chain = None
            for f in factors:
                g = _capped(f, max_pole) if max_pole else f
                if g is not f:
                    caps.append(f"W_{name}{label}: pole {-f.pole:.4g} -> {-g.pole:.4g} rad/s")
                chain = g.ss() if chain is None else ss_series(chain, g.ss())
            per_axis.append(chain)
        blocks[name] = ss_blockdiag(per_axis)
    return WeightSet(S=blocks["S"], C=blocks["C"], T=blocks["T"], pole_caps=tuple(dict.fromkeys(caps)))
