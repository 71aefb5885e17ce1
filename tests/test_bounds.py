"""Finite, in-limit outputs whatever the controller: derived limits, stability refusal,
state bounds no valid input reaches, set_output clamping, float32-representable coefficients."""
import json

import numpy as np
import pytest

from host_sim.cffi_build import build_host_module
from host_sim.reference import STATUS, Float32Reference
from pygen.cli.main import main
from pygen.codegen.render import generate
from pygen.codegen.spec import STYLES, spec_from_design, spec_from_json, spec_from_matrices
from pygen.core.config import config_from_dict, load_config
from pygen.design.pipeline import run_design
from pygen.design.summary import design_to_json
from pygen.core.errors import PygenError
from pygen.codegen.realise import REALISATIONS
from designs import point_mass
from user_controllers import large_coefficients, unstable_with_limits

CODES = [(r, s) for r in REALISATIONS for s in STYLES]


@pytest.fixture(scope="module")
def design():
    # The tightness checks below (how close a sequence gets to the bound, the exact reach of a
    # real mode) were derived on the paper formulation's controller; the default (disturbance)
    # controller's freedom from resets is fuzzed in tests/test_safety.py.
    return run_design(config_from_dict(point_mass(synthesis={"formulation": "paper"})))


@pytest.fixture(scope="module")
def paper_codes(design):
    return {(r, s): generate(spec_from_design(design, realisation=r, style=s)) for r, s in CODES}


def _host(code):
    m = code.manifest.dims
    return build_host_module(code.files, code.manifest.name, m.nx, m.ne, m.nu)


def _run(host, E, state=None):
    """E through NAME_run_batch (the C loop); returns outputs, statuses and the state."""
    E = np.ascontiguousarray(E, dtype=np.float32)
    U = np.empty((len(E), host.nu), dtype=np.float32)
    status = np.empty(len(E), dtype=np.intc)
    state = host.new_state() if state is None else state
    getattr(host.lib, f"{host.name}_run_batch")(
        state, host.ffi.from_buffer("float[]", E), host.ffi.from_buffer("float[]", U),
        host.ffi.from_buffer("int[]", status), len(E))
    return U, status, state


def _in_limits(code, U):
    lo, hi = np.float32(code.safety.u_min), np.float32(code.safety.u_max)
    return bool(np.all(np.isfinite(U)) and np.all(U >= lo) and np.all(U <= hi))


def _cli_build(tmp_path, capsys, controller: dict, *extra: str) -> tuple[int, str]:
    path = tmp_path / "k.json"
    path.write_text(json.dumps(controller))
    out = tmp_path / "out"
    rc = main(["build", "--controller", str(path), "--target", "host", "--out", str(out), *extra])
    err = capsys.readouterr().err
    return rc, err


# ---- state bounds: no valid input sequence resets any realisation ---------------------------


def _worst_case_signs(code, n_steps: int) -> list[np.ndarray]:
    """Per state and output: e_t = +-E sign(h(N-1-t)), the sequence that drives that
    coordinate furthest (h the impulse response, realisation coordinates)."""
    r = code.realisation
    E = np.float32(code.safety.max_error)
    lam, V = np.linalg.eig(r.A)
    WB = np.linalg.solve(V, r.B.astype(complex))
    powers = lam[None, :] ** np.arange(n_steps)[:, None]  # (N, n)
    seqs = []
    rows = [(V[j], None) for j in range(len(lam))] + [((r.C @ V)[i], i) for i in range(r.C.shape[0])]
    for row, out in rows:
        h = ((powers * row[None, :]) @ WB).real  # h[m] = row A^m B
        if out is not None:
            h = np.vstack([r.D[out][None, :], h[:-1]])
        for sign in (1.0, -1.0):
            seqs.append((sign * E * np.sign(h[::-1])).astype(np.float32))
    return seqs


