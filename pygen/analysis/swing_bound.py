"""How fast a stiff velocity loop can be when the payload is not known.

:func:`robust_transfer_bound` answers the question the nominal bound of
:func:`pygen.analysis.report.shaping.transfer_bound` cannot. A stiff velocity
loop (the paper's is one; a reference shaper in front changes only what it is
asked to follow) moves the vehicle nearly the same way whatever payload hangs
below it, so every plant of the ranges sees one vehicle velocity profile.
Taking that profile as free (an ideal velocity loop: each plant gets whatever
force makes its vehicle follow it) gives a lower bound for every shaper in
front of such a loop: the least nominal vx 10-90 % rise of a 5 m/s transfer that
keeps the nominal swing within one budget and every listed plant within another.
A real loop yields a little to the payload, so the bound is not a theorem about
every controller; the report measures the loops it flies against it.

One LP per candidate rise (``scipy.optimize.linprog``, HiGHS) on the sampled
linear models: per plant ``p`` the force ``f_p[k]`` held per period with
``|f_p| <= limit``; the velocity of every plant equal to the nominal one at every
sample; the nominal velocity below 10 % for ``pre`` s, above 90 % from ``pre +
rise`` on, and at rest (velocity at the step, no swing, no swing rate) ``settle``
s after the longest rise searched; ``|angle_p| <= budget_p`` at every sample of
that one horizon. The least feasible rise is found by bisection to one period:
every candidate shares the horizon, so a shorter rise's constraints contain a
longer one's and feasibility is monotone in the rise by construction.

:func:`fraction_bound` bounds the issue's actual criterion, a fraction of sampled
plants within the budget rather than every corner: if at most ``m`` of the
sample may break the budget, then of ``m + 1`` disjoint groups of it one is kept
whole, so the least of the groups' bounds is a bound for the fraction.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import sparse
from scipy.optimize import linprog

from pygen.core.errors import DesignError
from pygen.core.linearise import hover_linearisation, reduce_to_velocity_model
from pygen.core.model import PlantParams
from pygen.core.ss import SS
from pygen.design.sampling import sample_system

__all__ = ["force_responses", "robust_transfer_bound", "swing_damping_rate", "fraction_bound", "least_rise_text"]

_V, _ANGLE = 2, 1  # x velocity and the swing it excites (theta_L) in the 7-state hover model
_REST = (2, 1, 6, 0, 5)  # vx, theta_L, theta_L rate, phi_L, phi_L rate


def force_responses(p: PlantParams, dt: float, n: int) -> np.ndarray:
    """``X[k] @ f``: the 7-state hover model's state at sample ``k`` for the x force ``f[0..n-1]``
    held per period (ZOH at ``dt``); shape ``(n + 1, 7, n)``."""
    plant = reduce_to_velocity_model(*hover_linearisation(p), p)
    G = sample_system(SS(plant.A, plant.B, plant.C, plant.D), dt, "zoh")
    A, b = np.asarray(G.A), np.asarray(G.B)[:, 0]
    X = np.zeros((n + 1, A.shape[0], n))
    for k in range(1, n + 1):
        X[k] = A @ X[k - 1]
        X[k][:, k - 1] += b
    return X


def _solve(responses: list[np.ndarray], budgets: Sequence[float], limit: float, pre: int, rise: int,
           step: float) -> np.ndarray | None:
    """The forces ``(plants, n)`` of a feasible transfer, or None."""
    n = responses[0].shape[2]
    count = len(responses)

    def on(p: int, M: np.ndarray) -> sparse.csr_matrix:  # M acting on plant p's forces
        return sparse.hstack([sparse.csr_matrix((M.shape[0], p * n)), sparse.csr_matrix(M),
                              sparse.csr_matrix((M.shape[0], (count - p - 1) * n))]).tocsr()

    idx = np.arange(n + 1)
    v0 = responses[0][:, _V, :]
    ub, ub_rhs = [on(0, v0[idx < pre]), on(0, -v0[idx >= pre + rise]), on(0, -v0)], [
        np.full(int((idx < pre).sum()), 0.1 * step), np.full(int((idx >= pre + rise).sum()), -0.9 * step),
        np.zeros(n + 1)]
    eq, eq_rhs = [on(0, responses[0][n][list(_REST)])], [np.array([step, 0.0, 0.0, 0.0, 0.0])]
    for p, (X, budget) in enumerate(zip(responses, budgets)):
        ub += [on(p, X[:, _ANGLE, :]), on(p, -X[:, _ANGLE, :])]
        ub_rhs += [np.full(n + 1, math.radians(budget))] * 2
        if p:
            eq.append(on(p, X[1:, _V, :]) - on(0, v0[1:]))
            eq_rhs.append(np.zeros(n))
    res = linprog(np.zeros(count * n), A_ub=sparse.vstack(ub).tocsr(), b_ub=np.concatenate(ub_rhs),
                  A_eq=sparse.vstack(eq).tocsr(), b_eq=np.concatenate(eq_rhs),
                  bounds=[(-limit, limit)] * (count * n), method="highs")
    if res.status == 2:  # infeasible: the only answer that says "no"
        return None
    if res.status != 0:  # iteration limit or numerical trouble would pass for "no" and skew the bisection
        raise DesignError(f"robust transfer bound: the LP at a {rise}-sample rise did not finish ({res.message})")
    return res.x.reshape(count, n)


def robust_transfer_bound(nominal: PlantParams, others: Sequence[PlantParams], limit: float, dt: float,
                          nominal_budget_deg: float, others_budget_deg: float, step: float = 5.0,
                          pre_s: float = 0.2, settle_s: float = 2.5,
                          rise_range: tuple[float, float] = (1.0, 3.0)) -> dict[str, Any]:
    """Least nominal vx 10-90 % rise with one vehicle velocity profile for every plant (see the module).

    Returns
    -------
    dict
        ``rise_s`` (``inf`` when even ``rise_range[1]`` is infeasible: the least rise is then only
        known to exceed it; when ``rise_range[0]`` is feasible the search goes on below it, so the
        value is always the least feasible rise to one period) and ``rise_steps`` (periods; None
        when infeasible), ``dt``, the budgets, the number of plants bounded, and ``forces``: per plant (nominal first) the force per
        period of the transfer at that rise (an empty list when infeasible).
    """
    pre = int(round(pre_s / dt))
    budgets = [nominal_budget_deg] + [others_budget_deg] * len(others)
    solutions: dict[int, np.ndarray | None] = {}

    lo, hi = (int(round(r / dt)) for r in rise_range)
    lo = min(lo, hi)
    # one horizon for every candidate: a shorter rise's rows then contain a longer one's, so
    # feasibility is monotone in the rise by construction and the bisection exact
    n = pre + hi + int(round(settle_s / dt))
    responses = [force_responses(p, dt, n) for p in (nominal, *others)]

    def feasible(rise_steps: int) -> bool:
        solutions[rise_steps] = _solve(responses, budgets, limit, pre, rise_steps, step)
        return solutions[rise_steps] is not None

    out = {"dt": dt, "nominal_budget_deg": nominal_budget_deg, "others_budget_deg": others_budget_deg,
           "plants": 1 + len(others), "pre_s": pre * dt, "step": step, "rise_range_s": (lo * dt, hi * dt)}
    if not feasible(hi):
        return {**out, "rise_s": math.inf, "rise_steps": None, "forces": []}
    if hi == lo or feasible(lo):
        # feasible at the range's low end says nothing about lower rises: search down to zero,
        # else a too-high rise_range[0] would come back as a "bound" the LP never proved
        hi, lo = lo, 0
        if feasible(0):
            hi = 0
    while hi - lo > 1:  # lo infeasible, hi feasible
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if feasible(mid) else (mid, hi)
    return {**out, "rise_s": hi * dt, "rise_steps": hi, "forces": solutions[hi].tolist()}


def swing_damping_rate(p: PlantParams) -> float:
    """``d / (m_L L^2)`` [1/s]: how fast the payload's own damping stops its swing.

    The ranking :func:`fraction_bound` groups by: with a shaper designed for the
    nominal plant the peak swing grows as this rate falls (heavier payload, less
    damping), far more than with the cable length.
    """
    return p.d / (p.m_L * p.L**2)


def fraction_bound(nominal: PlantParams, sample: Sequence[PlantParams], fraction: float, limit: float, dt: float,
                   nominal_budget_deg: float, others_budget_deg: float, group_size: int = 3,
                   rise_range: tuple[float, float] = (1.0, 3.0), **kwargs: Any) -> dict[str, Any]:
    """Least nominal rise at which a stiff loop could keep ``fraction`` of ``sample`` within budget.

    At least ``ceil(fraction n)`` (and at least one) of the ``n`` plants are kept,
    so at most ``m = n - ceil(fraction n)`` may break the budget, and of ``m + 1``
    disjoint groups one is kept whole: the least of the groups'
    :func:`robust_transfer_bound` is a bound (see the module). Any
    grouping gives a sound bound; to make it tight the groups take the
    ``(m + 1) group_size`` least damped plants (:func:`swing_damping_rate`), dealt
    round-robin so each group spans the hard end. A group is bisected only below
    the least bound found so far.

    Returns
    -------
    dict
        ``rise_s`` (the bound; ``inf`` when no group is feasible in ``rise_range``: the least rise
        is then only known to exceed ``rise_range_s[1]``), ``rise_range_s``, ``groups``
        (each a list of sample indices) with their ``group_rise_s`` (``None``: not below the
        bound found before it), ``allowed_failures`` (``m``), ``dt`` and the budgets.
    """
    n = len(sample)
    if not 0.0 < fraction <= 1.0 or n == 0:
        raise DesignError(f"fraction bound: need 0 < fraction <= 1 and a sample, got {fraction!r} of {n} plants")
    # at least ceil(fraction n) plants kept (at least one, as fraction > 0); the tolerance lets
    # 0.95 * 100 or 0.7 * 10 count as whole and only ever allows more failures (still sound)
    allowed = n - max(1, math.ceil(fraction * n - 1e-9))
    count = allowed + 1
    size = max(1, min(group_size, n // count))  # count <= n as at least one plant is kept
    order = sorted(range(n), key=lambda i: swing_damping_rate(sample[i]))
    groups = [[order[g + count * j] for j in range(size)] for g in range(count)]
    best, best_steps, group_rise = math.inf, None, []
    for group in groups:
        # in whole periods: a later group need only be bisected below the best so far, and seconds
        # (best - dt against rise_range[0]) would round a lower bound away
        window = rise_range if best_steps is None else (min(rise_range[0], (best_steps - 1) * dt),
                                                        (best_steps - 1) * dt)
        found = None if best_steps == 0 else robust_transfer_bound(
            nominal, [sample[i] for i in group], limit, dt, nominal_budget_deg, others_budget_deg,
            rise_range=window, **kwargs)
        if found is not None and found["rise_steps"] is not None:
            best, best_steps = found["rise_s"], found["rise_steps"]
            group_rise.append(best)
        else:
            group_rise.append(None)
    return {"rise_s": best, "rise_range_s": tuple(rise_range), "groups": groups, "group_rise_s": group_rise,
            "allowed_failures": allowed,
            "fraction": fraction, "plants": n, "dt": dt, "nominal_budget_deg": nominal_budget_deg,
            "others_budget_deg": others_budget_deg}


def least_rise_text(bound: dict[str, Any], at_least: str = "at least", more_than: str = "more than") -> str:
    """``at least X s`` for a bound found; when no rise in the searched range was feasible, only
    what the search showed (``more than`` its end). The CLI passes ``>=`` and ``>``."""
    if math.isfinite(bound["rise_s"]):
        return f"{at_least} {bound['rise_s']:.2f} s"
    return f"{more_than} {bound['rise_range_s'][1]:.2f} s (none up to it meets the budgets)"
