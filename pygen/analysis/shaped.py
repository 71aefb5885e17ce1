"""The shaped loop (``NAME_track``) on the paper's pulses: metrics, runs and Monte Carlo.

:func:`shaped_metrics` measures what issue 12 asks of the shaper, per
horizontal pulse of a run: the peak swing of the angle that axis excites
(x: ``theta_L``, y: ``phi_L``), the 10-90 % rise time of the rising edge, the
overshoot past either edge, and the residual swing from ``after`` s after
each edge until the next edge of that axis (or the end of the run).
:func:`run_shaped` flies the generated C (``NAME_track``, host build) on a
plant; :func:`shaped_monte_carlo` on plants sampled like ``pygen report``'s
Monte Carlo (``m_L``, ``L``, ``d`` uniform over the ranges) on the paper's
pulses, without wind.
"""
from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from host_sim.plant_fast import FastPlant, nonlinear_plant
from host_sim.scenarios import Pulse, Scenario, get_scenario, scenario_signals
from host_sim.simulate import SimResult, simulate
from host_sim.track import CTrack, Float64Track, TrackAdapter
from pygen.analysis.lqr import rise_time
from pygen.analysis.robustness import RANGES
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import DesignConfig, load_config
from pygen.core.errors import ConfigError
from pygen.core.model import PlantParams
from pygen.design.pipeline import run_design

__all__ = ["ShapedPulse", "shaped_metrics", "run_shaped", "shaped_runs", "with_shaper", "shaped_plants", "shaped_monte_carlo",
           "MANOEUVRES", "manoeuvre_swings", "format_shaped"]

_SWING_COLUMN = {0: 1, 1: 0}  # x excites theta_L (angles[:, 1]), y phi_L (angles[:, 0])
RESIDUAL_AFTER = (3.0, 5.0)


@dataclass(frozen=True)
class ShapedPulse:
    """Swing, rise, overshoot and residual swing of one shaped reference pulse on one axis."""
    axis: str
    peak_swing_deg: float
    rise_s: float
    overshoot: float  # m/s past the reference after either edge
    residual_deg: tuple[float, float]  # largest |swing| from RESIDUAL_AFTER s after each edge


def shaped_metrics(result: SimResult) -> list[ShapedPulse]:
    """One :class:`ShapedPulse` per x or y pulse of ``result.scenario``."""
    t, v, ang = result.time, result.velocity, result.angles_deg
    out = []
    for p in result.scenario.pulses:
        if p.axis not in _SWING_COLUMN:
            continue
        a = np.abs(ang[:, _SWING_COLUMN[p.axis]])
        edges = (p.start, p.start + p.width)
        residual = []
        for after in RESIDUAL_AFTER:
            worst = 0.0
            for i, edge in enumerate(edges):
                end = edges[i + 1] if i + 1 < len(edges) else t[-1] + result.dt
                sel = (t >= edge + after) & (t < end)
                worst = max(worst, float(a[sel].max()) if sel.any() else 0.0)
            residual.append(worst)
        vi = v[:, p.axis] * np.sign(p.amplitude)
        during = (t >= edges[0]) & (t < edges[1])
        overshoot = max(float((vi[during] - abs(p.amplitude)).max()), float((-vi[t >= edges[1]]).max()))
        out.append(ShapedPulse(axis="xyz"[p.axis], peak_swing_deg=float(a.max()),
                               rise_s=rise_time(t, v[:, p.axis], p.start, p.amplitude),
                               overshoot=overshoot, residual_deg=(residual[0], residual[1])))
    return out


def run_shaped(code: Any, params: PlantParams, scenario: str | Scenario = "paper", track: Any = None,
               plant: FastPlant | None = None) -> SimResult:
    """Fly ``NAME_track`` of ``code`` (or ``track``) on ``plant`` (default: the nonlinear plant of ``params``)."""
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    dt = float(code.manifest.dt)
    signals = scenario_signals(sc, dt)
    track = track if track is not None else CTrack.from_code(code)
    adapter = TrackAdapter(track, signals.reference, dt, kind=getattr(track, "kind", "track"))
    adapter.reset()
    return simulate(adapter, plant if plant is not None else nonlinear_plant(params), sc, signals=signals)


def shaped_runs(code: Any, design: Any, plant: FastPlant, scenario: Scenario, kind: str) -> tuple[SimResult, SimResult]:
    """``pygen sim --shaped``: the float64 shaped loop, and ``NAME_track`` of the C when ``kind == "c"``
    (else the float64 run twice)."""
    if code.manifest.arithmetic != "float32":
        raise ConfigError("--shaped: NAME_track is generated for float32 arithmetic only")
    shaper = design.shaper
    reference = run_shaped(code, design.config.plant, scenario, track=Float64Track(code, shaper), plant=plant)
    if kind != "c":
        return reference, reference
    return reference, run_shaped(code, design.config.plant, scenario, plant=plant)


def with_shaper(cfg: DesignConfig) -> DesignConfig:
    """``cfg`` with ``[reference] enabled = true`` (what ``pygen sim --shaped`` flies)."""
    return dataclasses.replace(cfg, reference=dataclasses.replace(cfg.reference, enabled=True))


