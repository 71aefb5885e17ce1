"""Monte Carlo campaign on dask.distributed: 1 worker against 2 on the same samples.

Run as ``python benchmarks/bench_monte_carlo.py [N] [ideal|quadrotor]`` (prints; not a test).
``quadrotor`` (the default) flies the inner-loop design (``pygen.analysis.report.vehicle``)
through the quadrotor with each sample's attitude bandwidth, motor lag and delay, as
``pygen report`` does; ``ideal`` the default design on the paper's plant. It prints the
cost of one sample in this process (linear check + run, no dask), then for 1 and 2
LocalCluster workers the campaign's wall time, the time to the first finished batch
(cluster start, worker imports, cffi load) and the rate after it, the 2-worker / 1-worker
ratios, the samples/s of the 2-worker campaign and what 10,000 samples would take at it
(the first batch holds up to 250 samples: it is not start-up alone),
and whether the two summaries and every outcome are identical (they must be). The
figures mean something only on an otherwise idle machine (the load average is printed).
"""
from __future__ import annotations

import os
import sys
import time

import pygen.analysis.robustness as rb
from pygen.analysis.report.vehicle import inner_loop_config, quadrotor
from pygen.analysis.robustness import draw_samples, run_monte_carlo
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import load_config
from pygen.design.pipeline import run_design


def _campaign(cases, plant, n, jobs, vehicle):
    marks = []
    start = time.perf_counter()
    result = run_monte_carlo(cases, plant, n, 11, jobs=jobs, vehicle=vehicle,
                             progress=lambda done, total: marks.append((time.perf_counter() - start, done)))["k"]
    first_t, first_done = next((t, d) for t, d in marks if d > 0)
    rate = (n - first_done) / max(result.seconds - first_t, 1e-9) if n > first_done else float("nan")
    return result, first_t, rate


def _in_process_cost(cases, plant, vehicle, count=20):
    """Wall and CPU seconds per sample of :func:`rb.run_sample` in this process (no dask)."""
    (code, disc), = cases.values()
    rb._init_worker({"k": (dict(code.files), code.manifest, disc.sys, float(disc.dt))}, plant,
                    rb.get_scenario("wind"), vehicle, None if vehicle is None else rb.QUADROTOR_SUBSTEPS)
    samples = draw_samples(count + 1, 3, plant)
    rb.run_sample("k", samples[0])  # cffi load
    t0, c0 = time.perf_counter(), time.process_time()
    for s in samples[1:]:
        rb.run_sample("k", s)
    return (time.perf_counter() - t0) / count, (time.process_time() - c0) / count


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 400
    kind = sys.argv[2] if len(sys.argv) > 2 else "quadrotor"
    cfg = load_config()
    if kind == "quadrotor":
        cfg = inner_loop_config(cfg)
    d = run_design(cfg)
    vehicle = quadrotor(d.config) if kind == "quadrotor" else None
    cases = {"k": (generate(spec_from_design(d)), d.discrete)}
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; {n} samples, {kind} campaign")
    wall, cpu = _in_process_cost(cases, d.config.plant, vehicle)
    print(f"one sample in-process: {1e3 * wall:.1f} ms wall, {1e3 * cpu:.1f} ms CPU; 10,000 samples on "
          f"{os.cpu_count()} idle cores at that CPU cost: {10_000 * cpu / (os.cpu_count() or 1):.0f} s")
    runs = {jobs: _campaign(cases, d.config.plant, n, jobs, vehicle) for jobs in (1, 2)}
    for jobs, (r, first, rate) in runs.items():
        print(f"{jobs} worker(s): {r.seconds:7.1f} s, first batch after {first:5.1f} s, then {rate:6.2f} samples/s "
              f"({n / r.seconds:.1f} samples/s overall); stable {r.fraction_stable:.4f}")
    (r1, f1, q1), (r2, f2, q2) = runs[1], runs[2]
    print(f"ratio 2 workers / 1 worker: wall {r2.seconds / r1.seconds:.3f}, rate after start-up {q2 / q1:.3f}")
    print(f"10,000 samples at the 2-worker overall rate ({n / r2.seconds:.1f} samples/s, start-up included): "
          f"{10_000 * r2.seconds / n:.0f} s")
    sw = r2.summary()["peak_swing_deg_pct"]
    print(f"fraction stable {r2.fraction_stable:.4f}, tracking {r2.fraction_tracking:.4f}, peak swing p5/p50/p95/max "
          + " / ".join(f"{v:.1f}" for v in sw) + " deg")
    same = repr(r1.summary()) == repr(r2.summary()) and [repr(o) for o in r1.outcomes] == [repr(o) for o in r2.outcomes]
    print(f"summary and outcomes identical for 1 and 2 workers: {same}")


if __name__ == "__main__":
    main()
