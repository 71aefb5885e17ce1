"""The Q31 fixed-point step: scaling proof, integer twin, bit identity, safety, cycles, accuracy.

* the overflow argument of :mod:`pygen.codegen.q31` checked on its own numbers, the reach bounds
  against worst-case input sequences, and 1,000,000 fuzzed steps of the integer twin with
  every intermediate checked (:class:`host_sim.reference_q31.Q31OverflowError`);
* the twin against the host C build bit for bit (random, hostile and paper inputs), and the
  emulated lpc2148 and cortex-m3 objects through both entries;
* guards, fault, saturation, anti-windup freeze, state-bound reset, bumpless transfer;
* no soft-float helper in the controller object;
* its cycle targets against the float32 build and its accuracy, from measurements;
* ``pygen build --arithmetic q31`` and its one-line errors.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest

from libfuzzer import float_list, run_harness, seed_inputs

import unicorn  # noqa: F401  (installed by scripts/setup: missing is a failure)

from host_sim.cffi_build import build_host_module
from host_sim.pil import PilRunner, build_image, compile_controller, first_difference, paper_inputs
from host_sim.reference_q31 import STATUS, Q31OverflowError, Q31Reference, f32_from_q, q_from_f32
from host_sim.controllers import Float64Controller
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.analysis.bench import closed_loop_accuracy, dc_gain_error_q31, measure_code, measure_q31
from pygen.analysis.bench.q31 import ExactStepQuantisedIO
from pygen.core.config import config_from_dict
from pygen.design.pipeline import run_design
from pygen.core.errors import BuildError, ConfigError
from designs import point_mass
from pygen.codegen.q31 import (ACC_LIMIT, INT32_MAX, LOW_MAX, STATE_LIMIT, VIEW_LIMIT, VIEW_SHIFT, near_immediate,
                               output_trim_q, reach_bounds)

NAME = "hinf"
ROOT = Path(__file__).resolve().parents[1]


@functools.lru_cache(maxsize=None)
def _design(dt):
    """The point-mass design (disturbance formulation: integral action) at ``dt``, once per process: the
    scaling proofs and the accuracy ratios below were derived on it (the default design's q31 build is
    checked by the CLI tests further down)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_design(config_from_dict(point_mass(discretisation={"dt": dt})))


def _q31(design):
    return generate(dataclasses.replace(spec_from_design(design), arithmetic="q31"))


@pytest.fixture(scope="module", params=[0.01, 0.001], ids=["10ms", "1ms"])
def pair(request):
    d = _design(request.param)
    return d, generate(spec_from_design(d)), _q31(d)


@pytest.fixture(scope="module")
def design10():
    return _design(0.01)


@pytest.fixture(scope="module")
def code10(design10):
    return _q31(design10)


@pytest.fixture(scope="module")
def host10(code10):
    return build_host_module(code10.files, NAME, 7, 3, 3)


