"""Report section 7 (swing vs rise): the physical bound, the LQR loop's shaper, the points' consistency."""
from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

from pygen.analysis.lqr import rise_time, step_response, tune_lqr
from pygen.analysis.report.shaping import bound_rise_at, transfer_bound
from pygen.analysis.swing_bound import robust_transfer_bound
from pygen.core.config import DesignConfig
from pygen.core.linearise import hover_linearisation, reduce_to_velocity_model
from pygen.design.pipeline import run_design
from pygen.design.shaper import (ShaperSpec, box_corners, design_shaper, lateral_force_limit, loop_responses, shaped_step,
                                 state_feedback_responses)

DT = 0.01


@functools.lru_cache(maxsize=None)
def _design():
    return run_design(DesignConfig())


def _limit(cfg):
    return lateral_force_limit(cfg.plant, cfg.limits.max_tilt_deg)


def _replay(params, force, dt, tail=3.0, sub=20):
    """The held force through the continuous linear model, exact ZOH at dt / sub (not the LP's matrices)."""
    plant = reduce_to_velocity_model(*hover_linearisation(params), params)
    Ad, Bd, *_ = cont2discrete((plant.A, plant.B[:, [0]], np.eye(7), np.zeros((7, 1))), dt / sub, "zoh")
    f = np.repeat(np.concatenate([np.asarray(force), np.zeros(int(tail / dt))]), sub)
    x = np.zeros((7, len(f) + 1))
    for k, fk in enumerate(f):
        x[:, k + 1] = Ad @ x[:, k] + Bd[:, 0] * fk
    return np.arange(len(f) + 1) * dt / sub, x


def test_bound_profile_replayed_on_the_continuous_model_ends_at_rest_within_the_budget():
    cfg = DesignConfig()
    limit = _limit(cfg)
    b = transfer_bound(cfg.plant, limit, DT, 1.4)
    assert 5.0 < b["swing_deg"] < 30.0
    f = np.asarray(b["force"])
    assert np.abs(f).max() <= limit * (1 + 1e-9)
    t, x = _replay(cfg.plant, f, DT)
    v, theta = x[2], np.degrees(x[1])
    # the continuous swing between samples may exceed the sampled bound by a hair only
    assert np.abs(theta).max() <= b["swing_deg"] * 1.01
    end = t >= len(f) * DT
    assert np.abs(v[end] - 5.0).max() < 1e-6 and np.abs(theta[end]).max() < 1e-6
    # the LP's rise: below 10 % until sample 20 (its pre-roll), at or above 90 % from 1.4 s later on
    at = v[::20]
    assert at[:20].max() <= 0.5 + 1e-9 and at[20 + 140:].min() >= 4.5 - 1e-9


def test_bound_falls_with_rise_and_interpolates_at_the_budgets():
    cfg = DesignConfig()
    limit = _limit(cfg)
    curve = [transfer_bound(cfg.plant, limit, DT, r) for r in (1.0, 1.4, 2.0)]
    swings = [c["swing_deg"] for c in curve]
    assert swings[0] > swings[1] > swings[2]
    mid = 0.5 * (swings[0] + swings[1])
    assert 1.0 < bound_rise_at(curve, mid) < 1.4
    # a tighter force limit can only make the bound worse
    assert transfer_bound(cfg.plant, 0.7 * limit, DT, 1.4)["swing_deg"] > swings[1]


def test_bound_lies_below_a_shaped_loop_at_its_rise():
    """Any shaped closed loop is also an open-loop force profile: the bound at its rise is no higher."""
    d = _design()
    cfg = d.config
    spec = ShaperSpec(max_swing_deg=15.0, max_rise=0.0, duration=3.0)
    sh = design_shaper(cfg.plant, d.discrete.sys, d.discrete.dt, _limit(cfg), spec, plants=[])
    assert sh.predicted["peak_swing_deg"] <= 15.0
    bound = transfer_bound(cfg.plant, _limit(cfg), DT, sh.predicted["rise_s"])
    assert bound["swing_deg"] <= sh.predicted["peak_swing_deg"] + 1e-6


