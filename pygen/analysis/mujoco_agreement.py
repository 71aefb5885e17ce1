"""How far MuJoCo's rigid-body quadrotor and pygen's own models agree: the three checks of ``docs/mujoco.md``.

1. :func:`fast_vehicle_agreement`: the default design's C on the paper scenario,
   through MuJoCo with the attitude loop and rotors made fast (:data:`FAST_VEHICLE`:
   200 rad/s, 1 ms rotors, no delay, an agile airframe whose rate and torque limits do
   not bind; MuJoCo at 0.5 ms), against pygen's point-mass nonlinear plant (the force at once), and
   against pygen's ``[vehicle]`` model with the same fast values.
2. :func:`tilt_agreement`: MuJoCo's tilt response to a 5 deg step of the pitch
   set-point against the ``[vehicle]`` model's second-order step (scipy), rise 10-90 %
   and overshoot.
3. :func:`design_agreement`: the report's inner-loop design with the ``robust``
   shaper (:func:`pygen.analysis.report.vehicle.inner_loop_config`), ``NAME_track``
   through MuJoCo with the default vehicle against pygen's nonlinear plant through its
   ``[vehicle]`` quadrotor model: the swing, rise, overshoot and residual swing of the
   paper pulses, and the wind error (``gust``: ``|v_x|`` at 20 s).

``python -m pygen.analysis.mujoco_agreement [--config FILE]`` prints them all
(``tests/test_mujoco.py`` checks them and the figures ``docs/mujoco.md`` and the
README quote).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from dataclasses import dataclass

import numpy as np
from scipy import signal

from host_sim.metrics import compute_metrics
from host_sim.mujoco_sim.flight import CSetpoint, fly, tilt_step
from host_sim.plant_fast import nonlinear_plant
from host_sim.scenarios import get_scenario, scenario_signals
from host_sim.controllers import CController
from host_sim.simulate import simulate
from host_sim.track import CTrack, TrackAdapter
from pygen.analysis.lqr import rise_time
from pygen.analysis.module_command import config_command
from pygen.analysis.mujoco_flight import mujoco_vehicle
from pygen.analysis.report.vehicle import inner_loop_config
from pygen.analysis.shaped import ShapedPulse, shaped_metrics, with_shaper
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import REFERENCE_PRESETS, DesignConfig, VehicleSpec
from pygen.design.pipeline import run_design

__all__ = ["FAST_VEHICLE", "FAST_TIMESTEP", "TILT_STEP_DEG", "WIND_AT", "FastAgreement", "TiltAgreement", "DesignAgreement",
           "fast_vehicle_agreement", "tilt_agreement", "design_agreement", "robust_inner_loop_config",
           "format_agreement", "main"]

#: ``[vehicle]`` values that make the vehicle fast: the issue's (200 rad/s, 1 ms rotors, no delay), and an
#: airframe agile enough for them (1/30 of the default inertia, no rate limit that binds): with the default
#: 0.03 kg m^2 and 220 deg/s the tilt is limited by torque and rate, not by the attitude loop.
FAST_VEHICLE = {"model": "quadrotor", "attitude_bandwidth": 200.0, "motor_tau": 0.001, "delay": 0.0,
                "inertia": (0.001, 0.001, 0.002), "max_rate_deg": 3600.0}
#: MuJoCo's step [s] of check 1: 1 ms rotors put the rate loop's extra pole at 716 rad/s (``kd >= 0``),
#: which a rate loop run once a 1 ms step does not realise; at 0.5 ms it does (the issue: "1 ms or finer").
FAST_TIMESTEP = 5e-4
#: The tilt step [deg].
TILT_STEP_DEG = 5.0
#: s: when the gust scenario's wind error is read (1 N in x from 5 s).
WIND_AT = 20.0


@dataclass(frozen=True)
class FastAgreement:
    """Check 1: per load angle the peak and RMS [deg] of MuJoCo and of the point-mass plant; the pulse
    overshoots [m/s] of both; the largest velocity difference [m/s] between MuJoCo and the point
    mass, between pygen's fast ``[vehicle]`` model and the point mass, and between MuJoCo and that model."""

    peak_deg: tuple[tuple[float, float], tuple[float, float]]
    rms_deg: tuple[tuple[float, float], tuple[float, float]]
    overshoot: tuple[tuple[float, float], ...]
    max_dv: float
    max_dv_model: float
    max_dv_mujoco_model: float


