"""The search space of ``pygen tune`` and the seeded candidates drawn from it.

A :class:`Candidate` is a point of the space: per axis group (x/y tied, since the plant is
symmetric, and z) the W_S, W_C and W_T corner frequencies, the three peaks ``M_s``, ``M_c``,
``M_t``, ``synthesis.disturbance_gain``, ``reduction.order`` and the shaper's budgets
(``[reference] max_swing_deg`` and ``max_swing_off_nominal_deg``). The continuous values live in
log space around the user's config; every value is rounded to :data:`SIGNIFICANT` digits when it
is drawn, so the design ``tuned.toml`` describes is exactly the one evaluated.

:func:`latin_hypercube` and :func:`around` draw fixed-size batches from
``numpy.random.default_rng((seed, round))``: the candidates depend on the seed and on the results
of earlier rounds only, never on how many workers evaluate them.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from pygen.core.config import DesignConfig

__all__ = ["Candidate", "PARAMETERS", "SIGNIFICANT", "start_candidate", "latin_hypercube", "around",
           "ORDER_STEPS", "frozen_parameters", "distance"]

#: Significant digits of every tuned value (what tuned.toml holds).
SIGNIFICANT = 4
#: ``(name, half-width of the first round in log10)``: factor 2 for the weights, 1.05 for the shaper budgets.
PARAMETERS: tuple[tuple[str, float], ...] = (
    ("w_bs_xy", 0.3), ("w_bs_z", 0.3), ("M_s", 0.3),
    ("w_bc_xy", 0.3), ("w_bc_z", 0.3), ("M_c", 0.3),
    ("w_bt_xy", 0.3), ("w_bt_z", 0.3), ("M_t", 0.3),
    ("disturbance_gain", 0.3),
    ("swing_budget", 0.02), ("corner_budget", 0.02),
)
#: reduction.order offsets from the user's order a candidate may take.
ORDER_STEPS = (-2, -1, 0, 1, 2)


def _round(x: float) -> float:
    return float(f"{x:.{SIGNIFICANT}g}")


@dataclass(frozen=True)
class Candidate:
    """One point of the search space.

    Attributes
    ----------
    index : int
        Its place in the search (0 is the user's own design).
    values : tuple of float
        One per :data:`PARAMETERS`, in that order.
    order : int
        ``reduction.order``.
    """

    index: int
    values: tuple[float, ...]
    order: int

    def as_dict(self) -> dict[str, float]:
        """Parameter name -> value (and ``order``)."""
        return {**{name: v for (name, _), v in zip(PARAMETERS, self.values)}, "order": self.order}

    def apply(self, cfg: DesignConfig, start: "Candidate") -> DesignConfig:
        """``cfg`` with this candidate's values; parameters equal to ``start``'s keep ``cfg``'s own
        (so the user's x and y values stay as they were when the candidate did not move them)."""
        v, s = self.as_dict(), start.as_dict()
        w, syn, ref = cfg.weights, cfg.synthesis, cfg.reference

        def pick(name: str, own):
            return own if v[name] == s[name] else v[name]

        def triple(prefix: str, own: tuple[float, float, float]) -> tuple[float, float, float]:
            xy = own[:2] if v[f"{prefix}_xy"] == s[f"{prefix}_xy"] else (v[f"{prefix}_xy"],) * 2
            return (*xy, pick(f"{prefix}_z", own[2]))

        weights = dataclasses.replace(w, w_bs=triple("w_bs", w.w_bs), w_bc=triple("w_bc", w.w_bc),
                                      w_bt=triple("w_bt", w.w_bt), M_s=pick("M_s", w.M_s),
                                      M_c=pick("M_c", w.M_c), M_t=pick("M_t", w.M_t))
        swing = pick("swing_budget", ref.max_swing_deg)
        corner = max(pick("corner_budget", ref.max_swing_off_nominal_deg), swing)
        return dataclasses.replace(
            cfg, weights=weights,
            synthesis=dataclasses.replace(syn, disturbance_gain=pick("disturbance_gain", syn.disturbance_gain)),
            reduction=dataclasses.replace(cfg.reduction, order=self.order),
            reference=dataclasses.replace(ref, max_swing_deg=swing, max_swing_off_nominal_deg=corner))


def start_candidate(cfg: DesignConfig) -> Candidate:
    """Candidate 0: the user's config as it is (x/y values from its x axis)."""
    w, r = cfg.weights, cfg.reference
    values = (w.w_bs[0], w.w_bs[2], w.M_s, w.w_bc[0], w.w_bc[2], w.M_c, w.w_bt[0], w.w_bt[2], w.M_t,
              cfg.synthesis.disturbance_gain, r.max_swing_deg, r.max_swing_off_nominal_deg)
    return Candidate(0, tuple(float(x) for x in values), cfg.reduction.order)


def _orders(start: Candidate) -> list[int]:
    return [start.order + k for k in ORDER_STEPS if start.order + k >= 1]


def _make(index: int, centre: Candidate, offsets: np.ndarray, order: int, frozen: frozenset[str]) -> Candidate:
    values = tuple(c if name in frozen else _round(c * 10.0 ** o)
                   for (name, _), c, o in zip(PARAMETERS, centre.values, offsets))
    return Candidate(index, values, order)


def frozen_parameters(cfg: DesignConfig) -> frozenset[str]:
    """The parameters that do not move for ``cfg``: the shaper budgets when it has no shaper."""
    return frozenset() if cfg.reference.enabled else frozenset({"swing_budget", "corner_budget"})


def latin_hypercube(start: Candidate, n: int, seed: int, first_index: int,
                    frozen: frozenset[str] = frozenset()) -> list[Candidate]:
    """``n`` candidates in a Latin hypercube of log10 half-widths :data:`PARAMETERS` around ``start``,
    orders drawn from :data:`ORDER_STEPS` (stratified too), from ``default_rng((seed, 0))``; the
    ``frozen`` parameters keep ``start``'s values."""
    rng = np.random.default_rng((seed, 0))
    dims = len(PARAMETERS)
    strata = np.stack([rng.permutation(n) for _ in range(dims)], axis=1)
    u = (strata + rng.uniform(size=(n, dims))) / n
    widths = np.array([w for _, w in PARAMETERS])
    orders = _orders(start)
    picks = rng.permutation(np.arange(n) % len(orders))
    return [_make(first_index + i, start, (2.0 * u[i] - 1.0) * widths, orders[picks[i]], frozen) for i in range(n)]


def around(centre: Candidate, start: Candidate, n: int, seed: int, round_: int, scale: float,
           first_index: int, frozen: frozenset[str] = frozenset()) -> list[Candidate]:
    """``n`` candidates normally distributed around ``centre`` in log space (standard deviation
    ``scale`` times the half-widths of :data:`PARAMETERS`), the order moving by at most one step,
    from ``default_rng((seed, round_))``."""
    rng = np.random.default_rng((seed, round_))
    widths = np.array([w for _, w in PARAMETERS])
    orders = _orders(start)
    out = []
    for i in range(n):
        offsets = rng.normal(size=len(PARAMETERS)) * widths * scale
        step = int(rng.integers(-1, 2))
        order = min(max(centre.order + step, orders[0]), orders[-1])
        out.append(_make(first_index + i, centre, offsets, order, frozen))
    return out


def distance(a: Candidate, b: Candidate) -> float:
    """How far apart two candidates are, in half-widths (for the table)."""
    widths = [w for _, w in PARAMETERS]
    return math.sqrt(sum((math.log10(x / y) / w) ** 2 for x, y, w in zip(a.values, b.values, widths)))
