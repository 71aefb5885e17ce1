"""The vehicle between the force command and the airframe, and the loop's sensor.

Independent references: a numpy twin of the quadrotor written here from its
definition (thrust along the body axis, Z-Y-X Euler angles, attitude and motor
lags) over :func:`pygen.core.model.state_derivative`; the ideal loop for the
limits; the recorded true states for the sensor's delay and hold.
"""
import dataclasses
import functools
import json
import math

import numpy as np
import pytest

from host_sim.plant_fast import load_plant_module, nonlinear_plant
from host_sim.scenarios import Pulse, Scenario, Wind, get_scenario, scenario_signals, sensor_noise
from host_sim.controllers import CController, Float64Controller
from host_sim.simulate import simulate
from pygen.cli.main import main
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import VehicleSpec, config_from_dict
from pygen.core.model import PlantParams, state_derivative
from pygen.design.pipeline import run_design
from pygen.analysis.report.vehicle import INNER_LOOP_W_BS_XY, inner_loop_config, quadrotor
from pygen.analysis.robustness import QUADROTOR_SUBSTEPS
from pygen.core.config import load_config

PARAMS = PlantParams()
DT = 0.01
PROBE = Scenario(name="probe", duration=4.0, pulses=(Pulse(0, 2.0, 0.2, 2.0), Pulse(1, -1.0, 0.5, 1.5),
                                                     Pulse(2, 0.5, 0.3, 1.0)), wind=Wind(), seed=3)


@functools.lru_cache(maxsize=None)
def _code():
    return generate(spec_from_design(run_design(config_from_dict({"discretisation": {"dt": DT}}))))


def _quad(**kw):
    base = dict(model="quadrotor", attitude_order=2, attitude_bandwidth=8.0, attitude_damping=0.7,
                motor_tau=0.03, delay=0.0, noise=0.0, measurement_rate=0.0)
    base.update(kw)
    return VehicleSpec(**base)


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


# ---------------------------------------------------------------- the ideal vehicle


def test_ideal_vehicle_ignores_the_quadrotor_settings_bit_for_bit():
    """The ideal model is today's loop whatever the other [vehicle] keys say."""
    sc = dataclasses.replace(get_scenario("wind"), delay_periods=2, duration=10.0)
    today = simulate(CController.from_code(_code()), nonlinear_plant(PARAMS), sc)
    ideal = VehicleSpec(model="ideal", attitude_order=1, attitude_bandwidth=3.0, motor_tau=0.5, delay=0.3,
                        noise=1.0, measurement_rate=7.0)
    other = simulate(CController.from_code(_code()), nonlinear_plant(PARAMS, ideal), sc)
    for field in ("state", "force"):
        assert np.array_equal(_bits(getattr(today, field)), _bits(getattr(other, field))), field
    assert other.plant == "nonlinear" and not other.vehicle_state.any()


# ---------------------------------------------------------------- the quadrotor against a numpy twin


def _setpoint(f):
    t = float(np.linalg.norm(f))
    if t == 0.0:
        return 0.0, 0.0, 0.0
    return math.asin(max(-1.0, min(1.0, f[1] / t))), math.atan2(-f[0], -f[2]), t


def _airframe_force(v):
    roll, pitch, thrust = v[0], v[1], v[4]
    body_z = np.array([math.cos(roll) * math.sin(pitch), -math.sin(roll), math.cos(roll) * math.cos(pitch)])
    return -thrust * body_z


def _vehicle_rate(q, v, sp):
    dv = np.zeros(5)
    for i in range(2):
        if q.attitude_order == 1:
            dv[i] = q.attitude_bandwidth * (sp[i] - v[i])
        else:
            w, z = q.attitude_bandwidth, q.attitude_damping
            dv[i] = v[2 + i]
            dv[2 + i] = w * w * (sp[i] - v[i]) - 2 * z * w * v[2 + i]
    dv[4] = (sp[2] - v[4]) / q.motor_tau if q.motor_tau > 0 else 0.0
    return dv


def _numpy_loop(controller, q, signals, nsub):
    """The closed loop with the quadrotor, written out from the definitions (no delay, no hold)."""
    s, v = np.zeros(10), np.array([0, 0, 0, 0, (PARAMS.m_c + PARAMS.m_L) * PARAMS.g])
    h = signals.dt / nsub

    def rate(z, sp, fe):
        return np.r_[state_derivative(z[:10], _airframe_force(z[10:]), PARAMS, fe), _vehicle_rate(q, z[10:], sp)]

    xs, vs = [], []
    for k in range(signals.n):
        e = signals.reference[k] - (s[5:8] + signals.noise[k])
        u = np.asarray(controller.step(e), dtype=float)
        xs.append(s.copy()), vs.append(v.copy())
        sp = _setpoint(u)
        if q.motor_tau == 0:
            v[4] = sp[2]
        z = np.r_[s, v]
        for _ in range(nsub):
            k1 = rate(z, sp, signals.f_env[k])
            k2 = rate(z + 0.5 * h * k1, sp, signals.f_env[k])
            k3 = rate(z + 0.5 * h * k2, sp, signals.f_env[k])
            k4 = rate(z + h * k3, sp, signals.f_env[k])
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        s, v = z[:10], z[10:]
    return np.array(xs), np.array(vs)


