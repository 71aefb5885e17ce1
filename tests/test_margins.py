"""Sampled-loop margins, the inner-loop model and the inner-loop-aware design."""
import math
import subprocess
import sys

import control as ct
import numpy as np
import pytest
import scipy.linalg as sla

from pygen.core.config import VehicleSpec, config_from_dict
from pygen.core.errors import ConfigError, DesignError
from pygen.core.linearise import LinearPlant
from pygen.core.ss import SS, ss_freqresp
from pygen.design.inner_loop import inner_loop, pade_delay, with_inner_loop
from pygen.design.margins import (
    critical_delay,
    decays,
    delay_response,
    loop_margins,
    sampled_loop,
    sampled_plant,
    small_expm,
)
from pygen.design.pipeline import run_design
from pygen.design.summary import design_to_json, format_summary

DT = 0.01


def _integrator() -> LinearPlant:
    return LinearPlant(A=np.zeros((1, 1)), B=np.ones((1, 1)), C=np.ones((1, 1)), D=np.zeros((1, 1)),
                       trim_force=np.zeros(1))


def _gain(k: float) -> SS:
    return SS(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[k]]))


def _radius(plant, K, delays):
    return np.abs(np.linalg.eigvals(sampled_loop(sampled_plant(plant, DT, delays), K))).max()


# ---- the textbook loop: k / s sampled with a zero-order hold --------------------------------------

@pytest.mark.parametrize("k", [2.0, 10.0, 40.0])
def test_integrator_loop_margins_are_the_analytic_ones(k):
    """L(z) = a / (z - 1), a = k dt: the closed-loop pole is 1 - g a, so the true gain margin is 2 / a,
    and the symmetric disk (max |S - 1/2| at z = -1) gives alpha = 2 (2 - a) / (2 + a), whose gain
    margin is exactly 2 / a; crossover w_c = (2 / dt) asin(a / 2), PM = 90 deg - w_c dt / 2."""
    a = k * DT
    m = loop_margins(_integrator(), _gain(k), DT)
    ax = m.axes[0]
    assert m.stable
    assert ax.disk_alpha == pytest.approx(2 * (2 - a) / (2 + a), rel=1e-6)
    assert ax.disk_gain_margin == pytest.approx(2 / a, rel=1e-5)
    assert ax.disk_phase_margin_deg == pytest.approx(math.degrees(2 * math.atan(ax.disk_alpha / 2)), rel=1e-12)
    wc = 2 / DT * math.asin(a / 2)
    pm = math.pi / 2 - wc * DT / 2
    assert ax.crossovers == pytest.approx((wc,), rel=1e-9)
    assert ax.phase_margins_deg[0] == pytest.approx(math.degrees(pm), rel=1e-9)
    assert ax.delay_margin == pytest.approx(pm / wc, rel=1e-9)


@pytest.mark.parametrize("k", [10.0, 40.0])
def test_integrator_delay_margin_brackets_whole_sample_delays(k):
    """A delay of m samples is z^-m, exactly the phase the delay margin counts: the loop is stable
    with floor(DM / dt) samples of delay and unstable with ceil(DM / dt)."""
    ax = loop_margins(_integrator(), _gain(k), DT).axes[0]
    below, above = math.floor(ax.delay_margin / DT), math.ceil(ax.delay_margin / DT)
    assert below < above
    assert _radius(_integrator(), _gain(k), [below * DT]) < 1.0
    assert _radius(_integrator(), _gain(k), [above * DT]) >= 1.0
    assert below * DT <= ax.critical_delay <= above * DT


def test_fractional_delay_sampling_is_exact_for_the_integrator():
    """x[k+1] = x[k] + (dt - r) u[k-m] + r u[k-m-1] for d = m dt + r."""
    d = 2 * DT + 0.3 * DT
    G = sampled_plant(_integrator(), DT, [d])
    u = np.random.default_rng(1).normal(size=40)
    x, xs = np.zeros(G.A.shape[0]), []
    for uk in u:
        xs.append((G.C @ x)[0])
        x = G.A @ x + G.B[:, 0] * uk
    want, pos = [], 0.0
    for k in range(len(u)):
        want.append(pos)
        pos += (0.7 * DT) * (u[k - 2] if k >= 2 else 0.0) + (0.3 * DT) * (u[k - 3] if k >= 3 else 0.0)
    assert np.allclose(xs, want, atol=1e-15)


