"""The generated C flown through MuJoCo: model, attitude controller, the CLI, and agreement with pygen's models."""
import dataclasses
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from host_sim.controllers import CController
from host_sim.mujoco_sim.flight import CSetpoint, MujocoVehicle, fly
from host_sim.scenarios import Pulse, Scenario, sensor_noise
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.design.pipeline import run_design
from host_sim.mujoco_sim.model import attitude_gains, mjcf, rotors
from pygen.analysis.mujoco_agreement import (design_agreement, fast_vehicle_agreement, format_agreement,
                                             tilt_agreement)
from pygen.core.config import VehicleSpec, config_from_dict, load_config
from pygen.core.errors import ConfigError

REPO = Path(__file__).resolve().parent.parent


def _model(cfg):
    return mujoco.MjModel.from_xml_string(mjcf(cfg.plant, cfg.vehicle, cfg.limits))


@pytest.mark.parametrize("key, value, needle", [
    ("arm_lenght", 0.3, "unknown key"),
    ("arm_length", 0.0, "vehicle.arm_length"),
    ("inertia", [0.01, 0.01, 0.05], "no rigid body"),
    ("inertia", [0.01, 0.01], "list of 3"),
    ("rotor_torque_ratio", -1.0, "vehicle.rotor_torque_ratio"),
    ("max_rate_deg", 0.0, "vehicle.max_rate_deg"),
    ("attach_offset", -0.1, "vehicle.attach_offset"),
    ("cable_damping", "rope", "vehicle.cable_damping"),
])
def test_bad_vehicle_keys_name_the_key(key, value, needle):
    with pytest.raises(ConfigError, match=needle):
        config_from_dict({"vehicle": {key: value}})


def test_the_model_has_the_configured_masses_and_inertia_and_hovers_at_the_hover_key():
    cfg = config_from_dict({"plant": {"m_c": 3.0, "m_L": 0.4}, "vehicle": {"inertia": [0.04, 0.05, 0.08]}})
    m = _model(cfg)
    d = mujoco.MjData(m)
    vehicle = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "vehicle")
    load = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "load")
    assert m.body_mass[vehicle] == 3.0 and m.body_mass[load] == 0.4
    np.testing.assert_allclose(m.body_inertia[vehicle], [0.04, 0.05, 0.08])
    np.testing.assert_allclose(m.body_ipos[load], [0.0, 0.0, -cfg.plant.L])
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.qacc, 0.0, atol=1e-9)  # hover thrust carries vehicle and load
    d.ctrl[:] = d.act[:] = 0.0
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.qacc[2], -cfg.plant.g)  # rotors off: free fall


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_the_mixer_makes_the_commanded_body_torque(axis):
    # a torque about FRD axis `axis` mixed into rotor thrusts turns MuJoCo's body (FLU) as J^-1 tau
    cfg = config_from_dict({"plant": {"g": 1e-9}})
    r = rotors(cfg.plant, cfg.vehicle, cfg.limits)
    np.testing.assert_allclose(r.mixer @ r.mixer_inv, np.eye(4), atol=1e-12)
    m = _model(cfg)
    d = mujoco.MjData(m)
    wrench = np.array([4.0, 0.0, 0.0, 0.0])
    wrench[1 + axis] = 0.05
    d.ctrl[:] = d.act[:] = r.mixer_inv @ wrench
    mujoco.mj_forward(m, d)
    frd = d.qacc[3:6] * np.array([1.0, -1.0, -1.0])
    expected = np.zeros(3)
    expected[axis] = 0.05 / cfg.vehicle.inertia[axis]
    np.testing.assert_allclose(frd, expected, atol=1e-6 * expected[axis])


@pytest.mark.parametrize("order, tau", [(2, 0.02), (2, 0.0), (1, 0.02), (1, 0.0)])
def test_attitude_gains_place_the_vehicle_model_poles(order, tau):
    v = VehicleSpec(attitude_order=order, attitude_bandwidth=6.0, attitude_damping=0.6, motor_tau=tau)
    g = attitude_gains(v)
    k, kp, ki, kd = g.k_att[0], g.kp[0], g.ki[0], g.kd[0]
    # theta / theta_sp denominator: tau s^4 + (1 + kd) s^3 + kp s^2 + (ki + k kp) s + k ki
    den = [tau, 1.0 + kd, kp, ki + k * kp, k * ki] if tau > 0 else [1.0 + kd, kp, ki + k * kp, k * ki]
    poles = np.roots(den)
    wanted = np.roots([1.0, 2 * 0.6 * 6.0, 36.0]) if order == 2 else np.array([-6.0])
    for p in wanted:
        assert np.min(np.abs(poles - p)) < 1e-6 * 6.0, (poles, p)
    assert np.all(poles.real < 0)


def test_the_controller_sees_the_velocity_delayed_and_noisy_as_the_vehicle_says():
    cfg = config_from_dict({"vehicle": {"delay": 0.02, "noise": 0.05}})
    code = generate(spec_from_design(run_design(cfg), name=cfg.target.name))
    sc = Scenario(name="step", duration=3.0, pulses=(Pulse(axis=0, amplitude=1.0, start=0.5, width=2.0),), seed=7)
    r = fly(CController.from_code(code), CSetpoint.from_code(code), MujocoVehicle(cfg.plant, cfg.vehicle, cfg.limits), sc)
    noise = sensor_noise(sc, len(r.time) + 1, 0.05)  # one sample per period: measurement_rate 0
    late = np.vstack([np.zeros((2, 3)), r.velocity[:-2]])  # 20 ms = two periods late
    np.testing.assert_allclose(r.e, (r.reference - late - noise[:len(r.time)]).astype(np.float32), atol=1e-6)
    assert np.all(np.isfinite(r.state)) and r.velocity[-1, 0] > 0.5  # and it follows the pulse


