"""LQR baseline: gain, tuning rule, state-feedback loop.

Independent references: python-control's ``dlqr`` (SLICOT SB02OD) for the
gain, a matrix exponential written here for the ZOH model, a closed-form
first-order rise time, and a plain Python RK4 loop over
:func:`pygen.core.model.state_derivative` for the simulated loop.
"""
import dataclasses
import functools
import math

import control as ct
import numpy as np
import pytest
import scipy.linalg as sla

from host_sim.plant_fast import linear_plant, load_plant_module, nonlinear_plant
from host_sim.scenarios import ForceStep, Pulse, Scenario, get_scenario, scenario_signals
from host_sim.simulate import simulate
from pygen.core.config import config_from_dict
from pygen.core.errors import DesignError
from pygen.core.linearise import hover_linearisation, reduce_to_velocity_model
from pygen.analysis.lqr import (
    StateFeedback, bryson_weights, dlqr, force_scale, rise_time, simulate_state_feedback, step_response, tune_lqr,
)
from pygen.core.model import PlantParams, state_derivative
from pygen.core.limits import force_limits

PARAMS = PlantParams()
CFG = config_from_dict({})
DT = 0.01


@functools.lru_cache(maxsize=None)
def _plant():
    return reduce_to_velocity_model(*hover_linearisation(PARAMS), PARAMS)


@functools.lru_cache(maxsize=None)
def _tuned(target=0.5):
    return tune_lqr(_plant(), PARAMS, CFG.limits, DT, target)


def _zoh(A, B, dt):
    n, m = B.shape
    M = sla.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    return M[:n, :n], M[:n, n:]


def test_rise_time_first_order_closed_form():
    tau, dt = 0.7, 1e-3
    t = np.arange(0, 10, dt)
    y = 5.0 * (1 - np.exp(-(t - 2.0) / tau)) * (t >= 2.0)
    assert rise_time(t, y, 2.0, 5.0) == pytest.approx(tau * math.log(9.0), abs=1e-6)
    assert math.isnan(rise_time(t, 0.5 * y, 2.0, 5.0))  # never reaches 90 %