def test_state_feedback_responses_match_the_lqr_step_response():
    d = _design()
    cfg = d.config
    lqr = tune_lqr(d.plant, cfg.plant, cfg.limits, DT, 1.0)
    t, y = step_response(d.plant, lqr.K, DT, amplitude=1.0, duration=6.0)
    resp = state_feedback_responses(cfg.plant, lqr.K, DT, 0, len(t))
    np.testing.assert_allclose(resp["r"]["v"], y, atol=1e-9)
    # the force response: a unit force step adds one to the force on top of the feedback
    np.testing.assert_allclose(resp["f"]["force"] - resp["f"]["feedback"], 1.0, atol=1e-12)


@pytest.mark.slow
def test_shaper_designed_on_the_lqr_loop_holds_its_budgets():
    d = _design()
    cfg = d.config
    lqr = tune_lqr(d.plant, cfg.plant, cfg.limits, DT, 1.0)
    loop = lambda p, axis, n: state_feedback_responses(p, lqr.K, DT, axis, n)  # noqa: E731
    spec = ShaperSpec(max_rise=0.0, duration=3.0)
    sh = design_shaper(cfg.plant, None, DT, _limit(cfg), spec, plants=[], loop=loop)
    st = shaped_step(loop(cfg.plant, 0, 1200), sh.taps[0], sh.ff_taps[0])
    assert np.degrees(np.abs(st["angle"]).max()) * 5.0 <= 15.0 * spec.swing_margin + 1e-4  # LP tolerance
    assert (st["v"].max() - 1.0) * 5.0 <= spec.max_overshoot + 1e-9
    # the same taps on the H-infinity loop are not what the LQR loop was shaped for
    other = shaped_step(loop_responses(cfg.plant, d.discrete.sys, DT, 0, 1200), sh.taps[0], sh.ff_taps[0])
    assert not np.allclose(other["v"], st["v"], atol=1e-3)


# ------------------------------------------------ the bound of a payload-blind loop over the ranges

ROBUST_DT = 0.05  # the report's period for these LPs (ROBUST_BOUND_DT): coarse periods keep them small


@functools.lru_cache(maxsize=None)
def _robust(others_budget, with_corners=True):
    cfg = DesignConfig()
    r = cfg.reference
    corners = box_corners(cfg.plant, r.m_L_range, r.L_range, r.d_factor_range) if with_corners else []
    return corners, robust_transfer_bound(cfg.plant, corners, _limit(cfg), ROBUST_DT, 15.0, others_budget)


def test_robust_bound_profiles_move_every_vehicle_alike_within_the_budgets():
    """Replayed on the continuous models (not the LP's matrices), each plant's force gives the
    nominal velocity, every swing stays within its budget, and the nominal transfer ends at rest."""
    cfg = DesignConfig()
    corners, b = _robust(16.5)
    assert len(corners) == 8 and b["plants"] == 9 and math.isfinite(b["rise_s"])
    sub = 20
    t, x_nom = _replay(cfg.plant, b["forces"][0], ROBUST_DT, sub=sub)
    n = len(b["forces"][0])
    for p, force, budget in zip([cfg.plant, *corners], b["forces"], [15.0] + [16.5] * 8):
        assert np.abs(force).max() <= _limit(cfg) * (1 + 1e-9)
        _, x = _replay(p, force, ROBUST_DT, sub=sub)
        samples = x[:, : n * sub + 1: sub]
        assert np.abs(samples[2] - x_nom[2, : n * sub + 1: sub]).max() < 1e-6
        assert np.degrees(np.abs(samples[1])).max() <= budget * (1 + 1e-6)
        assert np.degrees(np.abs(x[1])).max() <= budget * 1.02  # between samples, a hair above at most
    v = x_nom[2, ::sub]
    pre, rise = round(b["pre_s"] / ROBUST_DT), round(b["rise_s"] / ROBUST_DT)
    assert v[:pre].max() <= 0.5 + 1e-9 and v[pre + rise: n + 1].min() >= 4.5 - 1e-9
    assert abs(v[n] - 5.0) < 1e-6 and abs(np.degrees(x_nom[1, n * sub])) < 1e-6