@dataclass(frozen=True)
class TiltAgreement:
    """Check 2: rise [s] and overshoot (fraction) of MuJoCo's tilt step and of the ``[vehicle]`` model."""

    rise: tuple[float, float]
    overshoot: tuple[float, float]


@dataclass(frozen=True)
class DesignAgreement:
    """Check 3: the shaped pulses (x, y) through MuJoCo and pygen's vehicle model, and the wind error."""

    mujoco: tuple[ShapedPulse, ...]
    own: tuple[ShapedPulse, ...]
    wind_error: tuple[float, float]  # m/s, |v_x| at WIND_AT of the gust scenario: MuJoCo, pygen


def fast_vehicle_agreement(cfg: DesignConfig) -> FastAgreement:
    """Check 1 on ``cfg``'s design (see the module docstring), MuJoCo at :data:`FAST_TIMESTEP`.

    The same C also flies pygen's own ``[vehicle]`` quadrotor model with the fast values:
    its largest velocity difference from the point mass is what a 200 rad/s attitude loop
    costs by itself (the force arrives ``2 zeta / wn`` late), whatever integrates it.
    """
    design = run_design(cfg)
    code = generate(spec_from_design(design, name=cfg.target.name))
    sc = get_scenario("paper")
    fast = dataclasses.replace(cfg, vehicle=dataclasses.replace(cfg.vehicle, **FAST_VEHICLE))
    mj = fly(CController.from_code(code), CSetpoint.from_code(code), mujoco_vehicle(fast, FAST_TIMESTEP), sc)
    own = simulate(CController.from_code(code), nonlinear_plant(cfg.plant), sc)
    model = simulate(CController.from_code(code), nonlinear_plant(cfg.plant, fast.vehicle), sc)
    m1, m2 = compute_metrics(mj, cfg.plant), compute_metrics(own, cfg.plant)
    return FastAgreement(
        peak_deg=tuple((a.peak_deg, b.peak_deg) for a, b in zip(m1.angles, m2.angles)),
        rms_deg=tuple((a.rms_deg, b.rms_deg) for a, b in zip(m1.angles, m2.angles)),
        overshoot=tuple((a.overshoot, b.overshoot) for a, b in zip(m1.pulses, m2.pulses)),
        max_dv=float(np.max(np.abs(mj.velocity - own.velocity))),
        max_dv_model=float(np.max(np.abs(model.velocity - own.velocity))),
        max_dv_mujoco_model=float(np.max(np.abs(mj.velocity - model.velocity))))


def _step_figures(t: np.ndarray, y: np.ndarray, final: float) -> tuple[float, float]:
    return rise_time(t, y, 0.0, final), float(np.max(y) / final - 1.0)


def tilt_agreement(cfg: DesignConfig, duration: float = 4.0) -> TiltAgreement:
    """Check 2 on ``cfg``'s ``[vehicle]`` (attitude_order 2)."""
    v: VehicleSpec = cfg.vehicle
    step = math.radians(TILT_STEP_DEG)
    t, pitch = tilt_step(mujoco_vehicle(cfg), step, duration)
    wn, zeta = v.attitude_bandwidth, v.attitude_damping
    if v.attitude_order == 2:
        model = signal.lti([wn * wn], [1.0, 2.0 * zeta * wn, wn * wn])
    else:
        model = signal.lti([wn], [1.0, wn])
    _, y = signal.step(model, T=t)
    (r1, o1), (r2, o2) = _step_figures(t, pitch, step), _step_figures(t, y * step, step)
    return TiltAgreement(rise=(r1, r2), overshoot=(o1, o2))


def robust_inner_loop_config(cfg: DesignConfig) -> DesignConfig:
    """The report's inner-loop design of ``cfg`` with the ``robust`` shaper enabled."""
    c = inner_loop_config(cfg)
    ref = dataclasses.replace(c.reference, preset="robust", **REFERENCE_PRESETS["robust"])
    return with_shaper(dataclasses.replace(c, reference=ref))


