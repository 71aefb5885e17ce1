"""Anti-windup comparison on the ``saturation`` scenario: ``python -m pygen.analysis.antiwindup``.

Runs the generated C on the nonlinear plant with ``limits.anti_windup`` set to
``conditional`` and to ``none``, for both synthesis formulations, and prints
overshoot, 2 % settling and how long the force limit stayed active.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import config_from_dict
from pygen.design.pipeline import run_design
from pygen.core.model import PlantParams

from host_sim.metrics import compute_metrics
from host_sim.plant_fast import nonlinear_plant
from host_sim.reference import STATUS
from host_sim.scenarios import get_scenario
from host_sim.controllers import CController
from host_sim.simulate import simulate

__all__ = ["AntiWindupRun", "saturation_run", "main"]


@dataclass(frozen=True)
class AntiWindupRun:
    """One flight of the ``saturation`` scenario and what its force limit did."""

    formulation: str
    anti_windup: str
    overshoot: float  # m/s above the 12 m/s reference
    settling_time: float | None  # s after the rising edge, 2 % band
    longest_saturation: float  # s, longest unbroken run of NAME_SATURATED
    final_error: float  # m/s at the end of the run


def saturation_run(formulation: str, anti_windup: str, dt: float = 0.01) -> AntiWindupRun:
    """Design with ``formulation`` and ``anti_windup``, fly the ``saturation`` scenario.

    Parameters
    ----------
    formulation : str
        ``synthesis.formulation`` (``paper`` or ``disturbance``).
    anti_windup : str
        ``limits.anti_windup`` (``conditional`` or ``none``).
    dt : float
        Controller period [s].

    Returns
    -------
    AntiWindupRun
        Overshoot and settling of the vx pulse, the longest saturated stretch
        and the final error (generated C, nonlinear plant).
    """
    cfg = config_from_dict({
        "synthesis": {"formulation": formulation},
        "limits": {"anti_windup": anti_windup},
        "discretisation": {"dt": dt},
    })
    code = generate(spec_from_design(run_design(cfg)))
    res = simulate(CController.from_code(code), nonlinear_plant(PlantParams()), get_scenario("saturation"))
    saturated = np.r_[0, (res.status == STATUS["SATURATED"]).astype(int), 0]
    edges = np.flatnonzero(np.diff(saturated))
    longest = float((edges[1::2] - edges[::2]).max() * res.dt) if len(edges) else 0.0
    m = compute_metrics(res)
    pulse = m.pulses[0]
    return AntiWindupRun(formulation, anti_windup, pulse.overshoot, pulse.settling_time, longest, m.axes[0].final_error)


def main() -> None:
    """Print the table for both formulations, anti-windup on and off."""
    print("saturation scenario: 12 m/s vx pulse 5-35 s against an 8 N head wind; nonlinear plant, C controller")
    print(f"{'formulation':<12} {'anti-windup':<12} {'overshoot [m/s]':>15} {'settling 2% [s]':>15} "
          f"{'longest sat [s]':>15} {'final |e| [m/s]':>15}")
    for formulation in ("paper", "disturbance"):
        for aw in ("conditional", "none"):
            r = saturation_run(formulation, aw)
            settle = "never" if r.settling_time is None else f"{r.settling_time:.2f}"
            print(f"{formulation:<12} {aw:<12} {r.overshoot:15.3f} {settle:>15} {r.longest_saturation:15.2f} {r.final_error:15.4f}")


if __name__ == "__main__":
    main()
