"""Reference-shaper design: the linear program and its loop model.

These tests pin what the design stage does: its sampled-loop model, that an LP
solution meets every constraint it was given (re-evaluated by convolution on each
plant), and that a budget the loop cannot meet is one clear error. The generated
NAME_track is tested in tests/test_track.py.
"""
import math

import numpy as np
import pytest

from pygen.core.config import config_from_dict
from pygen.design.pipeline import run_design
from pygen.design.discretise import discrete_loop_poles
from pygen.core.errors import DesignError
from pygen.design.shaper import (ShaperSpec, corner_plants, _toeplitz, design_shaper, lateral_force_limit,
                                 loop_responses, loop_step_responses, shaped_step, spec_from_config)


def _lateral_limit(d):
    p = d.config.plant
    return (p.m_c + p.m_L) * p.g * math.tan(math.radians(d.config.limits.max_tilt_deg)) / math.sqrt(2)


@pytest.fixture(scope="module")
def paper_form():
    return run_design(config_from_dict({"synthesis": {"formulation": "paper"}}))


def test_loop_model_is_the_sampled_loop(paper_form):
    d = paper_form
    r = loop_step_responses(d.config.plant, d.discrete.sys, d.discrete.dt, 0, 3000)
    # the loop's own poles decide the tail: the step settles at 1 with no swing left
    assert r["v"][0] == 0.0 and r["v"][-1] == pytest.approx(1.0, abs=2e-3)
    assert abs(r["angle"][-1]) < 1e-4 and np.abs(r["angle"]).max() > 0.05
    assert np.abs(discrete_loop_poles(d.plant, d.discrete.sys, d.discrete.dt)).max() < 1
    # the y axis is the same loop (same controller), its swing the other angle
    ry = loop_step_responses(d.config.plant, d.discrete.sys, d.discrete.dt, 1, 3000)
    np.testing.assert_allclose(ry["v"], r["v"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.abs(ry["angle"]), np.abs(r["angle"]), rtol=1e-9, atol=1e-12)


def test_toeplitz_is_the_fir_response():
    s = np.array([0.0, 1.0, 3.0, 4.0])
    h = np.array([0.5, 0.5])
    np.testing.assert_allclose(_toeplitz(s, 2) @ h, np.convolve(s, h)[:4])


@pytest.fixture(scope="module")
def default_design():
    return run_design(config_from_dict({}))


def _check_constraints(d, sh, spec, n=2000):
    """Re-evaluate the shaped step by convolution over 20 s on every plant the LP saw."""
    h_r, h_f = sh.taps[0], sh.ff_taps[0]
    assert h_r.sum() == pytest.approx(1.0, abs=1e-12) and h_f.sum() == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_array_equal(sh.taps[2], [1.0])
    np.testing.assert_array_equal(sh.ff_taps[2], [0.0])
    t = np.arange(n) * d.discrete.dt
    lp = t < spec.duration + spec.residual_after[1] + 3.0  # the LP's horizon
    nominal = shaped_step(loop_responses(d.config.plant, d.discrete.sys, d.discrete.dt, 0, n), h_r, h_f)
    ang = np.degrees(nominal["angle"]) * spec.step
    tol = 1 + 1e-6
    assert np.abs(ang).max() <= spec.max_swing_deg * spec.swing_margin * tol
    assert (nominal["v"][lp].max() - 1) * spec.step <= spec.max_overshoot * tol + 1e-9
    assert np.abs(ang[t >= 3.0]).max() <= spec.residual_deg[0] * tol
    assert np.abs(ang[(t >= 5.0) & lp]).max() <= spec.residual_deg[1] * tol
    limit = spec.force_margin * _lateral_limit(d) * tol
    assert np.abs(nominal["force"][lp]).max() * spec.step <= limit
    assert np.abs(nominal["feedback"][lp]).max() * spec.step <= limit
    if spec.max_rise > 0:
        v = nominal["v"]
        assert t[np.argmax(v >= 0.9)] - t[np.argmax(v >= 0.1)] <= spec.max_rise + 1e-9
    worst = 0.0
    for p in corner_plants(d.config.plant, spec):
        other = shaped_step(loop_responses(p, d.discrete.sys, d.discrete.dt, 0, n), h_r, h_f)
        worst = max(worst, float(np.degrees(np.abs(other["angle"][lp][::spec.row_stride]).max()) * spec.step))
    return nominal, worst


@pytest.mark.slow
def test_default_lp_meets_its_constraints_and_holds_the_nominal_rise(default_design):
    d = default_design
    spec = ShaperSpec()
    sh = design_shaper(d.config.plant, d.discrete.sys, d.discrete.dt, _lateral_limit(d), spec)
    _, worst = _check_constraints(d, sh, spec)
    # the off-nominal swing is minimised, and the figure the shaper reports is the LP's
    assert worst == pytest.approx(sh.predicted["off_nominal_swing_deg"], rel=1e-6)
    r = loop_step_responses(d.config.plant, d.discrete.sys, d.discrete.dt, 0, 2000)
    assert np.degrees(np.abs(r["angle"]).max()) * spec.step > 20.0  # unshaped: the shaper holds the budget


@pytest.mark.slow
def test_robust_mode_bounds_the_swing_over_the_ranges(default_design):
    d = default_design
    spec = ShaperSpec(max_rise=0.0, duration=3.5, max_swing_off_nominal_deg=17.0)
    sh = design_shaper(d.config.plant, d.discrete.sys, d.discrete.dt, _lateral_limit(d), spec)
    _, worst = _check_constraints(d, sh, spec)
    # HiGHS meets a constraint to its feasibility tolerance (1e-7 on the scaled rows): ~3e-7 relative here
    assert worst <= spec.max_swing_off_nominal_deg * spec.swing_margin * (1 + 1e-5)


def test_budget_the_loop_cannot_meet_is_one_clear_error(default_design):
    # 3 deg in 1.52 s is beyond the physics (tan 3 deg g = 0.51 m/s^2 reaches 0.8 x 5 m/s in 7.8 s)
    d = default_design
    spec = ShaperSpec(max_swing_deg=3.0, duration=1.0, knot=0.1)
    with pytest.raises(DesignError, match=r"^reference\.max_swing_deg: no 1 s shaper meets the budgets") as exc:
        design_shaper(d.config.plant, d.discrete.sys, d.discrete.dt, _lateral_limit(d), spec)
    assert "\n" not in str(exc.value)


def test_config_maps_onto_the_shaper_spec():
    cfg = config_from_dict({"reference": {"max_swing_deg": 12.0, "m_L_range": [0.15, 0.3], "max_rise_s": 0.0}})
    spec = spec_from_config(cfg)
    assert spec.max_swing_deg == 12.0 and spec.m_L_range == (0.15, 0.3) and spec.max_rise == 0.0
    assert spec.d_range == (0.5, 1.5) and spec.L_range == (1.5, 2.5)  # the Monte Carlo ranges
    assert lateral_force_limit(cfg.plant, cfg.limits.max_tilt_deg) == pytest.approx(_lateral_limit_cfg(cfg))


def test_reference_presets_fill_the_section_and_keys_beside_them_win():
    """``robust`` starts from the swing bound over the ranges, ``fast`` (the default) from the rise
    bound; a key set beside the preset overrides it; a bad preset is one line naming the key."""
    from pygen.core.config import REFERENCE_PRESETS, ConfigError, config_to_dict

    fast, robust = config_from_dict({}), config_from_dict({"reference": {"preset": "robust"}})
    assert fast.reference.preset == "fast" and spec_from_config(fast).max_rise == 1.52
    spec = spec_from_config(robust)
    assert (spec.max_rise, spec.duration, spec.max_swing_off_nominal_deg) == (0.0, 3.5, 17.0)
    assert REFERENCE_PRESETS["robust"] == {"max_rise_s": 0.0, "duration": 3.5, "max_swing_off_nominal_deg": 17.0}
    mixed = config_from_dict({"reference": {"preset": "robust", "duration": 3.0, "enabled": True}})
    assert mixed.reference.duration == 3.0 and mixed.reference.max_rise_s == 0.0 and mixed.reference.enabled
    assert config_from_dict(config_to_dict(mixed)) == mixed  # the resolved values round-trip
    for bad, match in (("slow", r"^reference\.preset: .*'slow'"), (3, r"^reference\.preset: expected a string")):
        with pytest.raises(ConfigError, match=match) as exc:
            config_from_dict({"reference": {"preset": bad}})
        assert "\n" not in str(exc.value)


def _lateral_limit_cfg(cfg):
    p = cfg.plant
    return (p.m_c + p.m_L) * p.g * math.tan(math.radians(cfg.limits.max_tilt_deg)) / math.sqrt(2)


def test_loop_with_a_vehicle_tends_to_the_ideal_loop_and_delays_the_measurement(paper_form):
    from pygen.core.config import VehicleSpec

    d = paper_form
    args = (d.config.plant, d.discrete.sys, d.discrete.dt, 0, 1500)
    ideal = loop_responses(*args)
    fast = loop_responses(*args, vehicle=VehicleSpec(model="quadrotor", attitude_order=1, attitude_bandwidth=500.0,
                                                     motor_tau=0.0, delay=0.0))
    assert np.abs(fast["r"]["v"] - ideal["r"]["v"]).max() < 0.02  # a 2 ms lag barely shows
    delayed = loop_responses(*args, vehicle=VehicleSpec(model="quadrotor", attitude_order=1, attitude_bandwidth=500.0,
                                                        motor_tau=0.0, delay=0.02))
    # the command sees no measurement for two periods more: equal commands until the first v arrives
    fb_fast, fb_delay = fast["r"]["feedback"], delayed["r"]["feedback"]
    assert fb_delay[0] == fb_fast[0] and fb_delay[1] != fb_fast[1]
    lagged = loop_responses(*args, vehicle=VehicleSpec(model="quadrotor", attitude_order=1, attitude_bandwidth=10.0,
                                                       motor_tau=0.0, delay=0.02))
    # the force reaches the point mass late: the velocity trails the ideal loop's at first
    assert lagged["r"]["v"][5] < ideal["r"]["v"][5]
    assert lagged["r"]["v"][-1] == pytest.approx(1.0, abs=5e-3)


@pytest.mark.slow
def test_shaper_designed_with_the_inner_loop_holds_behind_a_first_order_attitude_lag():
    """A first-order attitude loop: tau 0.1 s lag + 20 ms delay, generated C, nonlinear plant."""
    from host_sim.plant_fast import nonlinear_plant
    from pygen.analysis.shaped import run_shaped, shaped_metrics
    from pygen.codegen.render import generate
    from pygen.codegen.spec import spec_from_design
    from pygen.core.config import config_from_dict as cfd

    cfg = cfd({"reference": {"enabled": True, "max_rise_s": 0.0, "duration": 3.5, "max_swing_off_nominal_deg": 17.0},
               "vehicle": {"model": "quadrotor", "attitude_order": 1, "attitude_bandwidth": 10.0, "motor_tau": 0.0,
                           "delay": 0.02}})
    design = run_design(cfg)
    code = generate(spec_from_design(design))
    res = run_shaped(code, cfg.plant, plant=nonlinear_plant(cfg.plant, cfg.vehicle))
    for q in shaped_metrics(res):
        assert q.peak_swing_deg <= 15.5 and q.overshoot <= 0.05, q
    # stable: the swing dies out before the run ends
    assert np.all(np.isfinite(res.velocity)) and np.abs(res.angles_deg[res.time > res.time[-1] - 5.0]).max() < 0.1
