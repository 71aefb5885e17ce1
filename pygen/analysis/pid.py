"""The per-axis PID baseline behind the same vehicle, tuned for the worst payload corner.

What a flight-stack user would fly instead of the H-infinity design: per axis

    u = kp e + ki int e + kd d/dt (e filtered by 1 / (tf s + 1)),   e = r - v,

as one continuous state-space per axis (integrator and derivative-filter states), sampled by a
zero-order hold at the controller's dt, so it goes through exactly the checks of
:mod:`pygen.analysis.vehicle_corners` (the ``[vehicle]`` inner loop, the exact measurement
delay, the payload and vehicle corners) beside the H-infinity design. Anti-windup does not
enter these linear checks (the loop never saturates in them); a flown PID would clamp the
integrator at the force limit as ``NAME_step`` does.

:func:`tune_pid` maximises the slowest closed-loop decay over the nominal payload and its 8
corners at the configured vehicle, per axis, subject to a floor on the extra delay margin
(beyond the vehicle's own delay) and on the disk phase margin at every one of those payloads:
Nelder-Mead on the logarithms of ``(kp, ki, kd)`` from a stated start, ``tf`` fixed, a
constraint broken costing more than any decay gains. ``python -m pygen.analysis.pid [--config F]``
tunes x (y is its mirror) and z, then prints the corner check of the PID and of the H-infinity
design side by side.
"""
from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm
from scipy.optimize import minimize

from pygen.analysis.vehicle_corners import CornerCheck, check_corners
from pygen.analysis.module_command import config_command
from pygen.core.config import DesignConfig
from pygen.core.linearise import velocity_plant
from pygen.core.ss import SS
from pygen.design.inner_loop import with_inner_loop
from pygen.design.margins import block_loop, loop_margins, sampled_radius
from pygen.design.pipeline import run_design
from pygen.design.shaper import box_corners
from pygen.design.structure import plant_blocks

__all__ = ["PidGains", "PidTuning", "TUNED", "DELAY_FLOOR", "PHASE_FLOOR_DEG", "pid_controller", "axis_figures",
           "tune_pid", "stored_tunings", "comparison", "format_comparison"]

#: Floors of the tuning: extra delay margin [s] and disk phase margin [deg] per axis at every payload.
DELAY_FLOOR = {"x": 0.25, "z": 0.10}
PHASE_FLOOR_DEG = 30.0
_START = {"x": (6.12, 8.74, 1.67), "z": (20.0, 20.0, 1.0)}  # kp [N s/m], ki [N/m], kd [N s^2/m]
_TF = 0.05  # s, derivative filter


@dataclass(frozen=True)
class PidGains:
    """One axis's PID: force [N] per velocity error [m/s]."""

    kp: float
    ki: float
    kd: float
    tf: float = _TF  # s, derivative filter time constant


@dataclass(frozen=True)
class PidTuning:
    """What :func:`tune_pid` found for one axis."""

    axis: str
    gains: PidGains
    decay: float  # 1/s, slowest over the payloads
    extra_delay: float  # s, smallest over the payloads
    disk_phase_deg: float  # smallest over the payloads
    evaluations: int


#: What ``python -m pygen.analysis.pid --config docs/quadrotor.toml --tune`` found (x also flies y);
#: the command without ``--tune`` prints the comparison for these, and the tests check that they
#: keep the floors and that no 3 % step of one gain raises the decay while keeping them.
TUNED = {"x": PidGains(6.712, 10.08, 1.764), "z": PidGains(22.93, 61.10, 0.05400)}


def pid_controller(gains: tuple[PidGains, PidGains, PidGains], dt: float) -> SS:
    """The three per-axis PIDs as one discrete controller ``e -> u`` (ZOH at ``dt``), diagonal."""
    n = 2 * len(gains)
    A, B = np.zeros((n, n)), np.zeros((n, len(gains)))
    C, D = np.zeros((len(gains), n)), np.zeros((len(gains), len(gains)))
    for a, g in enumerate(gains):
        i, f = 2 * a, 2 * a + 1  # integrator, derivative filter
        A[f, f] = -1.0 / g.tf
        B[i, a], B[f, a] = 1.0, 1.0 / g.tf
        C[a, i], C[a, f] = g.ki, -g.kd / g.tf
        D[a, a] = g.kp + g.kd / g.tf
    M = np.zeros((n + len(gains), n + len(gains)))
    M[:n, :n], M[:n, n:] = A * dt, B * dt
    E = expm(M)
    return SS(E[:n, :n], E[:n, n:], C, D)


def axis_figures(cfg: DesignConfig, Kd: SS, dt: float, axis: int) -> tuple[float, float, float]:
    """(slowest decay [1/s], smallest extra delay [s], smallest disk phase [deg]) of ``axis``'s
    block over the nominal payload and its 8 corners at ``cfg.vehicle``; decay ``-inf`` when a
    loop is unstable."""
    r, v = cfg.reference, cfg.vehicle
    decay, delay, phase = math.inf, math.inf, math.inf
    for p in [cfg.plant] + box_corners(cfg.plant, r.m_L_range, r.L_range, r.d_factor_range):
        veh = with_inner_loop(velocity_plant(p), v)
        block = next(b for b in plant_blocks(veh) if axis in b.axes)
        sub, Ks = block_loop(veh, Kd, block)
        rho = sampled_radius(sub, Ks, dt, v.delay)
        if rho >= 1.0:
            return -math.inf, 0.0, 0.0
        decay = min(decay, -math.log(rho) / dt)
        m = loop_margins(sub, Ks, dt, v.delay, inner_loop=True, axes=(block.axes.index(axis),)).axes[0]
        delay, phase = min(delay, m.critical_delay), min(phase, m.disk_phase_margin_deg)
    return decay, delay, phase