def test_robust_bound_is_the_least_rise_and_orders_with_the_budgets():
    """One period less is infeasible; the nominal plant alone is the nominal bound; tighter corner
    budgets need more time; with the nominal bound's 0.2 s of creep below 10 % the bound for the
    whole ranges lies above a 1.55 s nominal rise, and a longer creep lowers the 10-90 % figure
    but not the time to 90 % from the edge."""
    cfg = DesignConfig()
    corners, b16 = _robust(16.5)
    _, b15 = _robust(15.0)
    _, alone = _robust(15.0, with_corners=False)
    assert alone["rise_s"] < b16["rise_s"] < b15["rise_s"]
    same_roll = round(alone["pre_s"] / ROBUST_DT)  # transfer_bound's pre-roll is in samples
    nominal = [transfer_bound(cfg.plant, _limit(cfg), ROBUST_DT, r, pre=same_roll, settle=2.5) for r in (1.2, 1.4, 1.6)]
    assert abs(alone["rise_s"] - bound_rise_at(nominal, 15.0)) <= ROBUST_DT
    shorter = robust_transfer_bound(cfg.plant, corners, _limit(cfg), ROBUST_DT, 15.0, 16.5,
                                    rise_range=(1.0, b16["rise_s"] - ROBUST_DT))
    assert shorter["rise_s"] == math.inf and shorter["forces"] == []
    assert b16["pre_s"] == pytest.approx(0.2) and b16["rise_s"] > 1.55
    creep = robust_transfer_bound(cfg.plant, corners, _limit(cfg), ROBUST_DT, 15.0, 16.5, pre_s=1.0)
    assert creep["rise_s"] < b16["rise_s"] and creep["pre_s"] + creep["rise_s"] > b16["pre_s"] + b16["rise_s"]


def test_robust_bound_refuses_to_read_an_unfinished_lp_as_infeasible(monkeypatch):
    """Only HiGHS's 'infeasible' means no; an iteration limit or numerical trouble is an error,
    not a silently longer bound."""
    import types

    import pygen.analysis.swing_bound as sb
    from pygen.core.errors import DesignError

    cfg = DesignConfig()
    monkeypatch.setattr(sb, "linprog", lambda *a, **k: types.SimpleNamespace(status=4, message="numerical difficulties",
                                                                           x=None))
    with pytest.raises(DesignError, match="did not finish"):
        sb.robust_transfer_bound(cfg.plant, [], _limit(cfg), ROBUST_DT, 15.0, 15.0)


def _sample(n, seed=0):
    from pygen.analysis.shaped import shaped_plants

    return shaped_plants(DesignConfig().plant, n, seed)


def test_fraction_bound_is_the_least_group_bound_of_disjoint_groups():
    """With at most m failures allowed, m + 1 disjoint groups, each of the least damped plants; the
    bound is the least group's, that group is feasible at it and not one period sooner, and every
    other group is infeasible one period below it (so no allowed failure set escapes the bound)."""
    from pygen.analysis.swing_bound import fraction_bound, swing_damping_rate

    cfg = DesignConfig()
    sample = _sample(20)
    fb = fraction_bound(cfg.plant, sample, 0.9, _limit(cfg), ROBUST_DT, 15.0, 16.5)
    groups = fb["groups"]
    assert fb["allowed_failures"] == 2 and len(groups) == 3 and all(len(g) == 3 for g in groups)
    members = [i for g in groups for i in g]
    assert len(set(members)) == len(members)  # disjoint
    rates = sorted(swing_damping_rate(p) for p in sample)
    assert sorted(swing_damping_rate(sample[i]) for i in members) == rates[:9]
    assert math.isfinite(fb["rise_s"])
    for g in groups:
        plants = [sample[i] for i in g]
        below = robust_transfer_bound(cfg.plant, plants, _limit(cfg), ROBUST_DT, 15.0, 16.5,
                                      rise_range=(1.0, fb["rise_s"] - ROBUST_DT))
        assert below["rise_s"] == math.inf
    found = [(r, g) for r, g in zip(fb["group_rise_s"], groups) if r is not None]  # each one lower than before
    assert [r for r, _ in found] == sorted((r for r, _ in found), reverse=True) and found[-1][0] == fb["rise_s"]
    best = found[-1][1]
    at = robust_transfer_bound(cfg.plant, [sample[i] for i in best], _limit(cfg), ROBUST_DT, 15.0, 16.5,
                               rise_range=(fb["rise_s"], fb["rise_s"]))
    assert at["rise_s"] == pytest.approx(fb["rise_s"])


