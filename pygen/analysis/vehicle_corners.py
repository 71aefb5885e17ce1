"""The sampled loop through the vehicle over the payload and vehicle ranges, at their corners.

What a user flashing the controller onto a quadrotor needs to know before the first flight, all
from the discrete controller through the ``[vehicle]`` inner loop (attitude loop, motor lag) with
the measurement delay taken exactly (:mod:`pygen.design.margins`):

- stability on every corner of payload (``m_L``, ``L``, ``d`` factor: the ``[reference]`` ranges,
  those of ``pygen report``) x vehicle (the ``[specs]`` ranges of attitude bandwidth, motor lag
  and delay; by default :data:`pygen.analysis.robustness.VEHICLE_RANGES`): 64 loops;
- at the configured vehicle, over the nominal payload and its 8 corners, per axis: the smallest
  extra delay that destabilises the loop (beyond the vehicle's own), the smallest disk phase
  margin and the slowest closed-loop decay ``-ln(max |z|) / dt`` (1/s);
- the velocity error at ``[specs] wind_at`` s (default 20: 15 s after) when a 1 N force starts
  pushing the airframe in x at 5 s (linear sampled loop, the force behind the attitude loop and
  undelayed), worst over those 9 payloads.
"""
from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np

from pygen.analysis.module_command import config_command
from pygen.core.config import DesignConfig
from pygen.core.linearise import LinearPlant, velocity_plant
from pygen.core.model import PlantParams
from pygen.core.ss import SS
from pygen.design.inner_loop import point_mass_input, with_inner_loop
from pygen.design.margins import block_loop, loop_margins, sampled_loop, sampled_plant, sampled_radius
from pygen.design.pipeline import run_design
from pygen.design.shaper import box_corners
from pygen.design.structure import plant_blocks

__all__ = ["CornerCheck", "check_corners", "wind_error", "format_check", "main"]

_NAMES = "xyz"


@dataclass(frozen=True)
class CornerCheck:
    """The loop through the vehicle at the corners of the ranges (see the module docstring).

    Attributes
    ----------
    stable_corners, corners : int
        Stable loops among the payload x vehicle corners, and how many there are.
    largest_radius : float
        Largest |z| over those corners.
    decay, extra_delay, disk_phase_deg : dict
        Axis name -> the worst value over the nominal payload and its corners, at the configured vehicle.
    wind_error : float
        |v_x| [m/s] at ``wind_at`` s when a 1 N x force starts at 5 s, worst over those payloads.
    worst : dict
        Figure name (e.g. ``"decay x"``) -> the payload it comes from.
    wind_at : float
        When the wind error is read [s].
    """

    stable_corners: int
    corners: int
    largest_radius: float
    decay: dict[str, float]
    extra_delay: dict[str, float]
    disk_phase_deg: dict[str, float]
    wind_error: float
    worst: dict[str, str]
    wind_at: float = 20.0


def _label(p: PlantParams, nominal: PlantParams) -> str:
    if p == nominal:
        return "nominal payload"
    return f"m_L {p.m_L:g} kg, L {p.L:g} m, d x{p.d / nominal.d:g}"


def _block_loops(plant: LinearPlant, Kd: SS):
    """(axes, sub-plant, sub-controller) per block the plant leaves decoupled."""
    return [(block.axes, *block_loop(plant, Kd, block)) for block in plant_blocks(plant)]


def wind_error(point: LinearPlant, vehicle, Kd: SS, dt: float, start: float = 5.0, at: float = 20.0) -> float:
    """|v_x| at ``at`` s for a 1 N x force on the airframe from ``start`` s (linear sampled loop).

    Parameters
    ----------
    point : LinearPlant
        The point-mass hover plant.
    vehicle : VehicleSpec
    Kd : SS
        The discrete controller.
    dt : float

    Returns
    -------
    float
    """
    veh = with_inner_loop(point, vehicle)
    axes, sub, Ks = next(b for b in _block_loops(veh, Kd) if 0 in b[0])
    block = next(b for b in plant_blocks(veh) if 0 in b.axes)
    push = point_mass_input(point, veh)[np.ix_(list(block.states), [0])]
    nu = sub.B.shape[1]
    pushed = LinearPlant(A=sub.A, B=np.hstack([sub.B, push]), C=sub.C, D=np.zeros((sub.C.shape[0], nu + 1)),
                         trim_force=np.zeros(nu + 1))
    Gd = sampled_plant(pushed, dt, np.concatenate([np.full(nu, vehicle.delay), [0.0]]))
    Acl = sampled_loop(SS(Gd.A, Gd.B[:, :nu], Gd.C, np.zeros((Gd.C.shape[0], nu))), Ks)
    b = np.concatenate([Gd.B[:, nu], np.zeros(Ks.nstates)])
    c = np.concatenate([Gd.C[axes.index(0)], np.zeros(Ks.nstates)])
    x = np.zeros(Acl.shape[0])
    for _ in range(int(round((at - start) / dt))):
        x = Acl @ x + b
    return abs(float(c @ x))


