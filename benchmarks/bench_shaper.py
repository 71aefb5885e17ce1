"""The reference shaper's LP: cold against remembered, and at two LP resolutions, in one run.

Run as ``python benchmarks/bench_shaper.py [--config docs/quadrotor.toml]`` (prints; not a
test). The controller is designed once with the shaper off (the baseline: the rest of the
design); then :func:`pygen.design.shaper.shaper_for` designs the config's shaper

- cold: a fresh, empty ``$PYGEN_CACHE`` (the LP solved by HiGHS);
- warm: the same problem again (the LP answer read from :mod:`pygen.design.lp_cache`);
- coarse: cold again with ``reference.knot_s`` doubled and ``row_stride`` 5 (the LP's resolution),
  with its predicted figures beside the configured resolution's, so the price of the faster LP is
  visible.

Each time is wall-clock of one call (the LP dominates; a shared machine makes them noisy) and is
printed with its ratio to the baseline design measured in the same run.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from pygen.core.config import load_config  # noqa: E402
from pygen.design.pipeline import run_design  # noqa: E402
from pygen.design.shaper import shaper_for  # noqa: E402

_FIGURES = ("peak_swing_deg", "off_nominal_swing_deg", "rise_s", "overshoot")


def _timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def main(argv: list[str] | None = None) -> int:
    """Print the baseline design time, the shaper's cold, warm and coarse times and their ratios."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default=str(ROOT / "docs" / "quadrotor.toml"))
    args = p.parse_args(argv)
    cfg = load_config(args.config)
    unshaped = dataclasses.replace(cfg, reference=dataclasses.replace(cfg.reference, enabled=False))
    d, base = _timed(lambda: run_design(unshaped))
    Kd, dt = d.discrete.sys, d.discrete.dt
    coarse_cfg = dataclasses.replace(cfg, reference=dataclasses.replace(
        cfg.reference, knot_s=2 * cfg.reference.knot_s, row_stride=5))
    with tempfile.TemporaryDirectory() as cache:
        os.environ["PYGEN_CACHE"] = cache
        fine, cold = _timed(lambda: shaper_for(cfg, Kd, dt))
        again, warm = _timed(lambda: shaper_for(cfg, Kd, dt))
        coarse, coarse_s = _timed(lambda: shaper_for(coarse_cfg, Kd, dt))
    assert again.taps[0].tobytes() == fine.taps[0].tobytes()
    r = cfg.reference
    print(f"config {args.config}: {fine.predicted['taps']} taps, knots {r.knot_s:g} s, row stride {r.row_stride}")
    print(f"  design without the shaper (baseline)   {base:8.2f} s")
    print(f"  shaper, cold LP                        {cold:8.2f} s  = {cold / base:7.1f}x baseline")
    print(f"  shaper, remembered LP                  {warm:8.2f} s  = {warm / base:7.1f}x baseline "
          f"({warm / cold:.3f}x cold)")
    print(f"  shaper, cold LP, knots {2 * r.knot_s:g} s, stride 5   {coarse_s:8.2f} s  = {coarse_s / base:7.1f}x "
          f"baseline ({coarse_s / cold:.3f}x cold)")
    for key in _FIGURES:
        print(f"    {key:22s} {fine.predicted[key]:10.4f} | {coarse.predicted[key]:10.4f} (configured | coarse)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