@pytest.mark.parametrize("realisation, style", CODES)
def test_no_valid_input_sequence_resets_the_state(paper_codes, realisation, style):
    """Constant, alternating and worst-case sequences at |e| = max_error (50 m/s) for
    every realisation and style: never HINF_STATE_RESET (dense and delta used to reset
    from a constant 15.07 m/s in z), outputs finite and inside the limits."""
    code = paper_codes[realisation, style]
    host = _host(code)
    E = np.float32(code.safety.max_error)
    assert E == np.float32(50.0)
    n = 400_000  # 4000 s at 10 ms: the slow modes (2.4e-4 rad/s) get most of the way
    signs = [np.array(s, np.float32) for s in np.ndindex(2, 2, 2)]
    sequences = [np.tile(E * (2 * s - 1), (n, 1)) for s in signs]
    alternating = np.where((np.arange(n) % 2 == 0)[:, None], 1.0, -1.0).astype(np.float32)
    sequences += [alternating * E * (2 * s - 1) for s in signs[:4]]
    sequences += [np.tile([0.0, 0.0, 15.07], (n, 1)), np.tile([0.0, 0.0, -15.07], (n, 1))]
    sequences += _worst_case_signs(code, 200_000)
    peak = 0.0
    for seq in sequences:
        U, status, state = _run(host, seq)
        assert not np.any(status == STATUS["STATE_RESET"]), (realisation, style, seq[0])
        assert _in_limits(code, U)
        x = np.array([state.x[i] for i in range(host.nx)])
        peak = max(peak, float((np.abs(x) / np.float32(code.safety.x_bound)).max()))
    # the bound is not vacuous: some sequence gets within 30x of it (the margin is 10x)
    assert peak > 1.0 / 30.0, peak


def test_modal_bound_is_attained_by_a_constant_error(paper_codes):
    """For a real positive mode the per-mode reach is exact: a constant error at the
    limit (in z, where the output stays inside the limits, so no mode is frozen)
    drives that mode to its reach, i.e. 1/state_bound_factor of the bound."""
    code = paper_codes["modal", "straight"]
    U, status, state = _run(_host(code), np.tile([0.0, 0.0, 50.0], (1_000_000, 1)))
    ratio = max(abs(state.x[i]) / np.float32(code.safety.x_bound[i]) for i in range(7))
    assert not np.any(status == STATUS["STATE_RESET"])
    assert 0.099 < ratio <= 0.1 + 1e-6, ratio


# ---- limits derived from the controller's own data ------------------------------------------


def test_design_json_controller_object_gets_derived_finite_bounds(tmp_path, capsys, design):
    """`pygen design --json`'s `controller` object (no trim, no limits) gets bounds from its
    coefficients, stated in the header; the whole design JSON gets the vehicle's limits."""
    whole = design_to_json(design)
    rc, err = _cli_build(tmp_path, capsys, whole["controller"])
    assert rc == 0, err
    h = (tmp_path / "out" / "hinf.h").read_text()
    assert "limits       u in [" in h and "none given" in h and "stable A (spectral radius" in h
    spec = spec_from_json(tmp_path / "k.json")
    code = generate(spec)
    assert code.safety.limits_source == "reach" and code.safety.anti_windup == "none"
    assert np.all(np.isfinite(code.safety.u_min)) and np.all(np.abs(code.safety.u_max) < 1e6)
    host = _host(code)
    rng = np.random.default_rng(3)
    U, status, _ = _run(host, rng.choice([-50.0, 50.0, np.nan, np.inf, 1e38], size=(100_000, 3)))
    assert _in_limits(code, U) and not np.any(status == STATUS["STATE_RESET"])
    # the whole output of `pygen design --json`: its trim and its config's vehicle limits
    (tmp_path / "whole.json").write_text(json.dumps(whole))
    vehicle = generate(spec_from_json(tmp_path / "whole.json"))
    paper = generate(spec_from_design(design))
    assert vehicle.safety.limits_source == "vehicle"
    assert np.array_equal(vehicle.safety.u_min, paper.safety.u_min)
    assert vehicle.files["hinf.c"].split("limits", 1)[1].split("\n")[0] == paper.files["hinf.c"].split("limits", 1)[1].split("\n")[0]


