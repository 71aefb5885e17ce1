"""The search of ``pygen tune``: seeded rounds of candidates, evaluated as dask tasks.

Round 0 is the user's design (candidate 0) and a Latin hypercube around it
(:func:`pygen.analysis.tune.candidates.latin_hypercube`), half the budget; the rest is split into
up to three rounds drawn around the best candidate so far, each narrower than the last
(:func:`~pygen.analysis.tune.candidates.around`). Every candidate of a round gets the cheap stage
(:func:`pygen.analysis.tune.evaluate.evaluate_cheap`); the round's :func:`full_per_round` best by
their cheap margin that are stable on every corner then get the full stage (and the user's design,
whatever its rank, so the answer is never worse than it), unless their cheap margin is no larger
than the best full candidate's smallest margin (the full stage only adds requirements, so such a
candidate cannot be chosen). A round starts when the
last one is complete, and each candidate's figures are stored at its index, so the candidates, the
figures and the answer depend on the config, the budget and the seed only: one worker or many, the
same ``tuned.toml``.

The best candidate (:func:`rank`) is the fully evaluated one with the largest smallest margin
(:mod:`pygen.analysis.tune.requirements`); the requirement with that margin binds.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import distributed

from pygen.analysis.cluster import local_or_remote_client
from pygen.analysis.tune.candidates import Candidate, around, frozen_parameters, latin_hypercube, start_candidate
from pygen.analysis.tune.evaluate import Evaluation, evaluate_cheap, evaluate_full
from pygen.analysis.tune.requirements import CHEAP, REQUIREMENTS, smallest_margin
from pygen.core.config import DesignConfig
from pygen.core.errors import ConfigError

__all__ = ["TuneResult", "check_ranges", "round_sizes", "full_per_round", "rank", "run_tune", "REFINE_SCALES", "MAX_BUDGET"]

#: Standard deviation of each refinement round, in half-widths of the first round.
REFINE_SCALES = (0.5, 0.3, 0.15)
#: Most candidates one search may evaluate (about a day on two cores).
MAX_BUDGET = 20_000


@dataclass(frozen=True)
class TuneResult:
    """A finished search.

    Attributes
    ----------
    config : DesignConfig
        The user's config.
    evaluations : tuple of Evaluation
        Every candidate's, by index (candidate 0 is the user's design).
    best : Evaluation
        The chosen candidate (:func:`rank`).
    budget, seed : int
    seconds : float
        Wall time of the search.
    workers : int
    """

    config: DesignConfig
    evaluations: tuple[Evaluation, ...]
    best: Evaluation
    budget: int
    seed: int
    seconds: float
    workers: int

    @property
    def binding(self) -> str:
        """The ``[specs]`` key with the smallest margin at the chosen candidate."""
        return smallest_margin(self.best.figures, self.config.specs)[1]

    @property
    def met(self) -> bool:
        """Whether the chosen candidate was fully evaluated and meets every requirement it measured."""
        return self.best.stage == "full" and not self.best.reason and \
            smallest_margin(self.best.figures, self.config.specs)[0] >= 0


def round_sizes(budget: int) -> list[int]:
    """Candidates per round: half the budget (the user's design included) in round 0, the rest in
    up to ``len(REFINE_SCALES)`` rounds of equal size (the first ones one larger)."""
    first = max(1, math.ceil(budget / 2))
    rest = budget - first
    rounds = min(len(REFINE_SCALES), rest)
    return [first] + [rest // rounds + (i < rest % rounds) for i in range(rounds)] if rounds else [first]


def full_per_round(budget: int) -> int:
    """Candidates that get the full stage per round: one per 20 of the budget (the full stage costs
    about as much as 20 cheap ones), at least two (two workers then run a round's full stages side
    by side, and the next round's centre is chosen between two)."""
    return max(2, round(budget / (20 * len(round_sizes(budget)))))


def rank(e: Evaluation, cfg: DesignConfig) -> tuple:
    """Sort key, larger is better: fully evaluated before cheap before rejected, then the smallest
    margin over what was measured (for a rejected candidate: the smaller largest |z| over the
    corners, so a search that starts unstable moves towards stability), then the lower index."""
    stage = {"full": 2, "cheap": 1}.get(e.stage, 0)
    m = smallest_margin(e.figures, cfg.specs)[0] if stage else -e.largest_radius
    return stage, m if not e.reason or stage < 2 else min(m, -1e9), -e.candidate.index


def check_ranges(cfg: DesignConfig) -> None:
    """Refuse (one ``ConfigError`` line) ranges that do not hold the nominal payload or the configured
    vehicle: the corners tune checks and designs the shaper over are around them (``[reference]``
    payload ranges, ``[specs]`` vehicle ranges)."""
    r, p = cfg.reference, cfg.plant
    for key, value in (("m_L_range", p.m_L), ("L_range", p.L), ("d_factor_range", 1.0)):
        lo, hi = getattr(r, key)
        if not lo <= value <= hi:
            what = "the nominal d (factor 1)" if key == "d_factor_range" else f"plant.{key[:-6]} {value:g}"
            raise ConfigError(f"reference.{key}: [{lo:g}, {hi:g}] does not hold {what}; pygen tune checks "
                              "the corners around the nominal payload")
    for key in ("attitude_bandwidth", "motor_tau", "delay"):
        lo, hi = getattr(cfg.specs, f"{key}_range")
        nominal = getattr(cfg.vehicle, key)
        if not lo <= nominal <= hi:
            raise ConfigError(f"specs.{key}_range: [{lo:g}, {hi:g}] does not hold the configured vehicle.{key} "
                              f"{nominal:g}; pygen tune checks the corners around it")


def _cheap_task(cfg: DesignConfig, start: Candidate, candidate: Candidate) -> Evaluation:
    """One dask task: the cheap stage of ``candidate``."""
    return evaluate_cheap(candidate.apply(cfg, start), candidate)[0]


def _full_task(cfg: DesignConfig, start: Candidate, cheap: Evaluation) -> Evaluation:
    """One dask task: the full stage of a candidate that passed the cheap one."""
    return evaluate_full(cheap.candidate.apply(cfg, start), cheap)


def _cheap_margin(e: Evaluation, cfg: DesignConfig) -> float:
    cheap = {r.key for r in REQUIREMENTS if r.stage == CHEAP}
    return smallest_margin({k: v for k, v in e.figures.items() if k in cheap}, cfg.specs)[0]


def _run_all(client: distributed.Client, fn: Callable, args: Sequence[tuple], done: Callable[[Evaluation], None]
             ) -> list[Evaluation]:
    futures = {client.submit(fn, *a, pure=False): i for i, a in enumerate(args)}
    out: list[Evaluation | None] = [None] * len(args)
    for fut in distributed.as_completed(futures, loop=client.loop):
        out[futures[fut]] = fut.result()
        done(out[futures[fut]])  # type: ignore[arg-type]
    return out  # type: ignore[return-value]


def run_tune(cfg: DesignConfig, budget: int, seed: int, jobs: int = 1, scheduler: str | None = None,
             progress: Callable[[str], None] | None = None) -> TuneResult:
    """Search ``budget`` candidates for ``cfg``'s ``[specs]`` (see the module docstring).

    Parameters
    ----------
    cfg : DesignConfig
        The user's config: the starting point, the specs, the vehicle and the ranges.
    budget : int
        Candidates to evaluate (each gets the cheap stage).
    seed : int
    jobs : int
        Worker processes of the local cluster (ignored with ``scheduler``).
    scheduler : str, optional
        Address of an existing dask scheduler whose workers import this pygen.
    progress : callable, optional
        Called with one line after every finished task (done / total, the running best).

    Returns
    -------
    TuneResult
    """
    if not 1 <= budget <= MAX_BUDGET:
        raise ConfigError(f"--budget: must be in [1, {MAX_BUDGET}], got {budget}")
    check_ranges(cfg)
    started = time.perf_counter()
    start, frozen = start_candidate(cfg), frozen_parameters(cfg)
    sizes, k = round_sizes(budget), full_per_round(budget)
    total = budget + k * len(sizes) + 1
    evaluations: dict[int, Evaluation] = {}
    count = [0]

    def done(e: Evaluation) -> None:
        evaluations[e.candidate.index] = e
        count[0] += 1
        if progress is not None:
            best = max(evaluations.values(), key=lambda x: rank(x, cfg))
            m, key = smallest_margin(best.figures, cfg.specs)
            so_far = (f"candidate {best.candidate.index} ({best.stage}), smallest margin {m:+.1%} ({key})"
                      if best.stage != "rejected" else "none stable on every corner yet")
            progress(f"{count[0]}/{total} evaluations; best so far: {so_far}")

    with local_or_remote_client(jobs, scheduler) as (client, workers):
        next_index = 0
        for r, size in enumerate(sizes):
            if r == 0:
                batch = [start] + latin_hypercube(start, size - 1, seed, 1, frozen)
            else:
                centre = max(evaluations.values(), key=lambda x: rank(x, cfg)).candidate
                batch = around(centre, start, size, seed, r, REFINE_SCALES[r - 1], next_index, frozen)
            next_index += size
            cheap = _run_all(client, _cheap_task, [(cfg, start, c) for c in batch], done)
            ranked = sorted((e for e in cheap if e.stage == "cheap"),
                            key=lambda e: (-_cheap_margin(e, cfg), e.candidate.index))
            # a full stage only adds requirements: a candidate whose cheap margin is not above the
            # best full one's cannot be chosen, so its full stage is not run
            full = [x for x in evaluations.values() if x.stage == "full" and not x.reason]
            floor = max((smallest_margin(x.figures, cfg.specs)[0] for x in full), default=-math.inf)
            top = [e for e in ranked if _cheap_margin(e, cfg) > floor][:k]
            # the user's design always gets the full stage: the answer is then never worse than it
            top += [e for e in ranked if e.candidate.index == 0 and e not in top]
            count[0] += k + (r == 0) - len(top)  # the full stages that do not run
            _run_all(client, _full_task, [(cfg, start, e) for e in top], done)
    ordered = tuple(evaluations[i] for i in sorted(evaluations))
    best = max(ordered, key=lambda x: rank(x, cfg))
    return TuneResult(cfg, ordered, best, budget, seed, time.perf_counter() - started, workers)