def test_fraction_bound_counts_failures_and_loosens_with_the_fraction():
    """fraction 1 is one group; a lower fraction allows more failures, so more groups and a bound no
    higher; nonsense fractions are refused, and a sample as small as the failures allowed plus one
    still makes one-plant groups."""
    from pygen.analysis.swing_bound import fraction_bound
    from pygen.core.errors import DesignError

    cfg = DesignConfig()
    sample = _sample(12)
    whole = fraction_bound(cfg.plant, sample, 1.0, _limit(cfg), ROBUST_DT, 15.0, 16.5, group_size=2)
    loose = fraction_bound(cfg.plant, sample, 0.75, _limit(cfg), ROBUST_DT, 15.0, 16.5, group_size=2)
    assert whole["allowed_failures"] == 0 and len(whole["groups"]) == 1
    assert loose["allowed_failures"] == 3 and len(loose["groups"]) == 4
    assert loose["rise_s"] <= whole["rise_s"]
    for bad in (0.0, -0.5, 1.5, math.nan):
        with pytest.raises(DesignError, match="fraction"):
            fraction_bound(cfg.plant, sample, bad, _limit(cfg), ROBUST_DT, 15.0, 16.5)
    tiny = fraction_bound(cfg.plant, sample[:3], 0.2, _limit(cfg), ROBUST_DT, 15.0, 16.5)  # 2 of 3 may fail
    assert [len(g) for g in tiny["groups"]] == [1, 1, 1]


@pytest.mark.parametrize("argv, problem", [
    (["--dt", "0"], "--dt"), (["--dt", "nan"], "--dt"), (["--mc", "0"], "--mc"),
    (["--fraction", "1.5"], "--fraction"), (["--config", "/nonexistent/x.toml"], "config"),
])
def test_robust_swing_cli_refuses_bad_input_in_one_line(argv, problem, capsys):
    from pygen.analysis.robust_swing import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and problem in err[0]


def test_robust_swing_cli_prints_the_fraction_bound(capsys):
    from pygen.analysis.robust_swing import main
    from pygen.analysis.swing_bound import fraction_bound

    cfg = DesignConfig()
    assert main(["--dt", "0.05", "--mc", "20", "--fraction", "0.9"]) == 0
    out = capsys.readouterr().out
    fb = fraction_bound(cfg.plant, _sample(20), 0.9, _limit(cfg), 0.05, 15.0, 16.5)
    assert f"90 % of 20 plants (seed 0) within 16.5 deg" in out and f"nominal rise >= {fb['rise_s']:.2f} s" in out


def test_no_stiff_loop_shaper_keeps_15_and_16_5_deg_within_1_55_s_on_the_reports_plants():
    """The headline: on the 100 plants the report flies (seed 0), a nominal 15 deg with 16.5 deg on
    95 of them needs more than a 1.55 s nominal rise in front of an ideal velocity loop."""
    from pygen.analysis.swing_bound import fraction_bound

    cfg = DesignConfig()
    fb = fraction_bound(cfg.plant, _sample(100), 0.95, _limit(cfg), ROBUST_DT, 15.0, 16.5)
    assert fb["allowed_failures"] == 5 and len(fb["groups"]) == 6
    assert fb["rise_s"] > 1.55


def _least_feasible_rise_steps(cfg, plants, dt, lo, hi):
    """Brute force: every rise from lo to hi periods, one LP each; the first feasible one (or None)."""
    from pygen.analysis.swing_bound import _solve, force_responses

    pre, settle = int(round(0.2 / dt)), int(round(2.5 / dt))
    feasible = []
    for rise in range(lo, hi + 1):
        n = pre + rise + settle
        responses = [force_responses(p, dt, n) for p in (cfg.plant, *plants)]
        feasible.append(_solve(responses, [15.0] + [16.5] * len(plants), _limit(cfg), pre, rise, 5.0) is not None)
    assert feasible == sorted(feasible), "feasibility is not monotone in the rise"  # the bisection's premise
    return lo + feasible.index(True) if True in feasible else None