def check_corners(cfg: DesignConfig, Kd: SS, dt: float) -> CornerCheck:
    """The loop of ``Kd`` through ``cfg.vehicle`` at the corners of the payload and vehicle ranges.

    Parameters
    ----------
    cfg : DesignConfig
        Its plant is the nominal payload, ``[reference]`` gives the payload ranges, ``[vehicle]``
        the vehicle the margins and decay are measured at.
    Kd : SS
        The discrete controller.
    dt : float
        Its sample time [s].

    Returns
    -------
    CornerCheck
        Over the ``[specs]`` vehicle ranges, the wind error at ``[specs] wind_at``.
    """
    nominal, v = cfg.plant, cfg.vehicle
    r = cfg.reference
    corners = box_corners(nominal, r.m_L_range, r.L_range, r.d_factor_range)
    payloads = [nominal] + corners
    decay = {a: math.inf for a in _NAMES}
    extra = {a: math.inf for a in _NAMES}
    phase = {a: math.inf for a in _NAMES}
    worst: dict[str, str] = {}
    wind = 0.0

    def keep(table: dict[str, float], key: str, axis: str, value: float, label: str) -> None:
        if value < table[axis]:
            table[axis] = value
            worst[f"{key} {axis}"] = label

    for p in payloads:
        point = velocity_plant(p)
        veh = with_inner_loop(point, v)
        label = _label(p, nominal)
        for axes, sub, Ks in _block_loops(veh, Kd):
            rho = sampled_radius(sub, Ks, dt, v.delay)
            for a in axes:
                keep(decay, "decay", _NAMES[a], -math.log(rho) / dt if rho > 0 else math.inf, label)
        m = loop_margins(veh, Kd, dt, v.delay, inner_loop=True)
        for am in m.axes:
            keep(extra, "extra delay", am.axis, am.critical_delay, label)
            keep(phase, "disk phase", am.axis, am.disk_phase_margin_deg, label)
        if m.stable:
            wind = max(wind, wind_error(point, v, Kd, dt, at=cfg.specs.wind_at))
        else:
            wind = math.inf
    stable, largest = 0, 0.0
    sp = cfg.specs
    ranges = {"attitude_bandwidth": sp.attitude_bandwidth_range, "motor_tau": sp.motor_tau_range,
              "delay": sp.delay_range}
    for p in corners:
        point = velocity_plant(p)
        for bw, lag, delay in itertools.product(ranges["attitude_bandwidth"], ranges["motor_tau"], ranges["delay"]):
            vv = dataclasses.replace(v, attitude_bandwidth=bw, motor_tau=lag, delay=delay)
            rho = max(sampled_radius(sub, Ks, dt, delay) for _, sub, Ks in _block_loops(with_inner_loop(point, vv), Kd))
            largest = max(largest, rho)
            stable += rho < 1.0
    n = len(corners) * 8
    return CornerCheck(stable, n, largest, decay, extra, phase, wind, worst, sp.wind_at)


def format_check(c: CornerCheck) -> str:
    """The check as ``pygen design`` style lines."""
    lines = [f"through the vehicle over the ranges: stable on {c.stable_corners} of {c.corners} payload x vehicle "
             f"corners (largest |z| {c.largest_radius:.6f})",
             "at the configured vehicle, worst over the nominal payload and its 8 corners:"]
    for a in _NAMES:
        lines.append(f"  {a}  extra delay {c.extra_delay[a] * 1e3:.1f} ms ({c.worst[f'extra delay {a}']}) | "
                     f"disk phase {c.disk_phase_deg[a]:.1f} deg ({c.worst[f'disk phase {a}']}) | "
                     f"decay {c.decay[a]:.3f} /s ({c.worst[f'decay {a}']})")
    lines.append(f"  1 N in x from 5 s: |v_x| at {c.wind_at:g} s {c.wind_error:.3g} m/s (worst payload)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m pygen.analysis.vehicle_corners [--config F]``: design, then print the check."""
    def work(cfg: DesignConfig, args: argparse.Namespace) -> str:
        d = run_design(cfg)
        return format_check(check_corners(cfg, d.discrete.sys, d.discrete.dt))

    return config_command("pygen.analysis.vehicle_corners", argv, work)


if __name__ == "__main__":
    raise SystemExit(main())
