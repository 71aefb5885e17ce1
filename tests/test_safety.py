"""Flight safety of the generated step: guards, saturation, anti-windup, bumpless transfer, fuzzing."""
import json
import shutil

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from libfuzzer import float_list, run_harness, seed_inputs

from host_sim.cffi_build import build_host_module
from host_sim.reference import STATUS, Float32Reference, Float64Reference
from pygen.codegen.manifest import read_manifest
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.cli.main import main
from pygen.design.summary import design_to_json
from user_controllers import large_coefficients, unstable_with_limits


@pytest.fixture(scope="module")
def design(default_design):
    return default_design


@pytest.fixture(scope="module", params=[(r, s) for r in ("modal", "delta", "dense") for s in ("straight", "loops")])
def code(request, design):
    realisation, style = request.param
    return generate(spec_from_design(design, realisation=realisation, style=style))


@pytest.fixture(scope="module")
def host(code):
    return build_host_module(code.files, "hinf", 7, 3, 3)


def _c_step(host, state, e):
    u, status = host.step(state, [float(v) for v in np.asarray(e, np.float32)])
    return np.array(u, dtype=np.float32), status


def _c_state(host, state):
    return np.array([state.x[i] for i in range(7)], dtype=np.float32)


def _bits(a):
    return np.asarray(a, np.float32).view(np.uint32)


# libFuzzer inputs per case, each up to 1600 vectors. 20,000 unseeded inputs (the count before) never
# called set_output in 13 of the 19 cases and reset an unstable controller in 1 of 6. The seed corpus
# (libfuzzer.seed_inputs: errors inside and just inside the input range, steady and alternating,
# every special value on every axis, set_output targets below, inside and above the limits) reaches
# both in every case, and its edge coverage is complete from the seeds: libFuzzer's cov stops growing
# by the 7th input in 12 of the 19 cases and by the 389th in all; edge by edge (-print_coverage,
# large-coefficients modal/straight) the seeds alone cover 39 edges of the generated C against 37
# for the 20,000 unseeded inputs. 500 inputs (about 600,000 vectors) then vary the values around
# every branch (`PYGEN_FUZZ_LOGS=DIR pytest -k libfuzzer`, then `python tests/libfuzzer.py DIR`).
FUZZ_RUNS = 500
FUZZ_VECTORS = 400_000
STEP_SEEDS = seed_inputs(3, (0.5, 49.0), set_output=True)

floats32 = st.floats(width=32, allow_nan=True, allow_infinity=True, allow_subnormal=True)
near_range = st.floats(min_value=-60.0, max_value=60.0, width=32)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.one_of(floats32, near_range), st.one_of(floats32, near_range), st.one_of(floats32, near_range)),
                min_size=1, max_size=60))
def test_hypothesis_c_matches_reference_and_stays_in_limits(code, host, seq):
    ref = Float32Reference(code.realisation, code.program)
    state = host.new_state()
    lo = np.float32(code.safety.u_min)
    hi = np.float32(code.safety.u_max)
    for e in seq:
        u_c, s_c = _c_step(host, state, e)
        u_r, s_r = ref.step_status(np.array(e, dtype=np.float32))
        assert s_c == s_r
        assert np.array_equal(_bits(u_c), _bits(u_r)), (e, u_c, u_r)
        assert np.array_equal(_bits(_c_state(host, state)), _bits(ref.x))
        assert np.all(np.isfinite(u_c)) and np.all(u_c >= lo) and np.all(u_c <= hi)


vec3 = st.tuples(st.one_of(floats32, near_range), st.one_of(floats32, near_range), st.one_of(floats32, near_range))
targets = st.floats(min_value=-1e3, max_value=1e3, width=32) | floats32


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.one_of(st.tuples(st.just("step"), vec3),
                          st.tuples(st.just("set"), st.tuples(targets, targets, targets), vec3)),
                min_size=1, max_size=40))
def test_hypothesis_set_output_matches_reference_and_holds_in_limits(code, host, ops):
    """Steps and set_output calls interleaved (targets anywhere, NaN and infinities included):
    C and float32 twin agree bit for bit, and the held output never leaves the limits."""
    ref = Float32Reference(code.realisation, code.program)
    state = host.new_state()
    lo, hi = np.float32(code.safety.u_min), np.float32(code.safety.u_max)
    for op in ops:
        if op[0] == "set":
            u0, e0 = op[1], op[2]
            s_c = host.lib.hinf_set_output(state, host.ffi.new("float[]", [float(v) for v in np.float32(u0)]),
                                           host.ffi.new("float[]", [float(v) for v in np.float32(e0)]))
            assert s_c == ref.set_output(np.float32(u0), np.float32(e0))
        else:
            u_c, s_c = _c_step(host, state, op[1])
            u_r, s_r = ref.step_status(np.array(op[1], dtype=np.float32))
            assert s_c == s_r and np.array_equal(_bits(u_c), _bits(u_r))
        held = np.array([state.u_last[i] for i in range(3)], np.float32)
        assert np.array_equal(_bits(held), _bits(ref.u_last))
        assert np.array_equal(_bits(_c_state(host, state)), _bits(ref.x))
        assert np.all(np.isfinite(held)) and np.all(held >= lo) and np.all(held <= hi)


