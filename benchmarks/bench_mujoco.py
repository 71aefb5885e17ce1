"""The 60 s paper scenario through MuJoCo (1 ms steps) against pygen's own C plant, in one run.

Run as ``python benchmarks/bench_mujoco.py [--repeats N]`` (prints; not a test). The
default design's generated C flies the paper scenario (60 s, controller period 10 ms):

- through MuJoCo: :func:`host_sim.mujoco_sim.flight.fly`, 60,000 MuJoCo steps of 1 ms with the
  attitude controller and mixer in C between ``mj_step1`` and ``mj_step2``;
- through pygen's own C plant (the baseline): :func:`host_sim.simulate.simulate`, the Kane
  model through the ``[vehicle]`` quadrotor model, RK4 at 1 ms, the loop in C.

Each is timed as the best of ``--repeats`` runs of the loop itself (the design, the C
build and the MuJoCo model compile are done once before). It prints the real-time factor
(simulated seconds per wall second) of both and their ratio; the issue's target for
MuJoCo is at least 50x real time.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from host_sim.mujoco_sim.flight import CSetpoint, MujocoVehicle, fly  # noqa: E402
from host_sim.plant_fast import nonlinear_plant  # noqa: E402
from host_sim.scenarios import get_scenario, scenario_signals  # noqa: E402
from host_sim.controllers import CController  # noqa: E402
from host_sim.simulate import simulate  # noqa: E402
from pygen.codegen.render import generate  # noqa: E402
from pygen.codegen.spec import spec_from_design  # noqa: E402
from pygen.core.config import load_config  # noqa: E402
from pygen.design.pipeline import run_design  # noqa: E402

TARGET = 50.0


def main(argv: list[str] | None = None) -> int:
    """Time both engines and print the real-time factors."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    cfg = load_config()
    code = generate(spec_from_design(run_design(cfg), name=cfg.target.name))
    scenario = get_scenario("paper")
    signals = scenario_signals(scenario, cfg.discretisation.dt)
    vehicle = dataclasses.replace(cfg.vehicle, model="quadrotor")
    setpoint = CSetpoint.from_code(code)
    mj_vehicle = MujocoVehicle(cfg.plant, vehicle, cfg.limits)
    own_plant = nonlinear_plant(cfg.plant, vehicle)
    mj_best = own_best = float("inf")
    for _ in range(max(1, args.repeats)):
        mj = fly(CController.from_code(code), setpoint, mj_vehicle, scenario, signals=signals)
        own = simulate(CController.from_code(code), own_plant, scenario, signals=signals)
        mj_best, own_best = min(mj_best, mj.seconds), min(own_best, own.seconds)
    rt_mj, rt_own = scenario.duration / mj_best, scenario.duration / own_best
    print(f"paper scenario, {scenario.duration:g} s, controller period {cfg.discretisation.dt:g} s, "
          f"best of {args.repeats}")
    print(f"  MuJoCo ({mj.substeps} steps of {mj_vehicle.timestep * 1e3:g} ms per period) "
          f"{mj_best:8.3f} s  {rt_mj:8.1f}x real time (target >= {TARGET:g}x: {'met' if rt_mj >= TARGET else 'NOT met'})")
    print(f"  pygen's C plant (RK4, {own.substeps} steps per period) {own_best:8.3f} s  {rt_own:8.1f}x real time")
    print(f"  MuJoCo / pygen's C plant: {mj_best / own_best:.1f}x the wall time")
    return 0


if __name__ == "__main__":
    sys.exit(main())
