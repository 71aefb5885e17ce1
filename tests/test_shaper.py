"""Reference-shaper design (issue 12, part 3): the linear program and its loop model.

The shaper is not generated into the C yet; these tests pin what the design stage does:
its sampled-loop model, that an LP solution meets the constraints it was given, and that
a budget the loop cannot meet is one clear error.
"""
import math

import numpy as np
import pytest

from pygen.core.config import config_from_dict
from pygen.design.pipeline import run_design
from pygen.design.discretise import discrete_loop_poles
from pygen.core.errors import DesignError
from pygen.design.shaper import ShaperSpec, _toeplitz, design_shaper, loop_step_responses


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


@pytest.mark.slow
def test_lp_solution_meets_its_constraints_on_the_paper_formulation(paper_form):
    d = paper_form
    spec = ShaperSpec(max_overshoot=0.02, max_swing_off_nominal_deg=30.0)
    sh = design_shaper(d.config.plant, d.discrete.sys, d.discrete.dt, _lateral_limit(d), spec)
    h = sh.taps[0]
    assert h.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_array_equal(sh.taps[2], [1.0])
    # re-evaluate the shaped step by convolution, over 20 s (the LP saw 10.5 s of it)
    n = 2000
    r = loop_step_responses(d.config.plant, d.discrete.sys, d.discrete.dt, 0, n)
    t = np.arange(n) * d.discrete.dt
    v = np.convolve(r["v"], h)[:n]
    ang = np.degrees(np.convolve(r["angle"], h)[:n]) * spec.step
    assert np.abs(ang).max() <= spec.max_swing_deg * spec.swing_margin * (1 + 1e-6)
    lp = t < 10.5
    assert (v[lp].max() - 1) * spec.step <= spec.max_overshoot * (1 + 1e-6) + 1e-9
    assert np.abs(ang[t >= 3.0]).max() <= spec.residual_deg[0] * (1 + 1e-6)
    assert np.abs(ang[(t >= 5.0) & (t < 10.5)]).max() <= spec.residual_deg[1] * (1 + 1e-6)
    # the unshaped step swings far more: the shaper is what holds the budget
    assert np.degrees(np.abs(r["angle"]).max()) * spec.step > 25.0
    assert sh.predicted["rise_s"] == pytest.approx(t[np.argmax(v >= 0.9)] - t[np.argmax(v >= 0.1)])


@pytest.mark.slow
def test_budget_the_default_loop_cannot_meet_is_one_clear_error():
    # measured: with the integral action of the default, no 2.5 s FIR keeps the velocity
    # overshoot at 0.01 m/s and the 5 s residual swing at 0.02 deg together
    d = run_design(config_from_dict({}))
    with pytest.raises(DesignError, match=r"^reference\.max_swing_deg: no 2\.5 s prefilter") as exc:
        design_shaper(d.config.plant, d.discrete.sys, d.discrete.dt, _lateral_limit(d), ShaperSpec())
    assert "\n" not in str(exc.value)
