"""Monte Carlo campaign on dask.distributed: 1 worker against 2 on the same samples.

Run as ``python benchmarks/bench_monte_carlo.py [N]`` (prints; not a test). For 1 and
2 LocalCluster workers it prints the campaign's wall time, the time to the first
finished batch (cluster start, worker imports, cffi load) and the rate after it, the
2-worker / 1-worker ratios of both, and whether the two summaries and every outcome
are identical (they must be: per-sample seeds, outcomes stored by sample index).
The ratios mean something only on an otherwise idle machine (``uptime`` is printed).
"""
from __future__ import annotations

import os
import sys
import time

from pygen.analysis.robustness import run_monte_carlo
from pygen.codegen.render import generate, spec_from_design
from pygen.core.config import load_config
from pygen.design.pipeline import run_design


def _campaign(cases, plant, n, jobs):
    marks = []
    start = time.perf_counter()
    result = run_monte_carlo(cases, plant, n, 11, jobs=jobs,
                             progress=lambda done, total: marks.append((time.perf_counter() - start, done)))["k"]
    first_t, first_done = next((t, d) for t, d in marks if d > 0)
    rate = (n - first_done) / max(result.seconds - first_t, 1e-9)
    return result, first_t, rate


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 200
    d = run_design(load_config())
    cases = {"k": (generate(spec_from_design(d)), d.discrete)}
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; {n} samples")
    runs = {jobs: _campaign(cases, d.config.plant, n, jobs) for jobs in (1, 2)}
    for jobs, (r, first, rate) in runs.items():
        print(f"{jobs} worker(s): {r.seconds:7.1f} s, first batch after {first:5.1f} s, then {rate:6.2f} samples/s")
    (r1, f1, q1), (r2, f2, q2) = runs[1], runs[2]
    print(f"ratio 2 workers / 1 worker: wall {r2.seconds / r1.seconds:.3f}, rate after start-up {q2 / q1:.3f}")
    same = repr(r1.summary()) == repr(r2.summary()) and [repr(o) for o in r1.outcomes] == [repr(o) for o in r2.outcomes]
    print(f"summary and outcomes identical for 1 and 2 workers: {same}")


if __name__ == "__main__":
    main()