def test_robust_bound_with_a_feasible_low_end_searches_below_it():
    """A rise_range whose low end is already feasible must not come back as the bound: the least
    feasible rise is lower, found by brute force one period at a time."""
    cfg = DesignConfig()
    plants = [_sample(6)[1]]
    truth = _least_feasible_rise_steps(cfg, plants, ROBUST_DT, 20, 40)
    assert truth is not None and truth < 30
    for rise_range in ((1.5, 3.0), (1.5, 1.5), (truth * ROBUST_DT, 3.0), (1.0, 3.0), (1.52, 1.63)):
        b = robust_transfer_bound(cfg.plant, plants, _limit(cfg), ROBUST_DT, 15.0, 16.5, rise_range=rise_range)
        assert b["rise_s"] == pytest.approx(truth * ROBUST_DT), rise_range
        assert b["rise_steps"] == truth


def test_fraction_bound_is_the_least_group_bound_whatever_the_range_rounds_to():
    """Brute force on a small sample: fraction_bound equals the least of its groups' full bounds, each
    found one period at a time, also when rise_range[0] is not a whole number of periods (1.41 s at
    50 ms: the shortcut below the best so far must compare periods, not seconds)."""
    from pygen.analysis.swing_bound import fraction_bound

    cfg = DesignConfig()
    sample = [_sample(6)[i] for i in (2, 1)]  # least damped first; one period apart at 50 ms
    truths = [_least_feasible_rise_steps(cfg, [p], ROBUST_DT, 20, 40) for p in sample]
    for rise_range in ((1.41, 3.0), (1.0, 3.0), (1.43, 1.6)):
        fb = fraction_bound(cfg.plant, sample, 0.5, _limit(cfg), ROBUST_DT, 15.0, 16.5, rise_range=rise_range)
        assert fb["groups"] == [[0], [1]]
        assert fb["rise_s"] == pytest.approx(min(truths) * ROBUST_DT), rise_range


@pytest.mark.parametrize("fraction, n, allowed", [
    (0.95, 100, 5), (0.9, 10, 1), (0.7, 10, 3), (0.3, 10, 7), (1.0, 7, 0), (0.5, 3, 1),
    (1e-12, 4, 3), (1e-300, 2, 1), (0.01, 10, 9),
])
def test_fraction_bound_allows_the_failures_the_fraction_leaves(fraction, n, allowed):
    """At least ceil(fraction n) plants kept, at least one: 0.95 * 100 and 0.7 * 10 are whole, and a
    fraction below 1 / n keeps one plant rather than none (which indexed past the sample)."""
    from pygen.analysis.swing_bound import fraction_bound

    cfg = DesignConfig()
    fb = fraction_bound(cfg.plant, _sample(n), fraction, _limit(cfg), 0.1, 15.0, 16.5, rise_range=(1.5, 3.0))
    assert fb["allowed_failures"] == allowed and len(fb["groups"]) == allowed + 1


@pytest.mark.parametrize("argv, problem", [
    (["--seed", "-1"], "--seed"), (["--seed", "abc"], "--seed"), (["--mc", "nan"], "--mc"),
    (["--dt", "abc"], "--dt"), (["--fraction"], "--fraction"), (["--bogus"], "--bogus"),
    (["--dt", "inf"], "--dt"), (["--mc", "99999999999999999999"], "--mc"), (["--fraction", "-inf"], "--fraction"),
])
def test_robust_swing_cli_refuses_garbage_in_one_line(argv, problem, capsys):
    """Negative seeds reached numpy (a traceback) and argparse's own refusals printed usage too."""
    from pygen.analysis.robust_swing import main

    try:
        code = main(argv)
    except SystemExit as exc:  # argparse exits from inside parse_args
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and problem in err[0]