def test_non_finite_input_holds_output_then_faults_then_recovers(code, host):
    state = host.new_state()
    for _ in range(50):
        u_good, status = _c_step(host, state, [0.2, -0.1, 0.05])
    assert status == STATUS["OK"]
    x_before = _c_state(host, state)
    fault_after = code.safety.fault_after
    for k in range(1, fault_after):
        u, status = _c_step(host, state, [np.nan, 0.0, 0.0] if k % 2 else [0.0, np.inf, 0.0])
        assert status == STATUS["INVALID_INPUT"]
        assert np.array_equal(_bits(u), _bits(u_good)), "last valid output is held"
        assert np.array_equal(_bits(_c_state(host, state)), _bits(x_before)), "state untouched"
    u, status = _c_step(host, state, [0.0, 0.0, 1e6])  # absurd magnitude counts too
    assert status == STATUS["FAULT"]
    assert np.array_equal(_bits(u), _bits(np.float32(code.safety.u_safe)))
    assert not _c_state(host, state).any(), "state reset on fault"
    u, status = _c_step(host, state, [0.0, 0.0, 0.0])
    assert status == STATUS["OK"]
    assert np.allclose(u, code.safety.u_safe, atol=1e-6), "resumes from hover"


def test_status_strings_come_from_one_list(host):
    for name, value in STATUS.items():
        text = host.ffi.string(host.lib.hinf_status_str(value)).decode()
        assert text == f"HINF_{name}"
        assert getattr(host.lib, f"HINF_{name}") == value


def test_saturation_clamps_and_freezes_the_integrator_modes(code, host):
    e = [20.0, 0.0, 0.0]  # far beyond what the 13 N lateral limit can serve
    state = host.new_state()
    for _ in range(100):
        _, status = _c_step(host, state, e)
    assert status == STATUS["SATURATED"]
    before = _c_state(host, state)
    for _ in range(500):
        u, status = _c_step(host, state, e)
    assert status == STATUS["SATURATED"] and u[0] == np.float32(code.safety.u_max[0])
    after = _c_state(host, state)
    Q = code.safety.Q
    assert Q.any(), "the paper controller has integrator-like modes (the W_S poles)"
    # the state increment has no component along the integrator-like modes
    drift = Q @ (after.astype(float) - before.astype(float))
    assert np.abs(drift).max() <= 1e-5 * max(1.0, np.abs(after).max())
    if code.safety.freeze:
        assert np.array_equal(_bits(after[list(code.safety.freeze)]), _bits(before[list(code.safety.freeze)]))


def test_saturation_scenario_recovers_without_windup():
    """12 m/s against an 8 N head wind, nonlinear plant, C controller (integral-action design)."""
    from pygen.analysis.antiwindup import saturation_run

    with_aw = saturation_run("disturbance", "conditional")
    without = saturation_run("disturbance", "none")
    assert min(with_aw.longest_saturation, without.longest_saturation) >= 5.0, "limit active for 5 s or more"
    assert without.overshoot > 2.0, "without anti-windup the wound-up modes overshoot"
    assert with_aw.overshoot < 0.1 * without.overshoot
    assert with_aw.settling_time is not None and without.settling_time is not None
    assert with_aw.settling_time < 0.5 * without.settling_time


def test_corrupted_state_is_reset(code, host):
    state = host.new_state()
    _c_step(host, state, [0.1, 0.1, 0.1])
    state.x[0] = 2.0 * float(np.float32(code.safety.x_bound[0]))
    u, status = _c_step(host, state, [0.1, 0.1, 0.1])
    assert status == STATUS["STATE_RESET"]
    assert np.all(np.isfinite(u))
    assert not _c_state(host, state).any()
    state.x[3] = float("nan")
    _, status = _c_step(host, state, [0.0, 0.0, 0.0])
    assert status == STATUS["STATE_RESET"]