def test_disk_margins_match_python_control_on_a_discrete_loop():
    """An independent implementation (control.disk_margins, skew 0) on the sampled loop of a
    second-order plant and a lead controller."""
    plant = LinearPlant(A=np.array([[0.0, 1.0], [-4.0, -0.8]]), B=np.array([[0.0], [4.0]]),
                        C=np.array([[1.0, 0.0]]), D=np.zeros((1, 1)), trim_force=np.zeros(1))
    K = ct.sample_system(ct.ss(ct.tf([2.0, 4.0], [0.1, 1.0])), DT, method="tustin")
    Kd = SS(*(np.atleast_2d(np.asarray(getattr(K, n), float)) for n in "ABCD"))
    ax = loop_margins(plant, Kd, DT).axes[0]
    G = sampled_plant(plant, DT, [0.0])
    L = K * ct.ss(G.A, G.B, G.C, G.D, DT)
    w = np.linspace(1e-3, math.pi / DT * 0.999999, 20001)
    alpha, dgm_db, dpm = ct.disk_margins(L, w, skew=0.0)
    assert ax.disk_alpha == pytest.approx(alpha, rel=1e-3)
    assert ax.disk_alpha <= alpha * (1 + 1e-9)  # the refined peak is at least the grid's
    assert 20 * math.log10(ax.disk_gain_margin) == pytest.approx(dgm_db, rel=1e-3)
    assert ax.disk_phase_margin_deg == pytest.approx(dpm, rel=1e-3)


def test_unstable_loop_has_no_margins():
    ax = loop_margins(_integrator(), _gain(250.0), DT)  # a = 2.5 > 2: pole at -1.5
    assert not ax.stable and not ax.axes[0].stable
    assert ax.axes[0].delay_margin == 0.0 and ax.axes[0].disk_alpha == 0.0


# ---- the inner-loop model -----------------------------------------------------------------------

def test_pade_matches_python_control():
    w = np.array([0.5, 5.0, 40.0])
    for order in (1, 2, 3):
        num, den = ct.pade(0.02, order)
        want = np.array([complex(ct.tf(num, den)(1j * x)) for x in w])
        assert np.allclose(ss_freqresp(pade_delay(0.02, order), w)[:, 0, 0], want, rtol=1e-12)
    assert pade_delay(0.02, 0).nstates == 0 and pade_delay(0.0, 2).nstates == 0


@pytest.mark.parametrize("order", [1, 2])
def test_inner_loop_has_unit_dc_gain_and_the_configured_poles(order):
    v = VehicleSpec(attitude_order=order, attitude_bandwidth=5.0, attitude_damping=0.7, motor_tau=0.02)
    sys = inner_loop(v)
    assert np.allclose(ss_freqresp(sys, np.array([1e-9]))[0], np.eye(3), atol=1e-8)
    poles = np.sort_complex(np.linalg.eigvals(sys.A))
    want = [-50.0] * 3 + ([-5.0] * 2 if order == 1 else list(np.roots([1, 7.0, 25.0])) * 2)
    assert np.allclose(poles, np.sort_complex(np.array(want, complex)), atol=1e-9)
    # no motor lag: z is a pure gain, x/y only the attitude loop
    assert inner_loop(VehicleSpec(attitude_order=order, motor_tau=0.0)).nstates == 2 * order


# ---- the default (ideal-plant) design -----------------------------------------------------------

def test_default_design_delay_margin_is_at_least_90_ms(default_design):
    ideal = default_design.margins[0]
    assert not ideal.inner_loop and ideal.delay == 0.0 and ideal.stable
    by_axis = {a.axis: a for a in ideal.axes}
    assert ideal.worst_delay_margin >= 0.090
    # the vertical axis sets it (crossover 12.5 rad/s, PM 85 deg); x and y are identical
    assert min(by_axis, key=lambda k: by_axis[k].delay_margin) == "z"
    assert by_axis["z"].delay_margin == pytest.approx(0.1183, abs=1e-3)
    # x and y are the same problem solved in two blocks: their coefficients agree to rounding, in
    # an order that depends on the BLAS kernel, so the margins agree to a few ulps (1 ulp apart under
    # OpenBLAS's Haswell kernel), not bit for bit; 1e-9 relative still catches any real asymmetry
    assert by_axis["x"].delay_margin == pytest.approx(by_axis["y"].delay_margin, rel=1e-9)
    for a in ideal.axes:  # frequency-domain margin and the exact fractional-delay boundary agree
        assert abs(a.critical_delay - a.delay_margin) < 1e-3
        assert a.disk_phase_margin_deg > 45.0