@pytest.mark.parametrize("order, tau", [(2, 0.03), (1, 0.0)])
def test_quadrotor_loop_matches_a_numpy_twin(order, tau):
    q = _quad(attitude_order=order, motor_tau=tau)
    signals = scenario_signals(PROBE, DT)
    res = simulate(Float64Controller.from_code(_code()), nonlinear_plant(PARAMS, q), PROBE, substeps=4)
    xs, vs = _numpy_loop(Float64Controller.from_code(_code()), q, signals, 4)
    np.testing.assert_allclose(res.state, xs, rtol=0, atol=1e-9 * np.abs(xs).max())
    np.testing.assert_allclose(res.vehicle_state, vs, rtol=0, atol=1e-9 * np.abs(vs).max())
    assert np.abs(res.vehicle_state[:, :2]).max() > 0.05  # the vehicle did tilt
    assert res.plant == "nonlinear, quadrotor"


def test_setpoint_and_airframe_force_round_trip():
    """The force rebuilt from the thrust and the set-point attitude is the commanded one."""
    module = load_plant_module()
    ffi, lib = module.ffi, module.lib
    rng = np.random.default_rng(8)
    for yaw in (0.0, 0.7, -2.5):
        q = ffi.new("pg_vehicle_t *")
        q.kind, q.order, q.yaw = 1, 2, yaw
        for _ in range(2000):
            f = rng.normal(size=3) * [10, 10, 20] - [0, 0, 20]
            sp, back = np.empty(3), np.empty(3)
            lib.pg_vehicle_setpoint(q, ffi.from_buffer("double[]", f), ffi.from_buffer("double[]", sp))
            v = np.array([sp[0], sp[1], 0.0, 0.0, sp[2]])
            lib.pg_vehicle_force(q, ffi.from_buffer("double[]", v), ffi.from_buffer("double[]", back))
            np.testing.assert_allclose(back, f, rtol=0, atol=1e-12 * np.linalg.norm(f))
            if yaw == 0.0:
                # the thrust is |f|: C's sqrt of a sum and BLAS's dnrm2 (scaled, kernel-dependent order)
                # agree to rounding, a few ulps of |f|, not bit for bit
                np.testing.assert_allclose(sp, _setpoint(f), rtol=0, atol=4 * np.finfo(float).eps * np.linalg.norm(f))


def test_quadrotor_approaches_the_ideal_vehicle_at_high_attitude_bandwidth():
    sc = get_scenario("paper")
    ideal = simulate(CController.from_code(_code()), nonlinear_plant(PARAMS), sc)
    gaps = []
    for w in (25.0, 100.0, 400.0, 1600.0):
        q = _quad(attitude_bandwidth=w, motor_tau=0.0)
        res = simulate(CController.from_code(_code()), nonlinear_plant(PARAMS, q), sc, substeps=40)
        gaps.append(float(np.abs(res.velocity - ideal.velocity).max()))
    assert all(b < a / 2.5 for a, b in zip(gaps, gaps[1:])), gaps  # about 1/omega
    assert gaps[-1] < 5e-3, gaps


# ---------------------------------------------------------------- the sensor


def _measured(res):
    """The velocity the controller was given: r - e (the scenario adds no noise here)."""
    return res.reference - res.e