def test_an_infeasible_bound_is_stated_as_what_the_search_showed(tmp_path, capsys):
    """Budgets no transfer up to rise_range[1] meets: the CLI and section 7 said 'nominal rise >= inf s'
    and 'at least - s'; the least rise is only known to exceed the searched range."""
    from pygen.analysis.report.document import Doc
    from pygen.analysis.report.shaping import _fraction_prose
    from pygen.analysis.robust_swing import main
    from pygen.analysis.swing_bound import fraction_bound

    config = tmp_path / "tight.toml"
    config.write_text("[reference]\nmax_swing_deg = 1\nmax_swing_off_nominal_deg = 1\n")
    assert main(["--config", str(config), "--dt", "0.1", "--mc", "2", "--corners"]) == 0
    out = capsys.readouterr().out
    assert "inf" not in out and out.count("nominal rise > 3.00 s") == 2
    cfg = DesignConfig()
    fb = fraction_bound(cfg.plant, _sample(2), 0.95, _limit(cfg), 0.1, 1.0, 1.0)
    assert fb["rise_s"] == math.inf and fb["rise_range_s"] == (1.0, 3.0)
    doc = Doc()
    mc = {"fraction_within_budget": 0.5, "rise_max_s": 1.6}
    point = {"peak_swing_deg": 14.9, "rise_s": 1.5}
    _fraction_prose(doc, {"fraction_bound": fb, "monte_carlo": mc, "robust_monte_carlo": mc,
                          "points": {"hinf_shaped": point, "hinf_robust_shaped": point}})
    text = doc.blocks[0][1]
    assert "more than 3.00 s" in text and "at least -" not in text


def test_robust_swing_cli_defaults_to_the_controllers_period(tmp_path, capsys):
    """Without --dt the bound is at discretisation.dt (the prose says 'at the controller's period'),
    not a fixed 10 ms; a period outside the LPs' range is refused in one line."""
    from pygen.analysis.robust_swing import main

    config = tmp_path / "coarse.toml"
    config.write_text("[discretisation]\ndt = 0.05\n")
    assert main(["--config", str(config), "--mc", "2"]) == 0
    assert ", 50 ms: nominal rise" in capsys.readouterr().out
    config.write_text("[discretisation]\ndt = 0.001\n")
    assert main(["--config", str(config), "--mc", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "discretisation.dt" in err[0]


def _prose_data(default, robust, bound_rise=1.6):
    """Section 7's data as _fraction_prose reads it: per shaper (nominal swing, nominal rise,
    fraction within budget, worst rise over the runs)."""
    def mc(row):
        return {"fraction_within_budget": row[2], "rise_max_s": row[3]}

    fb = {"rise_s": bound_rise, "rise_range_s": (1.0, 3.0), "fraction": 0.95, "plants": 100, "allowed_failures": 5,
          "others_budget_deg": 16.5, "nominal_budget_deg": 15.0, "dt": 0.05, "groups": [[0, 1, 2]]}
    return {"fraction_bound": fb, "monte_carlo": mc(default), "robust_monte_carlo": mc(robust),
            "points": {"hinf_shaped": {"peak_swing_deg": default[0], "rise_s": default[1]},
                       "hinf_robust_shaped": {"peak_swing_deg": robust[0], "rise_s": robust[1]}}}


@pytest.mark.parametrize("default, robust, says, never", [
    # the measured figures: default 14.89 deg / 1.523 s / 48 %, robust 14.70 deg / 1.785 s / 98 %
    ((14.89, 1.523, 0.48, 1.59), (14.70, 1.785, 0.98, 1.79),
     ["does not beat it", "default shaper keeps the nominal targets (48 %", "robust preset keeps those over the "
      "ranges (98 %", "neither meets both"], ["beats it"]),
    # a robust preset over the 1.8 s rise over the runs keeps neither
    ((14.89, 1.523, 0.48, 1.59), (14.70, 1.785, 0.98, 1.85),
     ["robust preset keeps neither", "neither meets both"], ["beats it"]),
    # a robust shaper below the bound: the prose must say so instead of 'does not beat it'
    ((14.89, 1.523, 0.48, 1.59), (14.70, 1.52, 0.96, 1.6),
     ["robust preset behind the H-infinity loop flown here beats it", "the robust preset meets both"],
     ["does not beat", "neither meets both"]),
])
def test_section_7_says_what_the_flown_shapers_meet(default, robust, says, never):
    """'does not beat it' and 'neither meets both' were fixed text; they now follow the data."""
    from pygen.analysis.report.document import Doc
    from pygen.analysis.report.shaping import _fraction_prose

    doc = Doc()
    _fraction_prose(doc, _prose_data(default, robust))
    text = doc.blocks[0][1]
    assert all(s in text for s in says), text
    assert not any(s in text for s in never), text