def test_large_coefficient_controller_stays_finite_and_in_its_bounds(tmp_path, capsys):
    rc, err = _cli_build(tmp_path, capsys, large_coefficients())
    assert rc == 0, err
    for realisation, style in CODES:
        code = generate(spec_from_json(tmp_path / "k.json", realisation=realisation, style=style))
        host = _host(code)
        rng = np.random.default_rng(11)
        E = rng.choice([-50.0, 50.0, 49.999, -0.0, np.nan, 3e38], size=(200_000, 3))
        U, status, _ = _run(host, E)
        assert _in_limits(code, U), (realisation, style)
        assert not np.any(status == STATUS["STATE_RESET"]), (realisation, style)
        # C and float32 twin agree bit for bit on a prefix, clamps and guards included
        ref = Float32Reference(code.realisation, code.program)
        for k in range(300):
            u_r, s_r = ref.step_status(E[k])
            assert s_r == status[k] and np.array_equal(u_r.view(np.uint32), U[k].view(np.uint32))


def test_coefficients_that_would_overflow_are_refused(tmp_path, capsys):
    k = large_coefficients()
    k["D"] = [[1e37, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]  # 50 * 1e37 overflows float32
    rc, err = _cli_build(tmp_path, capsys, k)
    assert rc == 2 and err.count("\n") == 1 and "float32" in err, err


# ---- unstable and marginal A ----------------------------------------------------------------


def _scalar(a, **extra):
    return {"A": a, "B": [[1.0]], "C": [[1.0]], "D": [[0.0]], "dt": 0.01, **extra}


@pytest.mark.parametrize("A", [
    [[1.01]], [[1.5]], [[-1.2]], [[1.0]], [[-1.0]], [[1.0 - 1e-10]],
    [[0.0, 1.0], [-1.0, 0.0]],            # complex pair on the unit circle
    [[1.1, 0.5], [-0.5, 1.1]],            # complex pair |z| = 1.21
    [[0.5, 0.0], [0.0, 1.0 + 1e-7]],      # one slightly unstable mode among stable ones
])
def test_unstable_or_marginal_A_is_refused_with_one_line(tmp_path, capsys, A):
    n = len(A)
    k = {"A": A, "B": [[1.0]] * n, "C": [[1.0] * n], "D": [[0.0]], "dt": 0.01, "u_min": [-5.0], "u_max": [5.0]}
    rc, err = _cli_build(tmp_path, capsys, k)
    assert rc == 2, err
    assert err.count("\n") == 1 and "unstable or marginal" in err and "--allow-unstable" in err
    assert not (tmp_path / "out").exists()
    # with --allow-unstable it is emitted, the header says so, the output stays clamped
    rc, err = _cli_build(tmp_path, capsys, k, "--allow-unstable")
    assert rc == 0, err
    h = (tmp_path / "out" / "hinf.h").read_text()
    assert "UNSTABLE or marginal A" in h and "--allow-unstable" in h
    code = generate(spec_from_json(tmp_path / "k.json", allow_unstable=True))
    U, status, _ = _run(_host(code), np.full((50_000, 1), 50.0))
    assert _in_limits(code, U)


def test_stable_near_marginal_A_is_accepted():
    for a in (1.0 - 1e-6, 1.0 - 2.4e-6, 0.0, -0.999):
        generate(spec_from_matrices("k", [[a]], [[1.0]], [[1.0]], [[0.0]], 0.01))


def test_float32_rounding_that_makes_A_marginal_is_refused_in_that_realisation():
    """1 - 2e-8 is stable in float64, but the dense form stores it as 1.0f; delta keeps it."""
    args = ("k", [[1.0 - 2e-8]], [[1.0]], [[1.0]], [[0.0]], 0.01)
    with pytest.raises(PygenError, match="dense realisation"):
        generate(spec_from_matrices(*args, realisation="dense", u_min=[-1.0], u_max=[1.0]))
    generate(spec_from_matrices(*args, realisation="delta", u_min=[-1.0], u_max=[1.0]))


def test_unstable_without_limits_is_refused_even_when_allowed(tmp_path, capsys):
    rc, err = _cli_build(tmp_path, capsys, _scalar([[1.05]]), "--allow-unstable")
    assert rc == 2 and "give u_min and u_max" in err and err.count("\n") == 1


@pytest.mark.parametrize("realisation, style", CODES)
def test_unstable_controller_outputs_stay_finite_and_reset(tmp_path, realisation, style):
    path = tmp_path / "k.json"
    path.write_text(json.dumps(unstable_with_limits()))
    code = generate(spec_from_json(path, realisation=realisation, style=style, allow_unstable=True))
    assert code.safety.unstable and code.safety.anti_windup == "conditional"
    host = _host(code)
    E = np.tile([50.0, -50.0, 50.0], (20_000, 1))
    U, status, _ = _run(host, E)
    assert _in_limits(code, U)
    assert np.any(status == STATUS["STATE_RESET"]), "the unstable modes hit the state bound"
    ref = Float32Reference(code.realisation, code.program)
    for k in range(2_000):
        u_r, s_r = ref.step_status(E[k])
        assert s_r == status[k] and np.array_equal(u_r.view(np.uint32), U[k].view(np.uint32)), k


# ---- set_output ----------------------------------------------------------------------------


@pytest.mark.parametrize("realisation, style", [("modal", "straight"), ("delta", "loops"), ("dense", "straight")])
@pytest.mark.parametrize("u0", [[1e30, 0.0, -26.46], [0.0, 0.0, 20.0], [-3e38, 3e38, -1e-30], [0.0, -14.0, -60.0]])
def test_set_output_clamps_targets_outside_the_limits(paper_codes, realisation, style, u0):
    code = paper_codes[realisation, style]
    host = _host(code)
    state = host.new_state()
    e0 = [0.1, -0.2, 0.05]
    u0_buf, e0_buf = host.ffi.new("float[]", u0), host.ffi.new("float[]", e0)
    assert host.lib.hinf_set_output(state, u0_buf, e0_buf) == STATUS["SATURATED"]
    expected = np.clip(np.float32(u0), np.float32(code.safety.u_min), np.float32(code.safety.u_max))
    held = np.array([state.u_last[i] for i in range(3)], np.float32)
    assert np.array_equal(held, expected)
    # the next rejected sample holds the clamped target, never the one asked for
    u, status = host.step(state, [float("nan"), 0.0, 0.0])
    assert status == STATUS["INVALID_INPUT"] and np.array_equal(np.float32(u), expected)
    ref = Float32Reference(code.realisation, code.program)
    assert ref.set_output(u0, e0) == STATUS["SATURATED"]
    assert np.array_equal(ref.x.view(np.uint32), np.array([state.x[i] for i in range(7)], np.float32).view(np.uint32))
    u_next, _ = host.step(state, e0)
    assert _in_limits(code, np.array([u_next], np.float32))


def test_set_output_refuses_infinite_targets_and_states_beyond_the_bound(paper_codes):
    code = paper_codes["modal", "straight"]
    host = _host(code)
    state = host.new_state()
    e0 = host.ffi.new("float[]", [0.0, 0.0, 0.0])
    for bad in ([np.inf, 0.0, -26.0], [0.0, np.nan, -26.0], [0.0, 0.0, -np.inf]):
        assert host.lib.hinf_set_output(state, host.ffi.new("float[]", bad), e0) == STATUS["INVALID_INPUT"]
    assert not any(state.x[i] for i in range(7))
    assert host.lib.hinf_set_output(state, host.ffi.new("float[]", [60.0, 0.0, -1.0]), host.ffi.new("float[]", [60.0, 0.0, 0.0])) \
        == STATUS["INVALID_INPUT"], "e0 beyond the input range"


def test_set_output_state_check_matches_the_reference():
    """A controller whose pinv(C) maps an in-limit target beyond the state bound."""
    spec = spec_from_matrices("k", [[0.5]], [[1e-3]], [[1e-3]], [[0.0]], 0.01, u_min=[-100.0], u_max=[100.0])
    code = generate(spec)
    host = _host(code)
    state = host.new_state()
    ref = Float32Reference(code.realisation, code.program)
    for target, expected in (([0.0], "OK"), ([1e-9], "OK"), ([90.0], "INVALID_INPUT"), ([500.0], "INVALID_INPUT")):
        s_c = host.lib.k_set_output(state, host.ffi.new("float[]", target), host.ffi.new("float[]", [0.0]))
        assert s_c == ref.set_output(target, [0.0]) == STATUS[expected], target


# ---- numbers float32 cannot hold -----------------------------------------------------------


@pytest.mark.parametrize("change, needle", [
    (dict(B=[[1e-50]]), "smallest normal float32"),
    (dict(C=[[-3e-39]]), "smallest normal float32"),
    (dict(D=[[1e39]]), "is beyond float32"),
    (dict(B=[[10**400]]), "beyond float64"),
    (dict(trim="x"), "trim: expected a list of numbers"),
    (dict(u_min=[None], u_max=[1.0]), "u_min[0]: expected a number, got None"),
    (dict(C=[[1e38]]), "too close to the float32 range"),
    (dict(dt=1e-50), "not a normal float32"),
    (dict(dt=True), "dt: expected a number, got True"),
    (dict(dt="0.01"), "dt: expected a number, got '0.01'"),
    (dict(A=[[True]]), "A[0][0]: expected a number, got True"),
    (dict(B=[[False]]), "B[0][0]: expected a number, got False"),
    (dict(trim=[True]), "trim[0]: expected a number, got True"),
    (dict(trim=[1e-45]), "smallest normal float32"),
    (dict(u_min=[-np.inf], u_max=[1.0]), "u_min[0]: -inf is not a finite number"),
    (dict(u_min=[-1.0], u_max=[True]), "u_max[0]: expected a number, got True"),
])
def test_numbers_float32_cannot_hold_are_refused(tmp_path, capsys, change, needle):
    k = {**_scalar([[0.5]]), **change}
    path = tmp_path / "k.json"
    path.write_text(json.dumps(k))
    rc = main(["build", "--controller", str(path), "--target", "host", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and needle in err, err


def test_realised_tables_are_checked_too():
    """A pinv(C) entry that float32 cannot hold is refused, not flushed to zero."""
    with pytest.raises(PygenError, match="table P"):
        generate(spec_from_matrices("k", [[0.5]], [[1e-30]], [[1e38]], [[0.0]], 0.01, realisation="delta",
                                    u_min=[-1.0], u_max=[1.0]))


@pytest.mark.parametrize("change, needle", [
    (dict(A=[[True]]), "not a number"),
    (dict(dt=True), "positive sample time"),
    (dict(dt=1e-50), "not a normal float32"),
    (dict(D=[[1e39]]), "overflows float32"),
    (dict(B=[[10 ** 400]]), "overflows float32"),
])
def test_matrix_api_refuses_what_float32_cannot_hold(change, needle):
    """The same refusals through spec_from_matrices, for controllers built in Python."""
    k = {"A": [[0.5]], "B": [[1.0]], "C": [[1.0]], "D": [[0.0]], "dt": 0.01, **change}
    with pytest.raises(PygenError, match=needle):
        generate(spec_from_matrices("k", k["A"], k["B"], k["C"], k["D"], k["dt"], u_min=[-1.0], u_max=[1.0]))


@pytest.mark.parametrize("realisation", ["delta", "dense"])
def test_defective_A_gets_a_doubling_bound(realisation):
    """A Jordan block (a triple pole at 0.5) has no eigenbasis: the doubling bound holds
    it within 5 % of 10x the exact reach (400, 200, 100 at |e| = 50), and the constant
    error that attains the reach does not reset."""
    A = [[0.5, 1.0, 0.0], [0.0, 0.5, 1.0], [0.0, 0.0, 0.5]]
    code = generate(spec_from_matrices("k", A, [[0.0], [0.0], [1.0]], [[1.0, 0.0, 0.0]], [[0.0]], 0.01,
                                       realisation=realisation))
    exact = np.array([400.0, 200.0, 100.0])
    assert np.all(code.safety.x_bound >= 10 * exact) and np.all(code.safety.x_bound <= 10.5 * exact)
    U, status, state = _run(_host(code), np.full((5000, 1), 50.0))
    assert not np.any(status == STATUS["STATE_RESET"]) and _in_limits(code, U)
    assert abs(state.x[0]) == pytest.approx(400.0, rel=1e-5)
