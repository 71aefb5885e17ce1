"""Order split over decoupled controller blocks that keeps tied Hankel values together.

The x and y axes of a symmetric vehicle give controller blocks with identical
Hankel singular values. Ranking the values overall and cutting at the target
order can fall inside such a tie (the paper's design at order 7 kept three
states for x and two for y), which gives the two axes different controllers.
Here the kept set is always a union of whole tie groups, and each block is
reduced by the configured method, or by the other one when the configured
method fails a block's check:

- the block's loop with the true (unregularised) sub-plant is stable;
- no controller pole is faster than the Nyquist frequency of the sample time
  (such a pole is folded by the discretisation and the loop degrades);
- the slowest closed-loop pole is at most twice as slow as the full
  controller's (a reduction that loses the integral action would otherwise
  slow down the rejection of a constant force by orders of magnitude).

Among the admissible splits the one with the smallest discarded Hankel sum
over all blocks wins; ties in that sum go to the split that is earlier in
block order. When no split passes the sample-rate check (a sample time far
too slow for the loop) it is dropped, so that the discretisation reports the
sample time, the actual problem.

The error bound is per block: block b discards the tail ``hsv_b[order_b:]``
of its own Hankel values, so ``||K_b - Kr_b||_inf <= 2 * sum(hsv_b[order_b:])``;
the assembled ``K - Kr`` is block diagonal, so its norm, and the bound
reported, is the largest block's. The values are
:func:`pygen.design.reduction.hankel_singular_values` of the very block
realisation that is reduced (SLICOT's square-root method).

What was tried for the paper's weights at order 7: the overall ranking
(x3/y2/z2) splits the tied x/y pair; x2/y2/z3 keeps it but the third z state
sits at -2.5e5 to -5.3e5 rad/s, far above Nyquist at 10 ms, with either
method; x3/y3/z1 passes. Its single z state comes from matchdc in the
``disturbance`` formulation; in the ``paper`` formulation matchdc puts it at
-3.85e4 rad/s and balanced truncation is taken instead.
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pygen.core.config import REDUCTION_METHODS
from pygen.core.errors import DesignError, shown
from pygen.core.linearise import LinearPlant
from pygen.design.reduction import hankel_singular_values, loop_poles, unstable_controller_error
from pygen.design.sampling import balanced_reduction
from pygen.core.ss import SS

__all__ = ["BlockReduction", "reduce_blocks_symmetric", "tie_groups", "TIE_RTOL"]

# Hankel values this close (relative) count as one tied group. The point-mass x and y blocks
# agree to 1e-9; with the inner loop in the plant (synthesis.inner_loop) SB10's Riccati
# solutions for the two identical blocks, realised in different state orders, agree only
# to ~1e-5, and a 1e-6 tolerance split them (x 2 states, y 3).
TIE_RTOL = 1e-4
_SLOW_POLE_FACTOR = 2.0


@dataclass(frozen=True)
class BlockReduction:
    """Reduced controller of every block, with the order and method each one got."""

    controllers: tuple[SS, ...]
    orders: tuple[int, ...]
    methods: tuple[str, ...]
    hankel_singular_values: tuple[np.ndarray, ...]
    error_bound: float  # largest per-block 2 x sum of discarded Hankel values (K - Kr is block diagonal)
    tried: tuple[str, ...]  # one line per rejected (block, order, method), for the design summary


def tie_groups(values: list[float], rtol: float = TIE_RTOL) -> list[int]:
    """Group label per value: values within ``rtol`` of a neighbour in sorted order share a label.

    Parameters
    ----------
    values : list of float
        E.g. the Hankel singular values of the blocks.
    rtol : float
        Relative distance under which two neighbours count as equal.

    Returns
    -------
    list of int
        One label per value, in the order of ``values``.
    """
    order = sorted(range(len(values)), key=lambda i: -values[i])
    labels = [0] * len(values)
    group = 0
    for k, i in enumerate(order):
        if k and not math.isclose(values[i], values[order[k - 1]], rel_tol=rtol, abs_tol=0.0):
            group += 1
        labels[i] = group
    return labels


def _respects_ties(hsvs: list[np.ndarray], orders: tuple[int, ...]) -> bool:
    flat = [float(v) for h in hsvs for v in h]
    kept = [i < o for h, o in zip(hsvs, orders) for i in range(len(h))]
    labels = tie_groups(flat)
    for g in set(labels):
        members = {k for k, lab in zip(kept, labels) if lab == g}
        if len(members) > 1:
            return False
    return True


def _check(Kr: SS, plant: LinearPlant, full_slowest: float, nyquist: float | None) -> str | None:
    """None if ``Kr`` is an acceptable reduction on ``plant``, else the reason.

    ``full_slowest`` is the slowest loop pole (real part) with the full block
    controller; ``nyquist`` None skips the sample-rate check.
    """
    poles = loop_poles(plant, Kr)
    worst = float(poles.real.max())
    if worst >= 0:
        return f"loop unstable (pole at {worst:.4g} rad/s)"
    if worst > full_slowest / _SLOW_POLE_FACTOR:
        return f"slowest loop pole {worst:.4g} rad/s, full controller's {full_slowest:.4g} rad/s"
    fastest = float(np.abs(np.linalg.eigvals(Kr.A)).max()) if Kr.nstates else 0.0
    if nyquist is not None and fastest > nyquist:
        return f"controller pole at {fastest:.4g} rad/s above Nyquist {nyquist:.4g} rad/s"
    return None


def reduce_blocks_symmetric(
    parts: list[SS], plants: list[LinearPlant], total: int, method: str, dt: float, labels: list[str],
    sampled_check: Callable[[int, SS], str | None] | None = None,
) -> BlockReduction:
    """Reduce the block controllers ``parts`` to ``total`` states overall (a block kept
    whole is taken as it is).

    Parameters
    ----------
    parts, plants : per-block full controllers and the true sub-plants they control.
    total : order of the assembled reduced controller.
    method : preferred balanced-reduction method (``matchdc`` or ``truncate``).
    dt : sample time the controller will run at (its Nyquist frequency bounds the poles).
    labels : block names for messages (``"x"``, ``"y"``, ...).
    sampled_check : optional ``(block, reduced controller) -> None or the reason it fails``,
        run after the checks above on a candidate that passed them (the inner-loop design
        checks the sampled loop with the exact measurement delay here).

    Raises
    ------
    DesignError
        when no split of ``total`` that keeps tied Hankel values together passes the checks.
    """
    full = sum(K.nstates for K in parts)
    if total > full:
        raise DesignError(f"reduction.order: {shown(total)} is larger than the full controller's {full} states")
    for K in parts:
        if not np.all(np.linalg.eigvals(K.A).real < 0):
            raise unstable_controller_error(full)
    hsvs = [hankel_singular_values(K) for K in parts]
    full_slowest = [float(loop_poles(P, K).real.max()) for K, P in zip(parts, plants)]
    methods = (method,) + tuple(m for m in REDUCTION_METHODS if m != method)
    reduced: dict[tuple[int, int, str], SS | None] = {}
    tried: list[str] = []

    def attempt(b: int, order: int, m: str, nyquist: float | None) -> tuple[SS | None, str | None]:
        K = parts[b]
        if order == K.nstates:  # kept whole: nothing to choose, the design checks it as before
            return K, None
        key = (b, order, m)
        if key not in reduced:
            Kr = balanced_reduction(K, order, m)
            reduced[key] = Kr if Kr.nstates == order else None  # SLICOT lowers a non-minimal order
        Kr = reduced[key]
        if Kr is None:
            return None, "fewer states are minimal"
        why = _check(Kr, plants[b], full_slowest[b], nyquist)
        if why is None and sampled_check is not None:
            why = sampled_check(b, Kr)
        return Kr, why

    ranges = [range(1, K.nstates + 1) for K in parts]
    splits = [o for o in itertools.product(*ranges) if sum(o) == total and _respects_ties(hsvs, o)]
    splits.sort(key=lambda o: sum(float(h[k:].sum()) for h, k in zip(hsvs, o)))
    # first with the sample-rate check; if nothing passes it, without (the discretisation
    # then reports the sample time as the problem, which it is)
    for nyquist in (math.pi / dt, None):
        for orders in splits:
            chosen: list[tuple[SS, str]] = []
            for b, order in enumerate(orders):
                for m in methods:
                    Kr, why = attempt(b, order, m, nyquist)
                    if Kr is not None and why is None:
                        chosen.append((Kr, m))
                        break
                    line = f"{labels[b]} order {order} {m}: {why}"
                    if line not in tried:
                        tried.append(line)
                else:
                    break
            if len(chosen) == len(parts):
                return BlockReduction(
                    controllers=tuple(c for c, _ in chosen),
                    orders=tuple(orders),
                    methods=tuple(m for _, m in chosen),
                    hankel_singular_values=tuple(hsvs),
                    error_bound=max(float(2 * h[k:].sum()) for h, k in zip(hsvs, orders)),
                    tried=tuple(tried),
                )
    raise DesignError(
        f"reduction.order: no split of {total} states over the blocks {', '.join(labels)} keeps tied "
        f"Hankel values together and passes the checks ({'; '.join(tried) or 'no admissible split'}); "
        "try another reduction.order"
    )