def _hostile_inputs(code, n, seed):
    """Random errors in and beyond the guard, with NaN, infinities, subnormals and exact limits."""
    rng = np.random.default_rng(seed)
    E = np.float32(code.safety.max_error)
    e = (rng.standard_normal((n, 3)) * 0.5).astype(np.float32)
    pick = rng.random((n, 3))
    e[pick < 0.02] = np.nan
    e[(pick >= 0.02) & (pick < 0.03)] = np.inf
    e[(pick >= 0.03) & (pick < 0.04)] = -np.inf
    e[(pick >= 0.04) & (pick < 0.06)] = E
    e[(pick >= 0.06) & (pick < 0.08)] = -E
    e[(pick >= 0.08) & (pick < 0.09)] = np.nextafter(E, np.float32(np.inf))
    e[(pick >= 0.09) & (pick < 0.10)] = np.float32(1e-45)
    big = (pick >= 0.10) & (pick < 0.13)
    e[big] = (rng.uniform(-1, 1, big.sum()) * E).astype(np.float32)
    for k in range(n // 2, n, 1500):
        e[k:k + code.safety.fault_after + 2] = np.nan  # runs of rejects that reach the fault count
    return e


def _host_run(host, e):
    state = host.new_state()
    ffi = host.ffi
    u = np.empty((len(e), 3), dtype=np.float32)
    st = np.empty(len(e), dtype=np.int32)
    xs = np.empty((len(e), 7), dtype=np.int64)
    eb, ub = ffi.new("float[3]"), ffi.new("float[3]")
    for k, row in enumerate(e):
        for i in range(3):
            eb[i] = float(row[i])
        st[k] = host.lib.hinf_step(state, eb, ub)
        u[k] = list(ub)
        xs[k] = [state.x[i] for i in range(7)]
    return u, st, xs


def _twin_run(code, e):
    twin = Q31Reference(code.q31, code.safety.fault_after)
    u = np.empty((len(e), 3), dtype=np.float32)
    st = np.empty(len(e), dtype=np.int32)
    xs = np.empty((len(e), 7), dtype=np.int64)
    for k in range(len(e)):
        uk, sk = twin.step_f32(e[k:k + 1])
        u[k], st[k], xs[k] = uk[0], sk[0], twin.x[0]
    return u, st, xs


# ---------------------------------------------------------------- the scaling and its proof


def test_every_sum_and_view_fits_by_construction(pair):
    _d, _f, code = pair
    p = code.q31
    for s in p.outputs + p.states + p.feedthrough + p.set_state:
        assert s.terms, s
        for t in s.terms:
            assert 0 < abs(t.mantissa) <= INT32_MAX
        # recompute the accumulator bound from the variables' own bounds
        var_bound = {"v": p.view_bound, "w": [LOW_MAX] * 7, "e": [p.max_error_q] * 3, "d": p.d_bound_q,
                     "u": [max(max(map(abs, p.u_min_q)), max(map(abs, p.u_max_q)))] * 3}
        bound = sum(abs(t.mantissa) * var_bound[t.var][t.index] for t in s.terms) + abs(s.constant)
        assert bound == s.bound <= ACC_LIMIT
    assert all(v <= lim <= INT32_MAX for v, lim in zip(p.view_bound, p.view_limit))
    for bh, lim in zip(p.bound_hi, p.view_limit):
        assert (bh + 1) << 32 <= lim << VIEW_SHIFT  # every state the bound check lets through has its view
        assert (((bh + 1) << 32) + (1 << (VIEW_SHIFT - 1))) >> VIEW_SHIFT <= lim
        assert 2 * bh + 2 < 2**32  # the check's constants are uint32
    # a full 32-bit view only for the free 1x1 states; every other stored state below 2^62
    single = {b[0] for b in p.blocks if len(b) == 1}
    assert p.view_limit == tuple(INT32_MAX if (i in single and i not in p.freeze) else VIEW_LIMIT for i in range(7))
    assert all(((bh + 1) << 32) <= STATE_LIMIT for bh, lim in zip(p.bound_hi, p.view_limit) if lim == VIEW_LIMIT)
    # the reachable range (quantised step, worst rounding) is inside the reset bound
    assert all(r <= b for r, b in zip(p.reach, p.x_bound))
    assert all(((bh + 1) << 32) >= xq + rest for bh, xq, rest in zip(p.bound_hi, p.x_bound_q, p.x_rest))
    # free states are stored half a view quantum up (rounded views), frozen ones as they are
    assert p.x_rest == tuple(0 if i in p.freeze else 2**31 for i in range(7))
    assert p.max_error_q * 2.0**-p.e_frac == np.float32(code.safety.max_error)


def test_manifest_records_formats_and_their_bounds(pair):
    _d, _f, code = pair
    m = code.manifest.q31
    assert m["e"]["frac_bits"] == code.q31.e_frac and "guard" in m["e"]["from"]
    assert m["u"]["frac_bits"] == code.q31.u_frac and m["u"]["from"] == "force limits"
    assert len(m["states"]) == 7
    for s in m["states"]:
        assert s["reach"] <= s["x_bound"]
        assert ("anti-windup" in s["from"]) == (s["index"] in code.q31.freeze) or "block" in s["from"]
    assert all("anti-windup" in m["states"][i]["from"] for i in code.q31.freeze)
    assert all(o["bound_bits"] <= 63 for o in m["outputs"] + m["state_updates"])
    assert code.manifest.arithmetic == "q31"


def test_reach_bounds_are_attained_by_worst_case_inputs(code10):
    """The bounds are the sup over accepted inputs: the sign sequence that maximises each
    state's convolution gets within 0.5 % of it (1x1 blocks in closed form, 2x2 by l1 sum)."""
    from pygen.codegen.q31 import quantised_realisation

    p = code10.q31
    q = quantised_realisation(p, 7, 3, 3)
    E = p.max_error_q * 2.0**-p.e_frac
    exact = reach_bounds(q["F"], q["B"], p.blocks, p.freeze, E, np.zeros(7))
    for blk in p.blocks:
        idx = list(blk)
        A = np.eye(len(idx)) + q["F"][np.ix_(idx, idx)]
        Bb = q["B"][idx, :]
        if len(idx) == 1:
            a, b = A[0, 0], np.abs(Bb).sum()
            assert exact[idx[0]] == pytest.approx(b * E / (1 - a), rel=1e-12)
            continue
        N = 4000
        for r, i in enumerate(idx):
            imp = [np.linalg.matrix_power(A, N - 1 - k) @ Bb for k in range(N)]
            x = np.zeros(len(idx))
            for k in range(N):
                x = A @ x + Bb @ (E * np.sign(imp[k][r]))
            assert abs(x[r]) <= exact[i] * (1 + 1e-12)
            assert abs(x[r]) >= 0.995 * exact[i]


def test_frozen_states_are_bounded_by_the_anti_windup(pair):
    """The integrator-like states' reach comes from the conditional integration (they advance
    only in unsaturated steps), far inside their leak bound, and it is an invariant: a state at
    that bound, advanced by the worst unsaturated step, stays inside it."""
    from pygen.codegen.q31 import quantised_realisation

    _d, _f, code = pair
    p = code.q31
    q = quantised_realisation(p, 7, 3, 3)
    E = p.max_error_q * 2.0**-p.e_frac
    leak = reach_bounds(q["F"], q["B"], p.blocks, p.freeze, E, np.zeros(7))
    assert p.freeze
    for i in p.freeze:
        assert p.reach[i] < leak[i] / 20  # the leak alone would cost the view 4+ bits
        assert p.reach[i] <= p.x_bound[i]
    free = [j for j in range(7) if j not in p.freeze]
    assert all(p.reach[j] == pytest.approx(leak[j], rel=1e-6) for j in free)


def test_free_states_with_full_views_cannot_leave_their_stored_bound(pair):
    """A free 1x1 state's view may use all 32 bits (its stored word up to 2^63 - 2^32): its update
    contracts, |x+| <= |1 + f| |x| + |b| E + w <= max(|x|, leak bound), and the leak bound is
    inside the stored bound. Checked on the numbers, and by the twin (every state, view and sum
    checked) from the stored bound itself under bang-bang inputs."""
    from pygen.codegen.q31 import quantised_realisation

    _d, _f, code = pair
    p = code.q31
    q = quantised_realisation(p, 7, 3, 3)
    E = p.max_error_q * 2.0**-p.e_frac
    w = np.array(p.proof["rounding_per_step"])
    full = [i for i in range(7) if p.view_limit[i] == INT32_MAX]
    assert full
    for i in full:
        stored = ((p.bound_hi[i] + 1) << 32) * 2.0**-p.state_frac[i]
        a = abs(1.0 + q["F"][i, i])
        assert a * stored + np.abs(q["B"][i]).sum() * E + w[i] <= stored
    rng = np.random.default_rng(21)
    twin = Q31Reference(p, code.safety.fault_after, batch=64, check=True)
    top = np.array([((bh + 1) << 32) - 1 for bh in p.bound_hi], dtype=np.int64)
    start = np.array(p.x_rest, dtype=np.int64) + np.zeros((64, 7), dtype=np.int64)
    sign = rng.choice([-1, 1], size=(64, 1))
    start[:, full] = np.where(sign > 0, top[full], -top[full] - 1)
    twin.x[:] = start
    bang = rng.choice([-p.max_error_q, p.max_error_q], size=(64, 3))
    for _ in range(300):
        bang = np.where(rng.random((64, 3)) < 0.05, -bang, bang)
        _u, st = twin.step_q31(bang)
        assert not np.any(st == STATUS["STATE_RESET"])


def test_output_error_of_the_views_is_a_few_output_quanta(pair):
    """With the low-word terms of the wide (integrator-like) states, an unsaturated output is
    within 4 quanta of the exact sum of the step's own coefficients over random values of those
    states (the 32-bit views alone leave an error of up to about 35 quanta)."""
    from pygen.codegen.q31 import quantised_realisation

    _d, _f, code = pair
    p = code.q31
    q = quantised_realisation(p, 7, 3, 3)
    rng = np.random.default_rng(7)
    n = 4000
    twin = Q31Reference(p, code.safety.fault_after, batch=n)
    frac = np.array(p.state_frac)
    X = (rng.uniform(-0.02, 0.02, (n, 7)) * np.array(p.x_bound_q, dtype=float)).astype(np.int64)
    X[:, [j for j in range(7) if j not in p.freeze]] = 0  # only the wide states, whose views are refined
    X += np.array(p.x_rest, dtype=np.int64)  # stored words
    twin.x[:] = X
    e = rng.integers(-2**24, 2**24, size=(n, 3))
    u, st = twin.step_q31(e)
    x = (X - np.array(p.x_rest, dtype=np.int64)).astype(float) * 2.0**-frac
    exact = x @ q["C"].T + (e * 2.0**-p.e_frac) @ q["D"].T
    exact += np.array([math.ldexp(output_trim_q(s), -s.scale) for s in p.outputs])
    inside = (u > np.array(p.u_min_q)) & (u < np.array(p.u_max_q))
    err = np.abs(u * 2.0**-p.u_frac - exact)[inside]
    assert inside.sum() > n
    assert err.max() <= 4 * 2.0**-p.u_frac, err.max() * 2**p.u_frac


def test_constants_snap_to_arm_immediates_only_within_tolerance():
    """near_immediate: the nearest 8-bit-shifted-by-an-even-amount value within the tolerance,
    the number itself otherwise (and always when it already is one)."""
    assert near_immediate(8374696, 1 << 16) == 1 << 23
    assert near_immediate(-5497289, 85899) == -(0x54 << 16)
    assert near_immediate(1000, 0) == 1000 and near_immediate(1001, 0) == 1001
    assert near_immediate(0x3FC000, 1 << 12) == 0x3FC000  # already one: kept
    assert near_immediate(-29791311518262916, 1 << 17) == -29791311518262916  # none near: kept
    rng = np.random.default_rng(5)
    for n in rng.integers(-2**40, 2**40, 2000):
        tol = int(abs(n) >> 6)
        m = near_immediate(int(n), tol)
        assert abs(m - int(n)) <= tol
        if m != n:
            mag = abs(m)
            assert any(mag == (k << sh) for sh in range(0, 32, 2) for k in range(256) if (k << sh) == mag)


def test_snapped_constants_are_within_their_tolerance(pair):
    """An output's constant (with its rounding) moves by at most 1/256 of an output quantum, a
    frozen update's by at most 1/64 of the bias it carries; the others are exact."""
    from pygen.codegen.q31_sums import mantissa, view_bias

    _d, _f, code = pair
    p = code.q31
    for s in p.outputs:  # the default's trim is inside the limits: u_safe is the trim
        moved = abs(output_trim_q(s) - mantissa(float(code.safety.u_safe[s.index]), s.scale))
        assert moved <= (1 << (s.shift - 8) if s.shift >= 8 else 0)
    for s in p.states:
        if s.index in p.freeze:
            live = [(t.var, t.index, 0.0, 0, 0) for t in s.terms]
            bias = view_bias([t.mantissa for t in s.terms], live)
            assert abs(s.constant - bias) <= abs(bias) >> 6
        else:
            assert s.constant == 0


def test_zero_state_outputs_the_trim(code10, host10):
    """The stored zero state (free states 2^31 up) is the zero of the controller: with e = 0 the
    first output is the hover trim to within an output quantum, as the twin says bit for bit."""
    state = host10.new_state()
    assert [state.x[i] for i in range(7)] == list(code10.q31.x_rest)
    ffi = host10.ffi
    u = ffi.new("int32_t[3]")
    assert host10.lib.hinf_step_q31(state, ffi.new("int32_t[3]", [0, 0, 0]), u) == STATUS["OK"]
    twin = Q31Reference(code10.q31, code10.safety.fault_after)
    uq, _st = twin.step_q31(np.zeros((1, 3), dtype=np.int64))
    assert list(u) == list(uq[0])
    trim = code10.safety.u_safe  # the trim (inside the limits on the default design)
    assert np.all(np.abs(np.array(list(u)) * 2.0**-code10.q31.u_frac - trim) <= 2.0**-code10.q31.u_frac)


def test_clamp_fast_path_agrees_at_the_bounds(code10, host10):
    """Each output's clamp first tests the accumulator's high word against the bounds' high
    words; around u_min and u_max (both sides of that test, the words where the exact compare
    decides) the host C and the twin agree bit for bit on outputs, statuses and states."""
    p = code10.q31
    ffi = host10.ffi
    twin = Q31Reference(p, code10.safety.fault_after)
    rng = np.random.default_rng(11)
    eb, ub = ffi.new("int32_t[3]"), ffi.new("int32_t[3]")
    rest = np.array(p.x_rest, dtype=np.int64)
    checked = 0
    for k, i in ((0, 0), (1, 3), (2, 6)):  # each output and its frozen (wide) state
        for target in (p.u_min_q[k], p.u_max_q[k]):
            lo, hi = -int(p.x_bound_q[i]), int(p.x_bound_q[i])
            def out(xi):
                twin.init()
                twin.x[0, i] = xi
                return twin.step_q31(np.zeros((1, 3), dtype=np.int64))[0][0, k]
            sign = 1 if out(hi) > out(lo) else -1
            a, b = lo, hi
            while b - a > 1:  # the state word where the output crosses the bound
                mid = (a + b) // 2
                a, b = (mid, b) if sign * (out(mid) - target) < 0 else (a, mid)
            for xi in a + rng.integers(-2**35, 2**35, 300):
                x0 = rest.copy()
                x0[i] = xi
                e = rng.integers(-64, 65, 3)
                twin.init()
                twin.x[0] = x0
                uq, st = twin.step_q31(e.reshape(1, 3))
                state = host10.new_state()
                for j in range(7):
                    state.x[j] = int(x0[j])
                for j in range(3):
                    eb[j] = int(e[j])
                assert host10.lib.hinf_step_q31(state, eb, ub) == st[0]
                assert list(ub) == list(uq[0])
                assert [state.x[j] for j in range(7)] == list(twin.x[0])
                checked += int(uq[0, k] == target)
    assert checked > 50  # the window holds saturated and unsaturated steps at the bound


def test_twin_overflow_checks_fire_on_a_broken_bound(code10):
    """The checks are real: a twin whose program claims a too-small view bound is caught."""
    bad = dataclasses.replace(code10.q31, view_bound=tuple(1 for _ in code10.q31.view_bound))
    twin = Q31Reference(bad, 10)
    twin.x[:] = np.array(code10.q31.x_bound_q, dtype=np.int64)  # a state at its bound
    twin.p = dataclasses.replace(bad, outputs=tuple(
        dataclasses.replace(s, terms=tuple(dataclasses.replace(t, mantissa=INT32_MAX) for t in s.terms))
        for s in bad.outputs))
    with pytest.raises(Q31OverflowError):
        for _ in range(3):
            twin.step_q31(np.full((1, 3), code10.q31.max_error_q))


@pytest.mark.slow
def test_one_million_fuzzed_steps_no_intermediate_overflows(pair):
    """1,000 instances x 1,000 steps of guard-accepted and rejected inputs, half of them
    starting anywhere inside the state bounds; every product, partial sum, view and state is
    checked by the twin, every output is inside the limits."""
    _d, _f, code = pair
    p = code.q31
    batch, steps = 1000, 1000
    rng = np.random.default_rng(15)
    twin = Q31Reference(p, code.safety.fault_after, batch=batch, check=True)
    xb = np.array(p.x_bound_q, dtype=np.float64)
    start = (rng.uniform(-1, 1, (batch // 2, 7)) * xb).astype(np.int64)
    twin.x[: batch // 2] = start
    E = p.max_error_q
    bang = rng.choice([-E, E], size=(batch, 3))
    lo, hi = np.array(p.u_min_q), np.array(p.u_max_q)
    statuses = np.zeros(5, dtype=np.int64)
    for k in range(steps):
        mode = rng.random(batch)
        e = rng.integers(-E, E + 1, size=(batch, 3))
        flip = rng.random((batch, 3)) < 0.01
        bang = np.where(flip, -bang, bang)
        e = np.where((mode < 0.4)[:, None], bang, e)  # bang-bang: drives states to their extremes
        e = np.where((mode > 0.97)[:, None], rng.integers(-2**31, 2**31, size=(batch, 3)), e)  # rejected
        u, st = twin.step_q31(e)
        assert np.all((u >= lo) & (u <= hi))
        statuses += np.bincount(st, minlength=5)
    assert statuses.sum() == batch * steps
    assert statuses[STATUS["SATURATED"]] > 0 and statuses[STATUS["FAULT"]] >= 0
    # from rest no accepted input sequence trips the state bound (reach <= bound)
    rest = Q31Reference(p, code.safety.fault_after, batch=200, check=True)
    bang = rng.choice([-E, E], size=(200, 3))
    for _ in range(2000):
        bang = np.where(rng.random((200, 3)) < 0.02, -bang, bang)
        _u, st = rest.step_q31(bang)
        assert not np.any(st == STATUS["STATE_RESET"])


def test_conversions_match_exact_rounding():
    rng = np.random.default_rng(3)
    bits = rng.integers(0, 2**32, 200000, dtype=np.uint64).astype(np.uint32)
    with np.errstate(invalid="ignore"):
        vals = bits.view(np.float32).astype(np.float64)
    frac = 25
    keep = np.isfinite(vals) & (np.abs(vals) * 2.0**frac < 2**31 - 1)
    bits, vals = bits[keep], vals[keep]
    q = q_from_f32(bits, frac)
    for b, v, qq in zip(bits[:5000], vals[:5000], q[:5000]):
        from fractions import Fraction
        x = abs(Fraction(float(v))) * 2**frac
        r = math.floor(x + Fraction(1, 2))
        assert qq == (-r if v < 0 else r)
    ints = rng.integers(-2**31 + 1, 2**31, 100000)
    assert np.array_equal(f32_from_q(ints, frac), np.float32(ints.astype(np.float64) / 2**frac))


# ---------------------------------------------------------------- bit identity


def test_host_build_matches_the_twin_on_10000_hostile_steps(pair):
    """At both sample times: their coefficients, shifts and views differ. Every status path,
    states included."""
    _d, _f, code = pair
    host = build_host_module(code.files, NAME, 7, 3, 3)
    e = _hostile_inputs(code, 10000, seed=1)
    uh, sh, xh = _host_run(host, e)
    ut, stw, xt = _twin_run(code, e)
    assert first_difference(e, uh, ut, ("host C", "twin")) is None
    assert np.array_equal(sh, stw) and np.array_equal(xh, xt)
    counts = np.bincount(sh, minlength=5)
    assert counts[STATUS["OK"]] and counts[STATUS["SATURATED"]] and counts[STATUS["INVALID_INPUT"]] and counts[STATUS["FAULT"]]


def test_whole_paper_scenario_closed_loop_matches_the_twin(design10, code10):
    """The q31 build in the closed loop (host C, nonlinear plant), replayed through the twin, at
    10 ms (6,000 steps). At 1 ms (60,000 Python twin steps) the host build meets the twin on the
    hostile steps above, every status path included, and flies the whole scenario in
    test_closed_loop_q31_no_worse_than_float32."""
    from host_sim.plant_fast import nonlinear_plant
    from host_sim.scenarios import get_scenario
    from host_sim.controllers import CController
    from host_sim.simulate import simulate

    d, code = design10, code10
    res = simulate(CController.from_code(code), nonlinear_plant(d.config.plant), get_scenario("paper"))
    e = np.asarray(res.e, dtype=np.float32)
    twin = Q31Reference(code.q31, code.safety.fault_after, batch=1)
    u = np.empty((len(e), 3), dtype=np.float32)
    st = np.empty(len(e), dtype=np.int32)
    for k in range(len(e)):
        uk, sk = twin.step_f32(e[k:k + 1])
        u[k], st[k] = uk[0], sk[0]
    assert first_difference(e, u, res.force.astype(np.float32), ("twin", "host C")) is None
    assert np.array_equal(st, res.status)


@pytest.mark.slow
@pytest.mark.parametrize("target", ["lpc2148", "cortex-m3"])
def test_emulated_targets_match_the_twin_bit_for_bit(target, design10, code10, tmp_path):
    for fname, text in code10.files.items():
        (tmp_path / fname).write_text(text)
    obj = compile_controller(target, tmp_path, NAME, tmp_path / "obj")
    f32 = generate(spec_from_design(design10))
    e = np.concatenate([_hostile_inputs(code10, 10000, seed=2), paper_inputs(design10, f32).e])
    ut, stw, _x = _twin_run(code10, e)
    run = PilRunner(build_image(target, obj, tmp_path, NAME, tmp_path / "pil"))
    u, st = run.run(e)
    assert first_difference(e, u, ut, (target, "twin")) is None
    assert np.array_equal(st, stw)
    # the integer entry on the accepted rows, converted as the float API converts them
    ok = np.all(np.isfinite(e) & (np.abs(e) <= np.float32(code10.safety.max_error)), axis=1)
    eq = q_from_f32(np.ascontiguousarray(e[ok]).view(np.uint32), code10.q31.e_frac).astype(np.int32)
    twin = Q31Reference(code10.q31, code10.safety.fault_after)
    uq = np.array([twin.step_q31(row[None, :])[0][0] for row in eq], dtype=np.int64)
    run_q = PilRunner(build_image(target, obj, tmp_path, NAME, tmp_path / "pilq", entry="step_q31"))
    u_int, _st = run_q.run(eq)
    assert np.array_equal(u_int.astype(np.int64), uq)


def test_generated_code_is_reproducible(design10):
    a, b = _q31(design10), _q31(design10)
    assert a.files == b.files
    assert a.files["hinf.c"] != generate(spec_from_design(design10)).files["hinf.c"]


@pytest.mark.parametrize("target", ["lpc2148", "cortex-m3"])
def test_no_soft_float_helpers_in_the_controller_object(target, code10, tmp_path):
    for fname, text in code10.files.items():
        (tmp_path / fname).write_text(text)
    obj = compile_controller(target, tmp_path, NAME, tmp_path / "obj")
    nm = shutil.which("arm-none-eabi-nm")
    assert nm, "arm-none-eabi-nm missing: scripts/setup installs gcc-arm-none-eabi"
    undefined = subprocess.run([nm, "-u", str(obj)], capture_output=True, text=True, check=True).stdout.split()
    assert not [s for s in undefined if s.startswith(("__aeabi_f", "__aeabi_d", "__aeabi_i2", "__aeabi_ui2"))
                or s.endswith(("sf3", "sf2", "df3", "df2", "sfsi", "sisf"))], undefined


# ---------------------------------------------------------------- safety behaviour


def _step(host, state, e):
    eb = host.ffi.new("float[3]", [float(v) for v in e])
    ub = host.ffi.new("float[3]")
    st = host.lib.hinf_step(state, eb, ub)
    return np.array(list(ub), dtype=np.float32), st


def test_hold_fault_and_recover(code10, host10):
    state = host10.new_state()
    u_ok, st = _step(host10, state, [1.0, -0.5, 0.2])
    assert st == STATUS["OK"]
    x = [state.x[i] for i in range(7)]
    for k in range(1, code10.safety.fault_after):
        u, st = _step(host10, state, [np.nan, 0.0, 0.0])
        assert st == STATUS["INVALID_INPUT"] and np.array_equal(u, u_ok)
        assert [state.x[i] for i in range(7)] == x
    u, st = _step(host10, state, [0.0, 60.0, 0.0])
    assert st == STATUS["FAULT"]
    assert np.array_equal(u, np.float32(code10.safety.u_safe))
    assert [state.x[i] for i in range(7)] == list(code10.q31.x_rest)  # the zero state
    _u, st = _step(host10, state, [0.0, 0.0, 0.0])
    assert st == STATUS["OK"]


def test_integer_entry_equals_float_entry(code10, host10):
    e = _hostile_inputs(code10, 3000, seed=7)
    s_f, s_i = host10.new_state(), host10.new_state()
    ffi = host10.ffi
    E = np.float32(code10.safety.max_error)
    for row in e:
        u, st = _step(host10, s_f, row)
        if np.all(np.isfinite(row) & (np.abs(row) <= E)):
            eq = q_from_f32(np.ascontiguousarray(row).view(np.uint32), code10.q31.e_frac)
        else:
            eq = np.array([2**31 - 1, 0, 0])  # rejected by the integer guard too
        ui = ffi.new("int32_t[3]")
        st_i = host10.lib.hinf_step_q31(s_i, ffi.new("int32_t[3]", [int(v) for v in eq]), ui)
        assert st_i == st
        assert np.array_equal(f32_from_q(np.array(list(ui)), code10.q31.u_frac), u)
    assert [s_f.x[i] for i in range(7)] == [s_i.x[i] for i in range(7)]


def test_saturation_freezes_exactly_the_integrator_modes(code10, host10):
    freeze = code10.q31.freeze
    assert freeze, "the design has integrator-like modes to freeze"

    def warmed():
        state = host10.new_state()
        for _ in range(5):
            _step(host10, state, [0.5, 0.5, 0.5])
        return state

    # an error large enough on one axis saturates that axis's force (which axis and sign depends
    # on the controller's feedthrough, so try them)
    for axis in range(3):
        for sign in (1.0, -1.0):
            state = warmed()
            before = [state.x[i] for i in range(7)]
            e = [0.0, 0.0, 0.0]
            e[axis] = 40.0 * sign
            u, st = _step(host10, state, e)
            if st == STATUS["SATURATED"]:
                break
        else:
            continue
        break
    assert st == STATUS["SATURATED"]
    assert np.all(u >= np.float32(code10.safety.u_min)) and np.all(u <= np.float32(code10.safety.u_max))
    after = [state.x[i] for i in range(7)]
    for i in range(7):
        assert (after[i] == before[i]) == (i in freeze), i
    for _ in range(500):  # the fast modes decay out of saturation; the frozen ones move again
        held = [state.x[i] for i in freeze]
        u, st = _step(host10, state, [0.5, 0.5, 0.5])
        if st == STATUS["OK"]:
            break
        assert [state.x[i] for i in freeze] == held
    assert st == STATUS["OK"] and [state.x[i] for i in freeze] != held
    assert np.all(u >= np.float32(code10.safety.u_min)) and np.all(u <= np.float32(code10.safety.u_max))


def test_corrupted_state_is_reset(code10, host10):
    state = host10.new_state()
    bh = code10.q31.bound_hi
    # a near-integrator state beyond its bound by more than one step of its leak moves
    state.x[0] = ((bh[0] + 1) << 32) + (1 << 45)
    u, st = _step(host10, state, [0.0, 0.0, 0.0])
    assert st == STATUS["STATE_RESET"] and [state.x[i] for i in range(7)] == list(code10.q31.x_rest)
    assert np.all(np.isfinite(u))
    state.x[2] = bh[2] << 32  # inside: kept
    _u, st = _step(host10, state, [0.0, 0.0, 0.0])
    assert st != STATUS["STATE_RESET"]


def _set_output_then_step(host, twin, u0, e0):
    """``NAME_set_output(u0, e0)`` on a fresh host state and on the twin: OK on both and the
    same state words; then one host step on ``e0``, its ``(u, status)``."""
    ffi = host.ffi
    state = host.new_state()
    assert host.lib.hinf_set_output(state, ffi.new("float[3]", u0.tolist()), ffi.new("float[3]", e0.tolist())) == STATUS["OK"]
    assert twin.set_output(u0, e0) == STATUS["OK"]
    assert [state.x[i] for i in range(7)] == list(twin.x[0])
    return _step(host, state, e0)


def test_bumpless_transfer(code10, host10):
    ffi = host10.ffi
    twin = Q31Reference(code10.q31, code10.safety.fault_after)
    rng = np.random.default_rng(9)
    lo, hi = code10.safety.u_min, code10.safety.u_max
    for _ in range(50):
        u0 = np.float32(rng.uniform(lo, hi))
        e0 = np.float32(rng.normal(scale=2.0, size=3))
        u, st = _set_output_then_step(host10, twin, u0, e0)
        assert st in (STATUS["OK"], STATUS["SATURATED"])
        np.testing.assert_allclose(u, u0, atol=1e-5)
    state = host10.new_state()
    x_before = [state.x[i] for i in range(7)]
    for bad_u0 in ([np.nan, 0.0, -26.0], [0.0, 0.0, 0.0], [20.0, 0.0, -26.0], [0.0, 0.0, 3e38]):  # z = 0 N is outside
        assert host10.lib.hinf_set_output(state, ffi.new("float[3]", bad_u0), ffi.new("float[3]", [0.0] * 3)) == STATUS["INVALID_INPUT"]
        assert twin.set_output(np.float32(bad_u0), np.zeros(3, np.float32)) == STATUS["INVALID_INPUT"]
    assert host10.lib.hinf_set_output(state, ffi.new("float[3]", [0.0, 0.0, -26.0]), ffi.new("float[3]", [np.inf, 0, 0])) == STATUS["INVALID_INPUT"]
    assert [state.x[i] for i in range(7)] == x_before


# ---------------------------------------------------------------- cycles against the float32 build


@pytest.fixture(scope="module")
def cycles(pair, tmp_path_factory):
    d, f32, code = pair
    rec = paper_inputs(d, f32)
    work = tmp_path_factory.mktemp(f"q31bench{d.discrete.dt:g}")
    default = measure_code(f32, rec.e, ("lpc2148", "cortex-m3"), work / "f32")
    rows = {r["entry"]: r for r in measure_q31(code, rec.e, ("lpc2148", "cortex-m3"), work / "q31")}
    return default, rows


def _x_default(cycles, entry, target):
    default, rows = cycles
    return rows[entry]["targets"][target]["cycles"]["median"] / default["targets"][target]["cycles"]["median"]


@pytest.mark.slow
def test_lpc2148_float_api_at_most_0_35_of_float32(cycles):
    assert _x_default(cycles, "step", "lpc2148") <= 0.35


@pytest.mark.slow
def test_lpc2148_integer_entry_at_most_0_195_of_float32(cycles):
    """What it achieves on the mission default, 0.189x at 10 ms and 0.191x at 1 ms (`pygen bench`):
    guards the high-word views, the early state updates and the one-compare clamp against regressions."""
    assert _x_default(cycles, "step_q31", "lpc2148") <= 0.195


@pytest.mark.slow
def test_cortex_m3_at_most_0_5_of_float32(cycles):
    assert _x_default(cycles, "step", "cortex-m3") <= 0.5
    assert _x_default(cycles, "step_q31", "cortex-m3") <= 0.5


@pytest.mark.slow
def test_the_cycle_table_docs_q31_quotes_is_what_pygen_bench_measures(pair, cycles):
    """docs/q31.md's table of median (max) cycles, float32 against both q31 entries, per target
    and dt, is these measurements (the rows ``pygen bench`` prints)."""
    d = pair[0]
    default, rows = cycles
    doc = (ROOT / "docs" / "q31.md").read_text().splitlines()
    for target in ("lpc2148", "cortex-m3"):
        f = default["targets"][target]["cycles"]
        cells = [f"{f['median']:.0f} ({f['max']})"]
        for entry in ("step", "step_q31"):
            c = rows[entry]["targets"][target]["cycles"]
            cells.append(f"{c['median']:.0f} ({c['max']}) = {_x_default(cycles, entry, target):.3f}x")
        row = f"| {target} | {d.discrete.dt * 1e3:g} ms | " + " | ".join(cells) + " |"
        assert row in doc, f"docs/q31.md does not quote what pygen bench measures:\n{row}"


def test_exact_io_floor_quantises_like_the_api(design10, code10):
    """The floor's controller is the float64 step behind the float API's rounding: e at the
    q31 input format (half away from zero), force rounded to float32; without e_frac, e is
    only rounded to float32."""
    f32 = generate(spec_from_design(design10))
    frac = code10.q31.e_frac
    quantum = 2.0 ** -frac
    floor_q31 = ExactStepQuantisedIO(inner=Float64Controller.from_code(f32).inner, dt=0.01, e_frac=frac)
    floor_f32 = ExactStepQuantisedIO(inner=Float64Controller.from_code(f32).inner, dt=0.01)
    exact = Float64Controller.from_code(f32)
    exact_f32 = Float64Controller.from_code(f32)
    rng = np.random.default_rng(3)
    for e in [np.array([0.4 * quantum, -0.6 * quantum, 2.5 * quantum]), *rng.normal(0, 0.3, (50, 3))]:
        e32 = np.float32(e).astype(np.float64)
        e_q = np.sign(e32) * np.floor(np.abs(e32) / quantum + 0.5) * quantum
        assert np.array_equal(floor_q31.step(e), np.float32(exact.step(e_q)).astype(np.float64))
        assert np.array_equal(floor_f32.step(e), np.float32(exact_f32.step(e32)).astype(np.float64))
        # the states see exactly the quantised inputs (the float32 force alone might hide an e error)
        assert np.array_equal(floor_q31.inner.x, exact.inner.x) and np.array_equal(floor_f32.inner.x, exact_f32.inner.x)
    assert not np.array_equal(floor_q31.inner.x, floor_f32.inner.x)


@pytest.mark.slow
def test_closed_loop_q31_no_worse_than_float32(pair):
    """The angle deviation is below float32's; the velocity deviation is at most float32's or that of
    exact arithmetic behind q31's own input and output quantisation (the float32 force the float API
    returns, and e at its Q format), to a tie band of 0.5 %. Both max |dv| figures come from one
    float32 rounding of the saturated force at t = 30 s, so which of them is lower follows the last
    bits of the design, and those change with the BLAS kernel: under OpenBLAS's Prescott and
    Sandybridge kernels q31 is 0.9 % above float32 at 10 ms (3.011e-7 against 2.984e-7 m/s, on its
    floor) and 0.12 % above its floor at 1 ms; under Haswell it is at most the larger. The band is four times
    the largest excess seen and far below what a real q31 error would add (the angle, where the
    rounding of the force does not dominate, is 2-6x better than float32)."""
    d, f32, code = pair
    acc = closed_loop_accuracy(d, f32, code)
    assert acc["q31"]["max_dangle_deg"] <= acc["float32"]["max_dangle_deg"]
    tie = 1.005
    assert acc["q31"]["max_dv"] <= tie * max(acc["float32"]["max_dv"], acc["float64, q31 I/O"]["max_dv"])


def test_dc_gain_error_at_1ms_below_1e_6():
    code = _q31(_design(0.001))
    err = dc_gain_error_q31(code)
    assert 0 < err < 1e-6


# ---------------------------------------------------------------- CLI and configuration


def test_build_q31_for_every_fpu_less_target(tmp_path):
    from pygen.cli.main import main

    assert main(["build", "--arithmetic", "q31", "--out", str(tmp_path / "out")]) == 0
    import json

    m = json.loads((tmp_path / "out" / "hinf.json").read_text())
    assert m["arithmetic"] == "q31" and set(m["targets"]) == {"host", "lpc2148", "cortex-m3"}
    assert "hinf_step_q31" in (tmp_path / "out" / "hinf.h").read_text()
    assert "HINF_E_SCALE" in (tmp_path / "out" / "hinf.h").read_text()


@pytest.mark.parametrize("argv, message", [
    (["--arithmetic", "q31", "--target", "cortex-m4f"], "FPU"),
    (["--arithmetic", "q31", "--realisation", "dense"], "modal"),
    (["--arithmetic", "q31", "--style", "loops"], "straight"),
    (["--arithmetic", "fixed"], "unknown arithmetic"),
])
def test_build_q31_bad_arguments_one_line_exit_2(argv, message, tmp_path, capsys):
    from pygen.cli.main import main

    out = tmp_path / "out"
    assert main(["build", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not out.exists()


def test_config_arithmetic_key(tmp_path):
    assert config_from_dict({"target": {"arithmetic": "q31"}}).target.arithmetic == "q31"
    with pytest.raises(ConfigError, match="target.arithmetic"):
        config_from_dict({"target": {"arithmetic": "q15"}})


def test_q31_with_limits_derived_from_the_coefficients():
    """Without vehicle limits the step clamps to limits derived from the coefficients; the q31
    build takes its output format from those and stays bit-exact with its twin."""
    d = _design(0.01)
    code = generate(dataclasses.replace(spec_from_design(d), u_min=None, u_max=None, arithmetic="q31"))
    host = build_host_module(code.files, NAME, 7, 3, 3)
    e = _hostile_inputs(code, 2000, seed=11)
    uh, sh, xh = _host_run(host, e)
    ut, st, xt = _twin_run(code, e)
    assert first_difference(e, uh, ut) is None and np.array_equal(sh, st) and np.array_equal(xh, xt)
    # set_output of states whose sums shift left into a full 32-bit view: every coefficient kept,
    # host C and twin agree, and the next step outputs u0
    assert all(t.mantissa != 0 for s in code.q31.set_state for t in s.terms)
    assert any(s.shift < 0 and code.q31.view_limit[s.index] == INT32_MAX for s in code.q31.set_state)
    twin = Q31Reference(code.q31, code.safety.fault_after)
    rng = np.random.default_rng(13)
    for _ in range(30):
        u0 = np.float32(rng.uniform(code.safety.u_min, code.safety.u_max) * 0.5)
        e0 = np.float32(rng.normal(scale=0.5, size=3))
        u, _st = _set_output_then_step(host, twin, u0, e0)
        np.testing.assert_allclose(u, u0, rtol=1e-5, atol=1e-5 * float(np.max(np.abs(code.safety.u_max))))


def test_q31_identifiers_are_in_the_name_lists():
    """The firmware-clash check of pygen.core.names sees every identifier the q31 files form."""
    import re

    from pygen.codegen.spec import spec_from_matrices
    from pygen.core.names import generated_identifiers

    spec = spec_from_matrices("zq", [[0.5, 0.1], [0.0, 0.9]], [[1.0], [0.5]], [[1.0, 0.0]], [[0.1]], 0.01,
                              u_min=[-1.0], u_max=[1.0])
    text = "".join(generate(dataclasses.replace(spec, arithmetic="q31")).files.values())
    found = set(re.findall(r"\b(?:zq|ZQ)_[A-Za-z0-9_]*\b", text))
    assert "zq_step_q31" in found
    assert found <= generated_identifiers("zq"), sorted(found - generated_identifiers("zq"))


def test_sim_arithmetic_q31_prints_its_deviation(capsys, tmp_path):
    from pygen.cli.main import main

    assert main(["sim", "--arithmetic", "q31", "--json"]) == 0
    import json

    out = json.loads(capsys.readouterr().out)
    assert out["arithmetic"] == "q31" and out["deviation"]["max_dv"] < 1e-6
    assert main(["sim", "--arithmetic", "q15"]) == 2
    assert main(["sim", "--arithmetic", "q31", "--realisation", "delta"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--arithmetic" in err[0] and "modal" in err[1]


# ---------------------------------------------------------------- sanitizers


def _libfuzzer(tmp_path, code, harness, defines, runs, marker, seeds, counts=2):
    """Build ``harness`` against the q31 build with ASan and UBSan (including signed-integer
    checks), run it from the corpus ``seeds``, return the first ``counts`` counts it prints."""
    return run_harness(tmp_path, harness, code.files, [
        "-DPYGEN_STATE=hinf_state_t", "-DPYGEN_INIT=hinf_init", "-DPYGEN_INVALID_INPUT=HINF_INVALID_INPUT",
        "-DPYGEN_STATE_RESET=HINF_STATE_RESET", "-DPYGEN_FAULT=HINF_FAULT", *defines],
        runs=runs, marker=marker, seed=15, sanitizers="fuzzer,address,undefined,integer", seeds=seeds, counts=counts,
        extra_flags=("-fno-sanitize=unsigned-integer-overflow,unsigned-shift-base",))


@pytest.mark.slow
def test_libfuzzer_q31_float_api_no_sanitizer_report(tmp_path, code10):
    """NAME_step (the float API and its bit-level conversions) and NAME_set_output under
    libFuzzer with ASan and UBSan (signed overflow, shifts, implicit conversions that change
    a signed value): no report, every output inside the limits, no state reset on valid
    inputs alone, at least 400,000 vectors, set_output among them (the seeds of
    tests/test_safety.py, which say why 500 inputs)."""
    vectors, _resets, set_outputs = _libfuzzer(tmp_path, code10, "fuzz_step.c", [
        "-DPYGEN_STEP=hinf_step", "-DPYGEN_SET_OUTPUT=hinf_set_output",
        f"-DPYGEN_U_MIN={float_list(code10.safety.u_min)}", f"-DPYGEN_U_MAX={float_list(code10.safety.u_max)}",
        "-DPYGEN_EXPECT_NO_RESET"], 500, "pygen-fuzz vectors ", seed_inputs(3, (0.5, 49.0), set_output=True), counts=3)
    print(f"libFuzzer q31 float API: {vectors} vectors, {set_outputs} set_output calls, no sanitizer report")
    assert vectors >= 400_000 and set_outputs > 0, (vectors, set_outputs)


@pytest.mark.slow
def test_libfuzzer_q31_integer_entry_no_sanitizer_report(tmp_path, code10):
    """NAME_step_q31 on raw, accepted and extreme int32 inputs under ASan and UBSan: no
    report, every u_q inside the limits, no state reset, at least 400,000 vectors (every
    shaping mode of the harness on every axis from the seed corpus, then 500 mutated inputs)."""
    p = code10.q31
    vectors, accepted = _libfuzzer(tmp_path, code10, "fuzz_step_q31.c", [
        "-DPYGEN_STEP_Q31=hinf_step_q31", f"-DPYGEN_MAX_ERROR_Q={p.max_error_q}",
        f"-DPYGEN_U_MIN_Q={', '.join(map(str, p.u_min_q))}", f"-DPYGEN_U_MAX_Q={', '.join(map(str, p.u_max_q))}"],
        500, "pygen-fuzz-q31 vectors ", seed_inputs(3, (0.5,)))
    print(f"libFuzzer q31 integer entry: {vectors} vectors ({accepted} accepted), no sanitizer report")
    assert vectors >= 400_000 and accepted >= vectors // 4, (vectors, accepted)


def test_q31_refuses_io_formats_the_conversions_cannot_take(tmp_path, capsys):
    """Limits derived from huge coefficients (about 1e34 N) leave no fraction bit in an int32
    output: one line naming the force limit, exit 2, nothing written (was a ValueError)."""
    import json

    from pygen.cli.main import main
    from user_controllers import large_coefficients

    (tmp_path / "k.json").write_text(json.dumps(large_coefficients()))
    out = tmp_path / "out"
    assert main(["build", "--controller", str(tmp_path / "k.json"), "--arithmetic", "q31", "--target", "host",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "force limit" in err[0] and "fraction bits" in err[0], err
    assert not out.exists()