@pytest.mark.parametrize("axis", [0, 2])
def test_delay_margin_confirmed_by_simulation(default_design, axis):
    """The linear sampled loop with an exact extra delay just under the margin decays, just over it does not."""
    d = default_design
    a = d.margins[0].axes[axis]
    for factor, want in ((0.97, True), (1.03, False)):
        y = delay_response(d.plant, d.discrete.sys, d.discrete.dt, 0.0, axis, factor * a.delay_margin, 6000)
        assert decays(y) is want, (a.axis, factor)


def test_default_design_is_unstable_through_a_slow_attitude_loop(default_design):
    """A slow attitude loop: second order, wn 5 rad/s, zeta 0.7, 20 ms motor lag, 20 ms delay. The ideal
    design loses x and y (the attitude lag eats the phase at its 4 rad/s crossover); z keeps margin."""
    veh = default_design.margins[1]
    assert veh.inner_loop and veh.delay == 0.02 and not veh.stable
    by_axis = {a.axis: a for a in veh.axes}
    assert not by_axis["x"].stable and not by_axis["y"].stable
    assert by_axis["z"].stable and by_axis["z"].delay_margin > 0.06
    # cross-check: the sampled block loop of x with the exact delay has a pole outside the circle
    p = with_inner_loop(default_design.plant, default_design.config.vehicle)
    assert critical_delay(p, default_design.discrete.sys, DT, 0.02, 0) == 0.0


def test_bandwidth_search_brackets_the_stated_margin(default_design):
    d = default_design
    b = d.bandwidth
    assert b.required_phase_deg == 30.0 and math.isfinite(b.bandwidth) and not b.at_floor
    v = d.config.vehicle

    def worst(bw):
        p = with_inner_loop(d.plant, VehicleSpec(**{**v.__dict__, "attitude_bandwidth": bw}))
        return loop_margins(p, d.discrete.sys, DT, v.delay, exact=False).worst_disk_phase_margin_deg

    assert worst(b.bandwidth * 1.002) >= 30.0 > worst(b.bandwidth / 1.01)


def test_summary_and_json_report_the_margins(default_design):
    text = format_summary(default_design)
    assert "sampled-loop margins" in text and "inner loop (second-order zeta 0.7, 5 rad/s" in text
    assert "attitude bandwidth for disk phase >= 30 deg" in text
    rep = design_to_json(default_design)["report"]["sampled_margins"]
    assert [lp["inner_loop"] for lp in rep["loops"]] == [False, True]
    assert [a["axis"] for a in rep["loops"][0]["axes"]] == ["x", "y", "z"]
    assert rep["attitude_bandwidth_search"]["bandwidth"] == default_design.bandwidth.bandwidth


# ---- the design that includes the inner loop ----------------------------------------------------

@pytest.fixture(scope="module")
def inner_design():
    # the paper's weights: the default's faster horizontal W_S (preset 'mission', for wind on the
    # ideal vehicle) asks more than an attitude loop at 5 rad/s gives
    return run_design(config_from_dict({"weights": {"preset": "paper"}, "synthesis": {"inner_loop": True}}))


@pytest.mark.slow
def test_inner_loop_design_keeps_60_ms_delay_and_30_deg_disk_margins(inner_design, default_design):
    d = inner_design
    assert d.synthesis_plant.A.shape[0] == 7 + 2 * 2 + 3 + 3 * 2  # attitude (x, y), motor, Pade(2)
    assert d.reduction.controller.nstates == 7
    assert d.reduction.block_orders[0] == d.reduction.block_orders[1]  # x and y alike
    veh = d.margins[1]
    assert veh.stable
    for a in veh.axes:
        assert a.delay_margin >= 0.060, a.axis
        assert a.critical_delay >= 0.060, a.axis
        assert a.disk_phase_margin_deg >= 30.0, a.axis
    # beside it, the ideal-plant design has no margin at all on x and y through that inner loop
    assert not default_design.margins[1].stable


