"""``pygen tune``: one candidate's evaluation by stage, and a search on 1 and on 2 workers.

Run as ``python benchmarks/bench_tune.py [BUDGET] [CONFIG] [JOBS...]`` (prints; not a test).
Defaults: budget 20, ``docs/quadrotor.toml`` (the shipped quadrotor design with its shaper), 1 and 2
workers (``200 docs/quadrotor.toml 2`` times the issue's search on two workers alone). It prints

- the stages of the full evaluation of the config's own design, in this process (wall seconds:
  design, corner check, shaper LP, C flights with their compiles, Monte Carlo) and what a search of
  that budget would cost at that rate, one worker (the cheap stage for every candidate, the full
  stage for :func:`pygen.analysis.tune.search.full_per_round` per round and the user's design);
- the search of that budget with 1 and with 2 LocalCluster workers (cluster start included), the
  2-worker / 1-worker ratio, and whether the two wrote the same ``tuned.toml`` (they must);
- whether the chosen candidate meets every requirement, the binding one, and the smallest margin
  of the user's own design against the chosen one's.

The figures mean something only on an otherwise idle machine (the load average is printed).
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from pygen.analysis.tune.candidates import start_candidate
from pygen.analysis.tune.evaluate import evaluate_cheap, evaluate_full
from pygen.analysis.tune.report import format_tune, tuned_toml
from pygen.analysis.tune.requirements import smallest_margin
from pygen.analysis.tune.search import full_per_round, round_sizes, run_tune
from pygen.core.config import load_config

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    """Measure and print (see the module docstring)."""
    budget = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    path = Path(sys.argv[2]) if len(sys.argv) > 2 else REPO / "docs" / "quadrotor.toml"
    cfg = load_config(path)
    text = path.read_text()
    print(f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    start = start_candidate(cfg)
    t = time.perf_counter()
    cheap, _ = evaluate_cheap(cfg, start)
    cheap_s = time.perf_counter() - t
    t = time.perf_counter()
    full = evaluate_full(cfg, cheap) if cheap.stage == "cheap" else cheap
    full_s = time.perf_counter() - t
    print(f"one candidate ({path.name}, its own design), wall seconds by stage:")
    for stage, s in full.seconds.items():
        print(f"  {stage:12} {s:8.2f} s")
    print(f"  cheap stage {cheap_s:.2f} s, full stage {full_s:.2f} s (after the cheap one)")
    n_full = full_per_round(budget) * len(round_sizes(budget)) + 1
    print(f"budget {budget}: {budget} cheap + {n_full} full evaluations, about "
          f"{budget * cheap_s + n_full * full_s:.0f} s on one worker at these rates")
    runs = {}
    workers = [int(a) for a in sys.argv[3:]] or [1, 2]
    for jobs in workers:
        t = time.perf_counter()
        result = run_tune(cfg, budget, 0, jobs=jobs)
        runs[jobs] = (time.perf_counter() - t, tuned_toml(text, result, start), result)
        print(f"search, {jobs} worker(s): {runs[jobs][0]:.1f} s")
    if 1 in runs and 2 in runs:
        print(f"2-worker / 1-worker time: {runs[2][0] / runs[1][0]:.2f}")
        print(f"identical tuned.toml: {runs[1][1] == runs[2][1]}")
    result = runs[workers[-1]][2]
    print(format_tune(result))
    own = next(e for e in result.evaluations if e.candidate.index == 0)
    print(f"smallest margin: the config's own design {smallest_margin(own.figures, cfg.specs)[0]:+.2%} "
          f"({own.stage}), the chosen candidate {result.best.candidate.index} "
          f"{smallest_margin(result.best.figures, cfg.specs)[0]:+.2%}")


if __name__ == "__main__":
    main()
