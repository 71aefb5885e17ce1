"""The default rejects a constant force and treats x and y alike.

Every number here is measured on the generated C controller in closed loop (cffi), so a
change to the design, the reduction or the code generator that breaks them fails here.
"""
import dataclasses

import numpy as np
import pytest

from host_sim.metrics import compute_metrics
from host_sim.plant_fast import linear_plant, nonlinear_plant
from host_sim.scenarios import Pulse, Scenario, get_scenario
from host_sim.controllers import CController
from host_sim.simulate import simulate
from pygen.design.block_reduction import reduce_blocks_symmetric, tie_groups
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import DesignConfig, config_from_dict
from pygen.design.pipeline import run_design
from pygen.core.errors import DesignError
from pygen.design.reduction import loop_poles
from pygen.design.structure import plant_blocks, sub_plant
from pygen.core.ss import SS


@pytest.fixture(scope="module")
def default(default_design):
    return default_design


@pytest.fixture(scope="module")
def paper_form():
    return run_design(config_from_dict({"synthesis": {"formulation": "paper"}}))


def _c(design, saturation=True):
    d = design
    if not saturation:
        cfg = dataclasses.replace(d.config, limits=dataclasses.replace(d.config.limits, saturation=False))
        d = dataclasses.replace(d, config=cfg)
    return CController.from_code(generate(spec_from_design(d)))


def rise_time(t, v, start, amplitude):
    """10-90 % rise of ``v`` after ``start`` towards ``amplitude`` (first crossings)."""
    sel = t >= start - 1e-9
    tt, y = t[sel], v[sel] / amplitude
    return float(tt[np.argmax(y >= 0.9)] - tt[np.argmax(y >= 0.1)])


# ----------------------------------------------------------------------------- part 1: wind


def test_default_is_the_disturbance_formulation():
    assert DesignConfig().synthesis.formulation == "disturbance"


def test_no_slow_or_cancelled_pole_in_the_default(default, paper_form):
    poles = default.reduction.closed_loop_poles
    assert poles.real.max() < -0.1
    # the discrete loop too: |z| of the slowest pole at 10 ms corresponds to < -0.1 rad/s
    assert np.abs(default.discrete.closed_loop_poles).max() < np.exp(-0.1 * default.discrete.dt)
    # the paper's formulation keeps its near-cancelled integrators (selectable, not default)
    assert paper_form.reduction.closed_loop_poles.real.max() > -1e-3


def test_constant_force_is_rejected_by_the_generated_c(default, paper_form):
    p = default.config.plant
    res = simulate(_c(default), nonlinear_plant(p), get_scenario("gust"))
    err = np.abs(res.reference - res.velocity)[:, 0]
    at = lambda s: float(err[np.searchsorted(res.time, s - 1e-9)])  # noqa: E731
    assert at(20.0) <= 1e-3
    assert err[-1] <= 2e-4  # the run ends at 60 s
    # the paper formulation does not reject it: its error stays near 1 N over the loop's gain
    res_p = simulate(_c(paper_form), nonlinear_plant(p), get_scenario("gust"))
    assert abs(res_p.velocity[-1, 0]) > 0.05


def test_unshaped_paper_pulse_overshoot(default):
    p = default.config.plant
    m = compute_metrics(simulate(_c(default), nonlinear_plant(p), get_scenario("paper")), p)
    assert max(q.overshoot for q in m.pulses) <= 0.13
    z = next(q for q in m.pulses if q.axis == "z")
    res = simulate(_c(default), nonlinear_plant(p), get_scenario("paper"))
    assert rise_time(res.time, res.velocity[:, 2], z.start, z.amplitude) <= 0.5


# ----------------------------------------------------------------------------- part 2: symmetry


def _freq(K: SS, w):
    return np.array([K.C @ np.linalg.solve(1j * wk * np.eye(K.nstates) - K.A, K.B) + K.D for wk in w])


@pytest.mark.parametrize("form", ["default", "paper_form"])
def test_x_and_y_get_the_same_controller(form, request):
    d = request.getfixturevalue(form)
    assert d.reduction.block_orders[:2] == (3, 3)
    assert sum(d.reduction.block_orders) == 7
    Kc, Kd = d.reduction.controller, d.discrete.sys
    w = np.logspace(-4, 2.4, 60)
    h = _freq(Kc, w)
    # same transfer function up to the axes' sign convention
    hx, hy = h[:, 0, 0], h[:, 1, 1]
    sign = np.sign((hx * np.conj(hy)).real.sum())
    assert np.max(np.abs(hx - sign * hy) / np.abs(hx)) < 1e-6
    assert abs(h[:, 0, 1]).max() == 0 and abs(h[:, 1, 0]).max() == 0
    # discrete, as the C runs it
    z = np.exp(1j * w * d.discrete.dt)
    hd = np.array([Kd.C @ np.linalg.solve(zk * np.eye(Kd.nstates) - Kd.A, Kd.B) + Kd.D for zk in z])
    assert np.max(np.abs(hd[:, 0, 0] - sign * hd[:, 1, 1]) / np.abs(hd[:, 0, 0])) < 1e-6
    # checked on the true plant, continuous and discrete
    assert loop_poles(d.plant, Kc).real.max() < 0
    assert np.abs(d.discrete.closed_loop_poles).max() < 1