def test_the_tilt_step_matches_the_vehicle_model_within_ten_percent():
    t = tilt_agreement(load_config())
    assert abs(t.rise[0] / t.rise[1] - 1.0) <= 0.10, t
    assert abs(t.overshoot[0] / t.overshoot[1] - 1.0) <= 0.10, t


@pytest.fixture(scope="module")
def fast():
    return fast_vehicle_agreement(load_config())


@pytest.fixture(scope="module")
def design():
    return design_agreement(load_config())


@pytest.mark.slow
def test_a_fast_vehicle_flies_as_the_point_mass(fast):
    # 2 s of MuJoCo (0.5 ms steps) for the 60 s paper flight, the design's 2 s: the whole scenario, every pulse
    for (a, b) in (*fast.peak_deg, *fast.rms_deg):
        assert abs(a - b) <= 0.2, fast
    for a, b in fast.overshoot:
        assert abs(a - b) <= 0.03, fast
    # 0.02 m/s point by point is out of reach for any 200 rad/s attitude loop: pygen's own vehicle model
    # with the same values is further than that from the point mass; MuJoCo is within 0.02 of that model
    assert fast.max_dv_model > 0.02
    assert fast.max_dv_mujoco_model <= 0.02, fast
    assert fast.max_dv <= fast.max_dv_model + 0.02, fast


@pytest.mark.slow
def test_the_inner_loop_design_flies_in_mujoco_as_in_pygens_vehicle_model(design):
    for a, b in zip(design.mujoco, design.own):
        assert abs(a.peak_swing_deg - b.peak_swing_deg) <= 0.5, (a, b)
        assert abs(a.rise_s - b.rise_s) <= 0.05, (a, b)
        assert max(abs(x - y) for x, y in zip(a.residual_deg, b.residual_deg)) <= 0.5, (a, b)
        # docs/mujoco.md: the motor lag acts inside MuJoCo's attitude loop (0.015 m/s more overshoot)
        assert abs(a.overshoot - b.overshoot) <= 0.03, (a, b)
    mj, own = design.wind_error
    assert abs(mj - own) <= 0.01, design.wind_error


@pytest.mark.slow
def test_the_docs_quote_the_printed_figures(fast, design):
    tilt = tilt_agreement(load_config())
    table = format_agreement(fast, tilt, design)
    docs = (REPO / "docs" / "mujoco.md").read_text()
    for line in table.splitlines()[1:]:
        assert line.strip() in docs, line
    g = attitude_gains(load_config().vehicle)
    gains = (f"`k_att` {g.k_att[0]:.2f} /s, `kp` {g.kp[0]:.1f} /s, `ki` {g.ki[0]:.2f} /s^2, `kd` {g.kd[0]:.2f} s, "
             f"`p` {g.extra_pole:.0f} rad/s")
    assert gains in " ".join(docs.split()), gains
    readme = " ".join((REPO / "docs" / "measured.md").read_text().split())
    x_mj, x_own = design.mujoco[0], design.own[0]
    quoted = (f"peak swing {x_mj.peak_swing_deg:.2f} deg in MuJoCo against {x_own.peak_swing_deg:.2f} deg, "
              f"rise {x_mj.rise_s:.3f} against {x_own.rise_s:.3f} s")
    assert quoted in readme, quoted


def test_pygen_sim_flies_mujoco_and_writes_its_model(cli, tmp_path):
    xml = tmp_path / "model.xml"
    r = cli("sim", "--engine", "mujoco", "--json", "--scenario", "gust", "--mjcf", xml)
    assert r.code == 0, r.err
    out = json.loads(r.out)
    assert out["plant"] == "mujoco" and out["engine"] == "mujoco" and out["substeps"] == 10
    assert out["deviation"]["against"] == "pygen quadrotor model"
    model = mujoco.MjModel.from_xml_path(str(xml))
    assert model.nu == 4 and model.nsensordata == 25
    mine = tmp_path / "mine.xml"
    mine.write_text("<mujoco/>")
    cli("sim", "--engine", "mujoco", "--mjcf", mine).assert_one_line_error("sim", "not written by pygen")
    assert mine.read_text() == "<mujoco/>"


def test_bad_input_and_a_diverged_mujoco_flight_are_one_line(cli, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\narm_lenght = 0.3\n")
    cli("sim", "--engine", "mujoco", "--config", bad).assert_one_line_error("sim", "vehicle.arm_lenght")
    cli("sim", "--engine", "mujoco", "--controller", "float64").assert_one_line_error("sim", "--controller c")
    cli("sim", "--mjcf", tmp_path / "m.xml").assert_one_line_error("sim", "--engine mujoco")
    # the swing damping as ball-joint damping: its reaction turns the vehicle (docs/mujoco.md)
    joint = tmp_path / "joint.toml"
    joint.write_text('[vehicle]\ncable_damping = "joint"\n')
    cli("sim", "--engine", "mujoco", "--config", joint).assert_one_line_error("sim", "diverged")