@pytest.mark.parametrize("u0", [[1.5, -2.0, -24.0], [0.0, 0.0, -26.46], [-8.0, 5.0, -30.0]])
def test_bumpless_set_output(code, host, u0):
    state = host.new_state()
    for _ in range(200):
        _c_step(host, state, [1.0, -0.5, 0.3])  # some history to overwrite
    e0 = [0.05, -0.02, 0.01]
    e0_buf = host.ffi.new("float[]", e0)
    u0_buf = host.ffi.new("float[]", u0)
    assert host.lib.hinf_set_output(state, u0_buf, e0_buf) == STATUS["OK"]
    u, status = _c_step(host, state, e0)
    assert status == STATUS["OK"]
    np.testing.assert_allclose(u, u0, atol=2e-4 * max(1.0, np.abs(u0).max()))
    # the float32 reference agrees bit for bit, the float64 design to rounding
    ref = Float32Reference(code.realisation, code.program)
    ref.set_output(u0, e0)
    assert np.array_equal(_bits(ref.step(e0)), _bits(u))
    f64 = Float64Reference.from_generated(code)
    f64.set_output(u0, e0)
    np.testing.assert_allclose(f64.step(e0), u0, atol=1e-9)
    bad = host.ffi.new("float[]", [np.nan, 0.0, 0.0])
    x_before = _c_state(host, state)
    assert host.lib.hinf_set_output(state, bad, e0_buf) == STATUS["INVALID_INPUT"]
    assert np.array_equal(_bits(_c_state(host, state)), _bits(x_before))


def test_float64_controller_mirrors_the_safety_logic(code):
    f64 = Float64Reference.from_generated(code)
    ref = Float32Reference(code.realisation, code.program)
    rng = np.random.default_rng(5)
    seq = rng.normal(scale=4.0, size=(2000, 3))
    seq[500:520] = np.nan
    statuses64, statuses32, err = [], [], 0.0
    for e in seq:
        u64, s64 = f64.step_status(e)
        u32, s32 = ref.step_status(e.astype(np.float32))
        statuses64.append(s64)
        statuses32.append(s32)
        err = max(err, float(np.abs(u64 - u32).max()))
    assert statuses64.count(STATUS["FAULT"]) == statuses32.count(STATUS["FAULT"]) > 0
    assert STATUS["SATURATED"] in statuses64
    assert err < 1e-2  # float32 vs float64 through saturation switching


FUZZ_CASES = (
    [("design", r, st) for r in ("modal", "delta", "dense") for st in ("straight", "loops")]
    + [("large-coefficients", r, st) for r in ("modal", "delta", "dense") for st in ("straight", "loops")]
    + [("unstable", r, st) for r in ("modal", "delta", "dense") for st in ("straight", "loops")]
    + [("design-controller-object", "modal", "straight")]
)


def _controller_json(kind, design):
    """What the user hands to `pygen build --controller` for each fuzzed case."""
    if kind == "large-coefficients":
        return large_coefficients(), []
    if kind == "unstable":
        return unstable_with_limits(), ["--allow-unstable"]
    return design_to_json(design)["controller"], []


def _emit(tmp_path, kind, realisation, style, design):
    """hinf.{h,c} and the manifest: from the design, or through `pygen build --controller`."""
    if kind == "design":
        code = generate(spec_from_design(design, realisation=realisation, style=style))
        for name, text in code.files.items():
            (tmp_path / name).write_text(text)
        return code.manifest
    controller, extra = _controller_json(kind, design)
    (tmp_path / "k.json").write_text(json.dumps(controller))
    out = tmp_path / "out"
    rc = main(["build", "--controller", str(tmp_path / "k.json"), "--target", "host", "--out", str(out),
               "--realisation", realisation, "--style", style, *extra])
    assert rc == 0
    for name in ("hinf.h", "hinf.c"):
        shutil.copy(out / name, tmp_path / name)
    return read_manifest(out / "hinf.json")


@pytest.mark.slow
@pytest.mark.parametrize("kind, realisation, style", FUZZ_CASES)
def test_libfuzzer_step_and_set_output_no_sanitizer_report(tmp_path, design, kind, realisation, style):
    """libFuzzer with ASan+UBSan: every output finite and within the limits for every vector
    (at least FUZZ_VECTORS, set_output among them), for every realisation and style of the
    design and of controllers given with --controller; stable controllers never reset on
    valid inputs alone."""
    manifest = _emit(tmp_path, kind, realisation, style, design)
    lim = manifest.safety
    stable = kind != "unstable"
    vectors, resets, set_outputs = run_harness(tmp_path, "fuzz_step.c", {}, [
        "-DPYGEN_STATE=hinf_state_t", "-DPYGEN_INIT=hinf_init", "-DPYGEN_STEP=hinf_step",
        "-DPYGEN_SET_OUTPUT=hinf_set_output", f"-DPYGEN_U_MIN={float_list(lim.u_min)}",
        f"-DPYGEN_U_MAX={float_list(lim.u_max)}", "-DPYGEN_INVALID_INPUT=HINF_INVALID_INPUT",
        "-DPYGEN_STATE_RESET=HINF_STATE_RESET", *(["-DPYGEN_EXPECT_NO_RESET"] if stable else [])],
        runs=FUZZ_RUNS, marker="pygen-fuzz vectors ", seeds=STEP_SEEDS, counts=3)
    print(f"libFuzzer {kind} {realisation}/{style}: {vectors} vectors, {set_outputs} set_output calls, "
          f"{resets} state resets, no sanitizer report")
    assert vectors >= FUZZ_VECTORS and set_outputs > 0, (vectors, set_outputs)