@pytest.mark.slow
def test_inner_loop_design_delay_margin_confirmed_by_simulation(inner_design):
    d = inner_design
    p = with_inner_loop(d.plant, d.config.vehicle)
    worst = min(d.margins[1].axes, key=lambda a: a.critical_delay)
    axis = "xyz".index(worst.axis)
    for factor, want in ((0.97, True), (1.03, False)):
        y = delay_response(p, d.discrete.sys, DT, 0.02, axis, factor * worst.critical_delay, 8000)
        assert decays(y) is want, factor


@pytest.mark.slow
def test_inner_loop_design_is_checked_against_the_loop_with_the_inner_loop(inner_design):
    """The reduced controller's loop with the synthesis plant (point mass, attitude, motor, Pade) is
    stable, and its sampled loop through the exact delay is what the margins measured."""
    d = inner_design
    assert d.reduction.closed_loop_poles.size == d.synthesis_plant.A.shape[0] + 7
    assert d.reduction.closed_loop_poles.real.max() < 0
    p = with_inner_loop(d.plant, d.config.vehicle)
    radius = _radius(p, d.discrete.sys, [0.02] * 3)
    assert radius == pytest.approx(d.margins[1].spectral_radius, rel=1e-12)


def test_inner_loop_off_is_the_paper_plant(default_design):
    assert default_design.synthesis_plant is default_design.plant
    assert default_design.config.synthesis.inner_loop is False


# ---- config validation --------------------------------------------------------------------------

@pytest.mark.parametrize("key, value, message", [
    ("inner_loop", 1, "synthesis.inner_loop: expected true or false"),
    ("inner_loop", "yes", "synthesis.inner_loop: expected true or false"),
    ("delay_pade_order", 4, "synthesis.delay_pade_order: must be 0, 1, 2 or 3"),
    ("delay_pade_order", -1, "synthesis.delay_pade_order: must be 0, 1, 2 or 3"),
    ("delay_pade_order", 1.5, "synthesis.delay_pade_order: expected an integer"),
    ("margin_phase_deg", 0, "synthesis.margin_phase_deg: must be in (0, 90)"),
    ("margin_phase_deg", 90, "synthesis.margin_phase_deg: must be in (0, 90)"),
    ("margin_phase_deg", "30", "synthesis.margin_phase_deg: expected a number"),
])
def test_bad_synthesis_options_are_one_line(key, value, message):
    with pytest.raises(ConfigError) as exc:
        config_from_dict({"synthesis": {key: value}})
    assert str(exc.value).startswith(message)
    assert "\n" not in str(exc.value)


@pytest.mark.kernel_neutral
def test_bad_inner_loop_value_exits_2_with_one_line(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[synthesis]\ninner_loop = "sometimes"\n')
    r = subprocess.run([sys.executable, "-m", "pygen.cli", "design", "--config", str(cfg)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stdout == ""
    assert r.stderr.strip().count("\n") == 0 and "synthesis.inner_loop" in r.stderr


def test_small_expm_matches_scipy():
    rng = np.random.default_rng(3)
    for scale in (1e-3, 0.1, 1.0, 30.0):
        M = scale * rng.normal(size=(6, 6))
        want = sla.expm(M)
        assert np.allclose(small_expm(M), want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    assert np.array_equal(small_expm(np.zeros((3, 3))), np.eye(3))


@pytest.mark.slow
@pytest.mark.parametrize("order, head", [
    (7, "reduction.order: no split of 7 states"),  # every candidate fails the exact sampled check
    (23, "synthesis.inner_loop: the sampled loop through the vehicle's inner loop"),  # kept whole
])
def test_inner_loop_design_refuses_a_loop_the_exact_delay_breaks(order, head):
    """With the delay left out of the continuous problem (Pade order 0), a 300 ms delay (above z's
    ~100 ms margin) breaks the sampled loop: one line, not a design."""
    cfg = config_from_dict({"synthesis": {"inner_loop": True, "delay_pade_order": 0},
                            "vehicle": {"delay": 0.3}, "reduction": {"order": order}})
    with pytest.raises(DesignError) as exc:
        run_design(cfg)
    msg = str(exc.value)
    assert msg.startswith(head), msg
    assert "unstable" in msg and "\n" not in msg