def test_gain_matches_python_control_dlqr():
    Q, R = bryson_weights(force_scale(PARAMS, CFG.limits), 0.4)
    K, poles = dlqr(_plant(), Q, R, DT)
    Ad, Bd = _zoh(_plant().A, _plant().B, DT)
    K_ref, _, E = ct.dlqr(Ad, Bd, Q, R)
    np.testing.assert_allclose(K, K_ref, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(np.poly(poles).real, np.poly(E).real, rtol=0, atol=1e-9)  # same spectrum


def test_bryson_scales():
    u = force_scale(PARAMS, CFG.limits)
    lo, hi = force_limits(PARAMS, CFG.limits)
    trim = -(PARAMS.m_c + PARAMS.m_L) * PARAMS.g
    assert u[0] == pytest.approx(hi[0]) and u[2] == pytest.approx(min(hi[2] - trim, trim - lo[2]))
    Q, R = bryson_weights(u, 0.25)
    assert Q[2, 2] == Q[3, 3] == Q[4, 4] == pytest.approx(16.0)
    assert Q[0, 0] == pytest.approx(1 / math.radians(20) ** 2)
    np.testing.assert_allclose(np.diag(R), 1 / u**2)


def test_tuned_rise_time_matches_target_and_is_stable():
    lq = _tuned(0.5)
    assert abs(lq.rise_time - 0.5) <= lq.tolerance
    # independent stability check on an independently sampled plant
    Ad, Bd = _zoh(_plant().A, _plant().B, DT)
    assert np.max(np.abs(np.linalg.eigvals(Ad - Bd @ lq.K))) < 1.0
    # and a different target gives a different (slower) loop
    slow = _tuned(1.0)
    assert abs(slow.rise_time - 1.0) <= slow.tolerance and slow.v_max > lq.v_max


def test_tuning_rejects_unreachable_target():
    with pytest.raises(DesignError, match="outside"):
        tune_lqr(_plant(), PARAMS, CFG.limits, DT, 1e-4)


def test_tracks_without_steady_state_error_on_the_linear_model():
    t, y = step_response(_plant(), _tuned().K, DT, amplitude=5.0, duration=30.0)
    assert y[-1] == pytest.approx(5.0, abs=1e-6)


def test_state_feedback_clamps_to_the_force_limits():
    lq = _tuned()
    sf = StateFeedback.from_design(lq, PARAMS, CFG.limits)
    u, status = sf.step(np.array([5.0, 0.0, 0.0]), np.zeros(4))
    assert status == 1 and u[0] == pytest.approx(sf.u_max[0])
    u, status = sf.step(np.array([1e-3, 0.0, 0.0]), np.zeros(4))
    assert status == 0 and u[0] == pytest.approx(lq.K[0, 2] * 1e-3)
    off = StateFeedback.from_design(lq, PARAMS, dataclasses.replace(CFG.limits, saturation=False))
    u, status = off.step(np.array([5.0, 0.0, 0.0]), np.zeros(4))
    assert status == 0 and u[0] == pytest.approx(lq.K[0, 2] * 5.0)


def _python_loop(sf, scenario, nsub=10):
    """The sampled loop written out with pygen.core.model and a plain RK4; the scenario's
    measurement delay applies to the whole measured state."""
    sig = scenario_signals(scenario, sf.dt)
    s = np.zeros(10)
    history = [np.zeros(10)] * sig.delay_periods
    h = sf.dt / nsub
    xs, us = [], []
    for k in range(sig.n):
        history.append(s.copy())
        measured = history.pop(0)
        e = sig.reference[k] - (measured[5:8] + sig.noise[k])
        u, _ = sf.step(e, measured[[3, 4, 8, 9]])
        xs.append(s.copy())
        us.append(u.copy())
        for _ in range(nsub):
            k1 = state_derivative(s, u, PARAMS, sig.f_env[k])
            k2 = state_derivative(s + 0.5 * h * k1, u, PARAMS, sig.f_env[k])
            k3 = state_derivative(s + 0.5 * h * k2, u, PARAMS, sig.f_env[k])
            k4 = state_derivative(s + h * k3, u, PARAMS, sig.f_env[k])
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(xs), np.array(us)


def test_simulated_loop_matches_an_independent_python_loop():
    sf = StateFeedback.from_design(_tuned(), PARAMS, CFG.limits)
    scen = Scenario(name="short", duration=3.0, pulses=(Pulse(0, 3.0, 0.5, 1.5), Pulse(2, -2.0, 1.0, 1.0)),
                    steps=(ForceStep(1, 0.7, 0.2),), noise_sigma=0.01, seed=4)
    res = simulate_state_feedback(sf, nonlinear_plant(PARAMS), scen)
    xs, us = _python_loop(sf, scen)
    np.testing.assert_allclose(res.state, xs, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.force, us, rtol=0, atol=1e-7)
    assert res.status.max() == 1  # the 3 m/s step saturates


def test_linear_plant_run_has_the_tuned_rise_time():
    lq = _tuned()
    sf = StateFeedback.from_design(lq, PARAMS, dataclasses.replace(CFG.limits, saturation=False))
    res = simulate_state_feedback(sf, linear_plant(_plant(), PARAMS), get_scenario("paper"))
    assert rise_time(res.time, res.velocity[:, 0], 20.0, 5.0) == pytest.approx(lq.rise_time, abs=1e-6)
    assert np.max(np.abs(res.reference[-1] - res.velocity[-1])) < 1e-6


def test_state_feedback_runs_in_the_c_loop_like_its_python_twin_with_a_delay():
    """The LQR law in C (pg_sf_ctrl) and called back into Python give the same bits; the
    pendulum states are as delayed as the velocity."""
    sf = StateFeedback.from_design(_tuned(), PARAMS, CFG.limits)
    scen = Scenario(name="delayed", duration=3.0, pulses=(Pulse(0, 3.0, 0.5, 1.5), Pulse(1, -1.0, 0.2, 2.0)),
                    steps=(ForceStep(2, 0.7, 0.2),), noise_sigma=0.02, delay_periods=3, seed=5)
    in_c = simulate(sf, nonlinear_plant(PARAMS), scen)
    via_python = simulate(sf, nonlinear_plant(PARAMS), scen, python_loop=True)
    for field in ("state", "force", "e", "status"):
        a, b = np.asarray(getattr(in_c, field)), np.asarray(getattr(via_python, field))
        assert np.array_equal(a.view(np.uint8), b.view(np.uint8)), field
    assert in_c.controller == "lqr" and in_c.status.max() == 1 and in_c.status_names == {0: "OK", 1: "SATURATED"}
    xs, us = _python_loop(sf, scen)
    np.testing.assert_allclose(in_c.state, xs, rtol=0, atol=1e-9)
    np.testing.assert_allclose(in_c.force, us, rtol=0, atol=1e-7)
    undelayed = simulate(sf, nonlinear_plant(PARAMS), dataclasses.replace(scen, delay_periods=0))
    assert np.abs(undelayed.force - in_c.force).max() > 1e-2  # the delay mattered


def test_c_state_feedback_law_equals_python_step_on_random_and_non_finite_inputs():
    lq = _tuned()
    module = load_plant_module()
    ffi = module.ffi
    rng = np.random.default_rng(3)
    specials = np.array([np.nan, np.inf, -np.inf, 1e308, -0.0, 0.0])
    for limits in (CFG.limits, dataclasses.replace(CFG.limits, saturation=False)):
        sf = StateFeedback.from_design(lq, PARAMS, limits)
        ctx = sf.context(ffi)
        for trial in range(3000):
            e = rng.normal(scale=10.0 ** rng.integers(-3, 3), size=3)
            y = rng.normal(size=10)
            if trial % 10 == 0:
                e[rng.integers(3)] = rng.choice(specials)
            u = np.empty(3)
            with np.errstate(all="ignore"):
                code = module.lib.pg_sf_ctrl(ctx, ffi.from_buffer("double[]", e), ffi.from_buffer("double[]", y),
                                             ffi.from_buffer("double[]", u))
                want, want_code = sf.step_measured(e, y)
            assert code == want_code and np.array_equal(u.view(np.uint64), want.view(np.uint64)), (e, y)