def shaped_plants(nominal: PlantParams, n: int, seed: int = 0) -> list[PlantParams]:
    """The ``n`` plants :func:`shaped_monte_carlo` flies: ``m_L``, ``L``, ``d`` uniform over the ranges."""
    rng = np.random.default_rng(seed)
    return [dataclasses.replace(nominal, m_L=float(rng.uniform(*RANGES["m_L"])), L=float(rng.uniform(*RANGES["L"])),
                                d=float(nominal.d * rng.uniform(*RANGES["d_factor"]))) for _ in range(n)]


def shaped_monte_carlo(code: Any, nominal: PlantParams, n: int, seed: int = 0,
                       budget_deg: float = 16.5) -> dict[str, Any]:
    """``n`` plants sampled from the Monte Carlo ranges, each flown on the paper's pulses."""
    track = CTrack.from_code(code)
    swing, rise = [], []
    for p in shaped_plants(nominal, n, seed):
        pulses = shaped_metrics(run_shaped(code, p, track=track))
        swing.append(max(q.peak_swing_deg for q in pulses))
        rise.append(max(q.rise_s for q in pulses))
    swing_a, rise_a = np.array(swing), np.array(rise)
    return {"runs": n, "seed": seed, "budget_deg": budget_deg,
            "fraction_within_budget": float(np.mean(swing_a <= budget_deg)),
            "swing_p95_deg": float(np.percentile(swing_a, 95)), "swing_max_deg": float(swing_a.max()),
            "rise_min_s": float(rise_a.min()), "rise_max_s": float(rise_a.max()), "rise_median_s": float(np.median(rise_a))}


#: References that test what docs/safety.md says of NAME_track: (label, x-axis pulses from 5 s).
MANOEUVRES: tuple[tuple[str, tuple[tuple[float, float, float], ...]], ...] = (
    ("0 -> 5 m/s", ((5.0, 0.0, 40.0),)),
    ("0 -> 40 m/s (clamped to 5)", ((40.0, 0.0, 40.0),)),
    ("0 -> 5, back to 0 after 0.5 s", ((5.0, 0.0, 0.5),)),
    ("0 -> 5, back to 0 after 1 s", ((5.0, 0.0, 1.0),)),
    ("0 -> 5, to -5 after 1 s (a 10 m/s change)", ((5.0, 0.0, 1.0), (-5.0, 1.0, 39.0))),
    ("0 -> 5, to -5 after 3 s", ((5.0, 0.0, 3.0), (-5.0, 3.0, 37.0))),
)


def manoeuvre_swings(code: Any, params: PlantParams) -> list[tuple[str, float]]:
    """Peak |theta_L| [deg] of ``NAME_track`` on each of :data:`MANOEUVRES` (nonlinear plant, limits on)."""
    track = CTrack.from_code(code)
    out = []
    for label, parts in MANOEUVRES:
        pulses = tuple(Pulse(axis=0, amplitude=a, start=5.0 + start, width=width) for a, start, width in parts)
        result = run_shaped(code, params, Scenario(name="manoeuvre", duration=45.0, pulses=pulses), track=track)
        out.append((label, float(np.abs(result.angles_deg[:, 1]).max())))
    return out


def format_shaped(pulses: list[ShapedPulse]) -> str:
    """A small table of :func:`shaped_metrics`."""
    lines = ["  axis  peak swing  rise 10-90  overshoot  residual 3 s / 5 s"]
    for q in pulses:
        lines.append(f"  {q.axis:4}  {q.peak_swing_deg:7.2f} deg  {q.rise_s:7.3f} s  {q.overshoot:7.4f} m/s"
                     f"  {q.residual_deg[0]:.3f} / {q.residual_deg[1]:.4f} deg")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m pygen.analysis.shaped [--config FILE] [--mc N] [--seed S]``: the shaper's figures.

    Designs the shaper of the config's ``[reference]`` (enabled or not), flies
    ``NAME_track`` of the generated C on the paper's pulses (nonlinear plant,
    force limits on) and, with ``--mc``, on N plants from the Monte Carlo ranges.
    """
    parser = argparse.ArgumentParser(prog="python -m pygen.analysis.shaped")
    parser.add_argument("--config", default=None)
    parser.add_argument("--mc", type=int, default=0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--manoeuvres", action="store_true",
                        help="also fly the references of docs/safety.md (a new reference mid-manoeuvre)")
    args = parser.parse_args(argv)
    cfg = with_shaper(load_config(args.config))
    design = run_design(cfg)
    spec = spec_from_design(design)
    code = generate(spec)
    print(f"shaper (linear model): {spec.shaper.predicted}")
    print(format_shaped(shaped_metrics(run_shaped(code, cfg.plant))))
    if args.mc > 0:
        print(f"Monte Carlo: {shaped_monte_carlo(code, cfg.plant, args.mc, args.seed)}")
    if args.manoeuvres:
        for label, swing in manoeuvre_swings(code, cfg.plant):
            print(f"  {label:45} peak swing {swing:6.2f} deg")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