def design_agreement(cfg: DesignConfig) -> DesignAgreement:
    """Check 3 on :func:`robust_inner_loop_config` of ``cfg``."""
    c = robust_inner_loop_config(cfg)
    design = run_design(c)
    code = generate(spec_from_design(design, name=c.target.name))
    setpoint = CSetpoint.from_code(code)
    vehicle = dataclasses.replace(c.vehicle, model="quadrotor")
    dt = float(code.manifest.dt)
    runs = {}
    for name in ("paper", "gust"):
        sc = get_scenario(name)
        sig = scenario_signals(sc, dt)
        pair = []
        for engine in ("mujoco", "pygen"):
            track = TrackAdapter(CTrack.from_code(code), sig.reference, dt)
            track.reset()
            pair.append(fly(track, setpoint, mujoco_vehicle(c), sc, signals=sig) if engine == "mujoco"
                        else simulate(track, nonlinear_plant(c.plant, vehicle), sc, signals=sig))
        runs[name] = pair
    k = int(round(WIND_AT / dt))
    wind = tuple(abs(float(r.velocity[k, 0])) for r in runs["gust"])
    return DesignAgreement(mujoco=tuple(shaped_metrics(runs["paper"][0])), own=tuple(shaped_metrics(runs["paper"][1])),
                           wind_error=(wind[0], wind[1]))


def format_agreement(fast: FastAgreement, tilt: TiltAgreement, design: DesignAgreement) -> str:
    """The three checks as the table ``python -m pygen.analysis.mujoco_agreement`` prints (MuJoCo | pygen)."""
    lines = ["MuJoCo vs pygen's own models (MuJoCo | pygen)",
             "1. fast vehicle, default design, paper scenario, vs the point-mass plant:"]
    for name, (pk, rms) in zip(("phi_L", "theta_L"), zip(fast.peak_deg, fast.rms_deg)):
        lines.append(f"  {name:<8} peak {pk[0]:.3f} | {pk[1]:.3f} deg, RMS {rms[0]:.3f} | {rms[1]:.3f} deg")
    for axis, (a, b) in zip("zxy", fast.overshoot):
        lines.append(f"  v{axis} overshoot {a:.4f} | {b:.4f} m/s")
    lines.append(f"  max |dv| {fast.max_dv:.4f} m/s; pygen's [vehicle] model with the same fast values vs the "
                 f"point mass {fast.max_dv_model:.4f} m/s, MuJoCo vs that model {fast.max_dv_mujoco_model:.4f} m/s")
    lines.append(f"2. tilt step {TILT_STEP_DEG:g} deg, default vehicle, vs the [vehicle] model:")
    lines.append(f"  rise {tilt.rise[0]:.3f} | {tilt.rise[1]:.3f} s, overshoot {100 * tilt.overshoot[0]:.2f} | "
                 f"{100 * tilt.overshoot[1]:.2f} %")
    lines.append("3. inner-loop design, robust shaper, default vehicle, vs pygen's vehicle model:")
    for a, b in zip(design.mujoco, design.own):
        lines.append(f"  {a.axis}: peak swing {a.peak_swing_deg:.2f} | {b.peak_swing_deg:.2f} deg, rise "
                     f"{a.rise_s:.3f} | {b.rise_s:.3f} s, overshoot {a.overshoot:.3f} | {b.overshoot:.3f} m/s, "
                     f"residual {a.residual_deg[0]:.2f} | {b.residual_deg[0]:.2f} deg")
    lines.append(f"  wind error at {WIND_AT:g} s {design.wind_error[0]:.2e} | {design.wind_error[1]:.2e} m/s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Print the three checks for ``--config`` (default: pygen's default design)."""
    def work(cfg: DesignConfig, args: argparse.Namespace) -> str:
        return format_agreement(fast_vehicle_agreement(cfg), tilt_agreement(cfg), design_agreement(cfg))

    return config_command("pygen.analysis.mujoco_agreement", argv, work, description=__doc__.split("\n")[0])


if __name__ == "__main__":
    sys.exit(main())