def _pulse_metrics(ctrl, design, axis, amplitude):
    sc = Scenario(name="mirror", duration=20.0, pulses=(Pulse(axis=axis, amplitude=amplitude, start=1.0, width=10.0),))
    ctrl.reset()
    res = simulate(ctrl, linear_plant(design.plant, design.config.plant), sc)
    v = res.velocity[:, axis] * np.sign(amplitude)
    swing = np.abs(res.angles_deg).max()
    overshoot = v.max() - abs(amplitude)
    return np.array([swing, rise_time(res.time, v, 1.0, abs(amplitude)), overshoot]), res


@pytest.mark.parametrize("amplitude", [5.0, -2.0])
def test_mirrored_pulses_give_equal_metrics_and_no_wrong_way_start(default, amplitude):
    ctrl = _c(default, saturation=False)
    mx, rx = _pulse_metrics(ctrl, default, 0, amplitude)
    my, ry = _pulse_metrics(ctrl, default, 1, amplitude)
    np.testing.assert_allclose(mx, my, rtol=1e-6)
    for res, axis in ((rx, 0), (ry, 1)):
        v = res.velocity[res.time < 11.0] * np.sign(amplitude)  # the step, before its falling edge
        assert v[:, axis].min() >= -0.005, "wrong-way start"
        assert np.abs(np.delete(res.velocity, axis, axis=1)).max() < 0.005
    mz, rz = _pulse_metrics(ctrl, default, 2, amplitude)
    assert mz[1] <= 0.5
    assert (rz.velocity[rz.time < 11.0, 2] * np.sign(amplitude)).min() >= -0.005


def test_step_never_starts_the_wrong_way_with_limits(default):
    sc = Scenario(name="steps", duration=10.0, pulses=tuple(Pulse(axis=a, amplitude=5.0, start=1.0, width=20.0) for a in range(3)))
    res = simulate(_c(default), nonlinear_plant(default.config.plant), sc)
    assert res.velocity.min() >= -0.005


# ----------------------------------------------------------------------------- the split itself


def test_tie_groups():
    assert tie_groups([3.0, 1.0, 3.0 * (1 + 1e-9), 2.0]) == [0, 2, 0, 1]
    assert tie_groups([1.0, 1.0 + 1e-3]) == [1, 0]


def test_split_keeps_ties_and_reports_what_it_rejected(default, paper_form):
    # the paper formulation's single z state from matchdc has a pole far above Nyquist:
    # the split takes balanced truncation for that block and says so
    red = paper_form.reduction
    assert red.block_methods == ("matchdc", "matchdc", "truncate")
    assert any("z order 1 matchdc" in r and "Nyquist" in r for r in red.rejected)
    Kz = paper_form.reduction.controller
    assert np.abs(np.linalg.eigvals(Kz.A)).max() < np.pi / paper_form.discrete.dt
    assert default.reduction.block_methods == ("matchdc",) * 3


def test_even_order_splits_keep_x_and_y_equal():
    cfg = config_from_dict({"reduction": {"order": 6}})
    d = run_design(cfg)
    o = d.reduction.block_orders
    assert o[0] == o[1] and sum(o) == 6


def test_no_admissible_split_is_one_clear_error(default):
    plant = default.plant
    blocks = plant_blocks(plant)
    parts = [SS(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.zeros((1, 1)))] * 3
    # an odd total with two tied single-state blocks and a third single-state block is fine ...
    br = reduce_blocks_symmetric(parts, [sub_plant(plant, b) for b in blocks], 3, "matchdc", 0.01, ["x", "y", "z"])
    assert br.orders == (1, 1, 1)
    # ... but 2 states over three blocks would split the tie or drop a block
    with pytest.raises(DesignError, match="reduction.order: no split of 2 states"):
        reduce_blocks_symmetric(parts, [sub_plant(plant, b) for b in blocks], 2, "matchdc", 0.01, ["x", "y", "z"])