def tune_pid(cfg: DesignConfig, axis: str = "x", start: tuple[float, float, float] | None = None,
             max_evaluations: int = 240) -> PidTuning:
    """Maximise the slowest decay of ``axis`` (``x`` or ``z``; y mirrors x) over the payloads,
    keeping :data:`DELAY_FLOOR` and :data:`PHASE_FLOOR_DEG` (see the module)."""
    dt = cfg.discretisation.dt
    index = "xyz".index(axis)
    floor = DELAY_FLOOR[axis]
    seen: dict[tuple[float, ...], float] = {}

    def gains_of(z: np.ndarray) -> PidGains:
        kp, ki, kd = np.exp(z)
        return PidGains(float(kp), float(ki), float(kd))

    def cost(z: np.ndarray) -> float:
        key = tuple(np.round(z, 12))
        if key not in seen:
            g = gains_of(z)
            decay, delay, phase = axis_figures(cfg, pid_controller((g, g, g), dt), dt, index)
            broken = max(0.0, floor - delay) / floor + max(0.0, PHASE_FLOOR_DEG - phase) / PHASE_FLOOR_DEG
            seen[key] = (10.0 * (1.0 + broken) if broken > 0 or decay == -math.inf else 0.0) - decay
        return seen[key]

    z0 = np.log(np.asarray(start or _START[axis], dtype=float))
    res = minimize(cost, z0, method="Nelder-Mead",
                   options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-5, "initial_simplex":
                            np.vstack([z0, z0 + np.diag([0.3, 0.3, 0.3])])})
    g = gains_of(res.x)
    decay, delay, phase = axis_figures(cfg, pid_controller((g, g, g), dt), dt, index)
    return PidTuning(axis, g, decay, delay, phase, len(seen))


def stored_tunings(cfg: DesignConfig) -> tuple[PidTuning, PidTuning]:
    """:data:`TUNED` measured for ``cfg`` as :func:`tune_pid` reports its result (0 evaluations)."""
    dt = cfg.discretisation.dt
    out = []
    for axis in ("x", "z"):
        g = TUNED[axis]
        out.append(PidTuning(axis, g, *axis_figures(cfg, pid_controller((g, g, g), dt), dt, "xyz".index(axis)), 0))
    return out[0], out[1]


def comparison(cfg: DesignConfig, Kd: SS, dt: float, tunings: tuple[PidTuning, PidTuning]) -> str:
    """The corner checks of the PID of ``tunings`` and of ``Kd``, side by side."""
    gains = (tunings[0].gains, tunings[0].gains, tunings[1].gains)
    return format_comparison(check_corners(cfg, pid_controller(gains, dt), dt), check_corners(cfg, Kd, dt), tunings)


def format_comparison(pid: CornerCheck, hinf: CornerCheck, tunings: tuple[PidTuning, PidTuning]) -> str:
    """The corner check of the PID beside the H-infinity design's, per axis."""
    lines = ["PID gains (tuned for the slowest decay over the payloads; floors: extra delay "
             f"{DELAY_FLOOR['x'] * 1e3:g} ms x/y, {DELAY_FLOOR['z'] * 1e3:g} ms z; disk phase {PHASE_FLOOR_DEG:g} deg):"]
    for t in tunings:
        g = t.gains
        lines.append(f"  {t.axis}{'/y' if t.axis == 'x' else ''}  kp {g.kp:.4g}  ki {g.ki:.4g}  kd {g.kd:.4g}  "
                     f"tf {g.tf:g} s" + (f"  ({t.evaluations} evaluations)" if t.evaluations else ""))
    lines.append("through the vehicle, worst over the nominal payload and its 8 corners:  H-infinity | PID")
    for a in "xyz":
        lines.append(f"  {a}  decay {hinf.decay[a]:.3f} | {pid.decay[a]:.3f} /s   extra delay "
                     f"{hinf.extra_delay[a] * 1e3:.1f} | {pid.extra_delay[a] * 1e3:.1f} ms   disk phase "
                     f"{hinf.disk_phase_deg[a]:.1f} | {pid.disk_phase_deg[a]:.1f} deg")
    lines.append(f"  1 N in x from 5 s, |v_x| at 20 s: {hinf.wind_error:.3g} | {pid.wind_error:.3g} m/s")
    lines.append(f"  stable payload x vehicle corners: {hinf.stable_corners} | {pid.stable_corners} of {hinf.corners}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m pygen.analysis.pid [--config F] [--tune]``: PID beside H-infinity (``--tune``:
    search the gains first, a few minutes; else :data:`TUNED`)."""
    def work(cfg: DesignConfig, args: argparse.Namespace) -> str:
        d = run_design(cfg)
        tunings = (tune_pid(cfg, "x"), tune_pid(cfg, "z")) if args.tune else stored_tunings(cfg)
        return comparison(cfg, d.discrete.sys, d.discrete.dt, tunings)

    def tune_flag(p: argparse.ArgumentParser) -> None:
        p.add_argument("--tune", action="store_true", help="search the gains for this config (else: TUNED)")

    return config_command("pygen.analysis.pid", argv, work, add_arguments=tune_flag)


if __name__ == "__main__":
    raise SystemExit(main())