def test_delay_and_hold_are_exact_to_the_step():
    """The controller sees the true state exactly `delay` old, refreshed at the measurement rate."""
    sc = dataclasses.replace(PROBE, wind=None)
    for delay_periods, rate_hold in ((3, 1), (2, 4), (0, 5)):
        q = _quad(delay=delay_periods * DT, measurement_rate=0.0 if rate_hold == 1 else 1.0 / (rate_hold * DT))
        res = simulate(Float64Controller.from_code(_code()), nonlinear_plant(PARAMS, q), sc)
        v = res.velocity
        for k in range(res.time.size):
            sample_k = (k // rate_hold) * rate_hold - delay_periods
            want = v[sample_k] if sample_k >= 0 else np.zeros(3)
            assert np.array_equal(_bits(res.reference[k] - want), _bits(res.e[k])), (delay_periods, rate_hold, k)
    # a delay of whole plant steps inside a period differs from none and from a full period
    runs = [simulate(Float64Controller.from_code(_code()), nonlinear_plant(PARAMS, _quad(delay=d)), sc).force
            for d in (0.0, 0.004, DT)]
    assert np.abs(runs[1] - runs[0]).max() > 1e-6 and np.abs(runs[1] - runs[2]).max() > 1e-6


def test_sensor_noise_is_seeded_reproducible_and_has_its_sigma():
    sc = dataclasses.replace(PROBE, wind=None, duration=30.0)
    q = _quad(noise=0.05)
    plant = nonlinear_plant(PARAMS, q)
    a = simulate(Float64Controller.from_code(_code()), plant, sc)
    b = simulate(Float64Controller.from_code(_code()), plant, sc)
    c = simulate(Float64Controller.from_code(_code()), plant, dataclasses.replace(sc, seed=4))
    assert np.array_equal(_bits(a.e), _bits(b.e)) and not np.array_equal(_bits(a.e), _bits(c.e))
    seen = _measured(a) - a.velocity  # the noise the sensor added, sample j = period j
    drawn = sensor_noise(sc, a.time.size, 0.05)
    np.testing.assert_allclose(seen, drawn, rtol=0, atol=1e-12)
    assert 0.045 < seen.std() < 0.055
    # independent of the scenario's own noise stream (same seed, another child)
    own = dataclasses.replace(sc, noise_sigma=0.05)
    assert abs(np.corrcoef(scenario_signals(own, DT).noise.ravel(), drawn.ravel())[0, 1]) < 0.05


def test_split_quadrotor_run_equals_one_run_bit_for_bit():
    sc = get_scenario("wind")
    plant = nonlinear_plant(PARAMS, _quad(delay=0.013, measurement_rate=30.0, noise=0.02))
    whole = simulate(CController.from_code(_code()), plant, sc)
    ctrl = CController.from_code(_code())
    first = simulate(ctrl, plant, sc, stop=2345)
    second = simulate(ctrl, plant, sc, initial=first.final)
    for field in ("state", "force", "vehicle_state"):
        joined = np.concatenate([getattr(first, field), getattr(second, field)])
        assert np.array_equal(_bits(joined), _bits(getattr(whole, field))), field


def test_cli_vehicle_flag(capsys):
    assert main(["sim", "--vehicle", "quadrotor", "--json", "--scenario", "gust"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["plant"] == "nonlinear, quadrotor"
    assert main(["sim", "--vehicle", "ideal", "--json", "--scenario", "gust"]) == 0
    assert json.loads(capsys.readouterr().out)["plant"] == "nonlinear"
    assert main(["sim", "--vehicle", "hexacopter"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--vehicle" in err[0] and "quadrotor" in err[0]


# ---------------------------------------------------------------- the report's inner-loop design


@functools.lru_cache(maxsize=None)
def _inner_design():
    return run_design(inner_loop_config(load_config()))


def test_inner_loop_design_keeps_30_deg_and_60_ms_margins_through_the_default_vehicle():
    """Second-order 5 rad/s, zeta 0.7, 20 ms motor lag, 20 ms delay: disk phase >= 30 deg and
    critical delay >= 60 ms on every axis; the default (ideal-plant) design loses x and y there."""
    d = _inner_design()
    assert d.config.synthesis.inner_loop and list(d.config.weights.w_bs[:2]) == [INNER_LOOP_W_BS_XY] * 2
    ideal, through = d.margins
    assert through.inner_loop and through.delay == pytest.approx(0.02) and through.stable
    assert all(a.disk_phase_margin_deg >= 30.0 and a.critical_delay >= 0.06 for a in through.axes), through
    default = run_design(load_config()).margins[1]
    assert [a.stable for a in default.axes] == [False, False, True]
    # a config that already designs with the inner loop is used as it is
    cfg = config_from_dict({"synthesis": {"inner_loop": True}})
    assert inner_loop_config(cfg) is cfg


def test_quadrotor_campaign_plant_step_is_accurate():
    """The Monte Carlo flies the quadrotor at dt / QUADROTOR_SUBSTEPS; at 5 ms the wind run agrees
    with 1 ms steps (same delay: a multiple of both steps) far inside the Monte Carlo's rules."""
    d = _inner_design()
    code = generate(spec_from_design(d))
    q = quadrotor(d.config)
    runs = [simulate(CController.from_code(code), nonlinear_plant(d.config.plant, q), get_scenario("wind"),
                     substeps=n) for n in (QUADROTOR_SUBSTEPS, 10)]
    assert runs[0].substeps == 2 and runs[1].substeps == 10
    assert np.abs(runs[0].angles_deg - runs[1].angles_deg).max() < 1e-3
    assert np.abs(runs[0].velocity - runs[1].velocity).max() < 1e-4
