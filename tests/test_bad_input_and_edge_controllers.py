"""Bad input and edge controllers: malformed output markers, paths and settings give one line
before any work, edge-case controllers build strict-clean, and the q31 twin catches wrapping.

Every test here failed on the code it was written against; each carries a one-line
comment saying what is expected (and what happened before the fix).
"""
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pygen.cli.main import main
from pygen.core.errors import BuildError
from pygen.core.output_dir import MARKER, prepare_output_dir, write_output_dir

REPO = Path(__file__).resolve().parents[1]


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _fill(files):
    def fill(tmp: Path) -> None:
        for rel, data in files.items():
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp / rel).write_bytes(data)
    return fill


def _marker(out: Path, files: dict, **extra) -> None:
    (out / MARKER).write_text(json.dumps({"format": 1, "command": "build", "files": files, **extra}))


def _cli(argv, capsys):
    """rc and stderr of one in-process pygen run; a traceback fails the test with its type."""
    try:
        rc = main(argv)
    except BaseException as exc:  # noqa: BLE001 - anything that escapes is the failure
        pytest.fail(f"traceback instead of one line and exit 2: {type(exc).__name__}: {str(exc)[:200]}")
    return rc, capsys.readouterr().err


def _assert_one_line_exit_2(rc, err):
    assert rc == 2, err[-500:]
    assert len(err.strip().splitlines()) == 1 and len(err.strip()) <= 450, err[-500:]


# ----------------------------------------------------------------------------- marker crafted by a hostile user

@pytest.mark.parametrize("content", [
    '{"format": 1, "command": "build", "files": {}, "pending": []}',   # pending not an object
    '{"format": 1, "command": "build", "files": {}, "pending": "x"}',
    "[" * 100_000 + "]" * 100_000,                                      # nested too deeply for json
    json.dumps({"format": 1, "command": "build", "files": {"x" * 300: "00"}}),  # name too long
    json.dumps({"format": 1, "command": "build", "files": {"a/" * 3000 + "b": "00"}}),  # path too long
])
def test_malformed_marker_is_one_line_not_a_traceback(tmp_path, content):
    """A marker JSON cannot read as a file list is refused with a BuildError (never an
    AttributeError, RecursionError or OSError)."""
    out = tmp_path / "out"
    out.mkdir()
    (out / MARKER).write_text(content)
    try:
        prepare_output_dir(out, "build")
    except BuildError:
        return
    except BaseException as exc:  # noqa: BLE001
        pytest.fail(f"{type(exc).__name__} escapes prepare_output_dir: {str(exc)[:150]}")
    pytest.fail("prepare_output_dir accepted a malformed marker")


@pytest.mark.parametrize("force, digest", [(False, "correct"), (True, "wrong")])
def test_marker_cannot_delete_a_file_outside_through_a_symlinked_directory(tmp_path, force, digest):
    # expected: a file outside --out is never removed, whatever the marker lists (was: deleted)
    victim_dir = tmp_path / "home"
    victim_dir.mkdir()
    secret = victim_dir / "secret.txt"
    secret.write_bytes(b"S")
    out = tmp_path / "shared-out"
    out.mkdir()
    os.symlink(victim_dir, out / "link")
    _marker(out, {"link/secret.txt": _sha(b"S") if digest == "correct" else "00"})
    try:
        write_output_dir(prepare_output_dir(out, "build", force=force), _fill({"hinf.c": b"c"}))
    except BuildError:
        pass
    assert secret.read_bytes() == b"S"


def test_force_does_not_delete_an_edited_file_the_new_run_does_not_write(tmp_path):
    # expected: --force replaces edited files pygen writes again, keeps "other files" (was: deleted)
    out = tmp_path / "out"
    write_output_dir(prepare_output_dir(out, "build"), _fill({"a.c": b"generated"}))
    (out / "a.c").write_bytes(b"the user's edits")
    write_output_dir(prepare_output_dir(out, "build", force=True), _fill({"b.c": b"generated"}))
    assert (out / "a.c").read_bytes() == b"the user's edits"


# ----------------------------------------------------------------------------- path-taking flags

def test_bench_keep_refuses_a_users_directory_before_any_work(tmp_path, capsys, monkeypatch):
    # expected: --keep follows the output-directory rules (was: writes into it, overwriting user files)
    import pygen.cli.bench as bench

    keep = tmp_path / "keep"
    (keep / "dt0.01" / "modal-straight").mkdir(parents=True)
    (keep / "dt0.01" / "modal-straight" / "hinf.c").write_bytes(b"the user's hinf.c")

    def no_work(*args, **kwargs):
        raise AssertionError("bench started measuring into a user's --keep directory")

    monkeypatch.setattr(bench, "measure", no_work)
    rc, err = _cli(["bench", "--keep", str(keep), "--dt", "0.01", "--target", "cortex-m3"], capsys)
    _assert_one_line_exit_2(rc, err)
    assert (keep / "dt0.01" / "modal-straight" / "hinf.c").read_bytes() == b"the user's hinf.c"


def test_bench_keep_on_a_file_is_one_line_before_any_work(tmp_path, capsys, monkeypatch):
    # expected: one line, exit 2, before the design (was: NotADirectoryError traceback after the work)
    import pygen.cli.bench as bench

    (tmp_path / "f").write_text("user")
    monkeypatch.setattr(bench, "measure", lambda *a, **k: (_ for _ in ()).throw(AssertionError("work started")))
    rc, err = _cli(["bench", "--keep", str(tmp_path / "f"), "--target", "cortex-m3"], capsys)
    _assert_one_line_exit_2(rc, err)


@pytest.mark.parametrize("argv", [
    ["build", "--target", "host", "--out", "@/" + "x" * 300],
    ["build", "--target", "host", "--out", "@/" + "/".join(["y" * 200] * 25)],
    ["report", "--mc", "2", "--out", "@/" + "r" * 300],
    ["fil", "--target", "lpc2148", "--steps", "5", "--work", "@/" + "w" * 300],
    ["sim", "--plot", "@/" + "p" * 300 + ".png"],
])
def test_too_long_output_path_is_one_line(tmp_path, capsys, argv):
    # expected: "File name too long" as one line and exit 2 (was: OSError traceback from pathlib)
    rc, err = _cli([a.replace("@", str(tmp_path)) for a in argv], capsys)
    _assert_one_line_exit_2(rc, err)


def test_refused_build_leaves_no_directories_behind(tmp_path, capsys):
    # expected: a run that fails with exit 2 creates nothing (was: --out's parents a/b are created)
    (tmp_path / "bad.json").write_text("{")
    rc, err = _cli(["build", "--controller", str(tmp_path / "bad.json"), "--target", "host",
                    "--out", str(tmp_path / "a" / "b" / "c")], capsys)
    _assert_one_line_exit_2(rc, err)
    assert not (tmp_path / "a").exists()


# ----------------------------------------------------------------------------- generated C

@pytest.mark.parametrize("realisation", ["modal", "delta", "dense"])
def test_controller_with_zero_output_matrix_builds_strict_clean(tmp_path, capsys, realisation):
    # expected: exit 0, C strict-flag clean (was: gcc "variable 'd' set but not used" in set_output)
    k = {"A": [[0.5, 0.0], [0.0, 0.2]], "B": [[1, 0, 0], [0, 1, 0]], "C": [[0, 0], [0, 0], [0, 0]],
         "D": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "dt": 0.01}
    (tmp_path / "k.json").write_text(json.dumps(k))
    rc, err = _cli(["build", "--controller", str(tmp_path / "k.json"), "--target", "host", "--out",
                    str(tmp_path / "o"), "--realisation", realisation, "--style", "straight"], capsys)
    assert rc == 0, err


# ----------------------------------------------------------------------------- misleading messages

def test_huge_state_bound_factor_is_named_not_blamed_on_the_controller(tmp_path, capsys):
    # expected: refused naming limits.state_bound_factor (was: `pygen design` exits 0 and `pygen build`
    # says "controller: coefficients too large for float32 ... scale the controller")
    cfg = tmp_path / "c.toml"
    cfg.write_text("[limits]\nstate_bound_factor = 1e300\n")
    rc, err = _cli(["build", "--config", str(cfg), "--target", "host", "--out", str(tmp_path / "o")], capsys)
    _assert_one_line_exit_2(rc, err)
    assert "state_bound_factor" in err, err


@pytest.mark.parametrize("setting, advice", [
    ("[synthesis]\nshift = 1e300\n", "larger synthesis.shift"),
    ("[synthesis]\nmax_weight_pole = 1e-300\n", "lower synthesis.max_weight_pole"),
])
def test_infeasible_design_does_not_advise_going_further_the_same_way(tmp_path, capsys, setting, advice):
    # expected: the key is range-checked, or the advice fits the value (was: "try ... a larger
    # synthesis.shift" for shift = 1e300, "a lower synthesis.max_weight_pole" for 1e-300)
    cfg = tmp_path / "c.toml"
    cfg.write_text(setting)
    rc, err = _cli(["design", "--config", str(cfg)], capsys)
    _assert_one_line_exit_2(rc, err)
    assert advice not in err, err


def test_controller_of_the_wrong_shape_for_the_firmware_is_refused_before_compiling(tmp_path, capsys):
    # expected: one line naming the shape the firmware needs (3 errors in, 3 forces out), before any
    # compile (was: raw gcc "size of array 'pygen_check_ne_is_3' is negative" from main.c)
    k = {"A": [[0.5]], "B": [[1.0]], "C": [[1.0]], "D": [[0.1]], "dt": 0.01}
    (tmp_path / "k.json").write_text(json.dumps(k))
    rc, err = _cli(["build", "--controller", str(tmp_path / "k.json"), "--target", "lpc2148",
                    "--out", str(tmp_path / "o")], capsys)
    _assert_one_line_exit_2(rc, err)
    assert "main.c" not in err and "pygen_check" not in err, err


# ----------------------------------------------------------------------------- q31 step: edge controllers compile

# Accepted controllers whose q31 C did not compile under the strict flags: D = 0 (set_output
# converted e0 for no residual), C = 0 (it formed residuals no state reads) and an output whose
# derived bound puts (u_max_q + 1) 2^shift beyond int64 (the clamp's constant overflowed and the
# high-word window was wider than its uint32 compare).
_Q31_EDGE_CONTROLLERS = {
    "1x1 D=0": {"A": [[0.5]], "B": [[1.0]], "C": [[1.0]], "D": [[0.0]], "dt": 0.01},
    "C=0, derived bound": {"A": [[0.5, 0.0], [0.0, 0.3]], "B": [[1.0], [1.0]], "C": [[0.0, 0.0]], "D": [[1.0]],
                           "dt": 0.01},
    "3x3 C=0 D=0 rows": {"A": [[0.5, 0.0], [0.0, 0.9]], "B": [[1, 0, 0], [0, 1, 0]], "C": [[0, 0], [0, 0], [0, 0]],
                         "D": [[1, 0, 0], [0, 0, 0], [0, 0, 1]], "dt": 0.01},
    "gain only, derived bound": {"A": [[0.25]], "B": [[0.0]], "C": [[0.0]], "D": [[2.0]], "dt": 0.001},
    # an integrator-like state read by two outputs: the second read the low word of the state
    # already advanced (before: host u[1] != twin u[1] from the first step)
    "integrator shared by outputs": {"A": [[0.99999, 0.0], [0.0, 0.5]], "B": [[1.0, 0.2], [0.5, 1.0]],
                                     "C": [[1.0, 2.0], [3.0, 0.0]], "D": [[0.0, 0.0], [0.0, 0.0]], "dt": 0.01,
                                     "u_min": [-20.0, -30.0], "u_max": [20.0, 30.0]},
}


@pytest.mark.parametrize("label", sorted(_Q31_EDGE_CONTROLLERS))
def test_q31_edge_controllers_build_strict_clean_and_match_the_twin(tmp_path, capsys, label):
    # expected: exit 0 and the host C equal to the twin bit for bit (before: gcc -Werror failures,
    # "variable 'e'/'d' set but not used", "comparison is always true", an int64 constant overflow)
    import dataclasses

    import numpy as np

    from host_sim.cffi_build import build_host_module
    from host_sim.reference_q31 import Q31Reference
    from pygen.codegen.render import generate
    from pygen.codegen.spec import spec_from_json

    k = _Q31_EDGE_CONTROLLERS[label]
    (tmp_path / "k.json").write_text(json.dumps(k))
    rc, err = _cli(["build", "--controller", str(tmp_path / "k.json"), "--arithmetic", "q31", "--target", "host",
                    "--out", str(tmp_path / "o")], capsys)
    assert rc == 0, err
    code = generate(dataclasses.replace(spec_from_json(tmp_path / "k.json"), arithmetic="q31"))
    ne, nu, nx = len(k["B"][0]), len(k["C"]), len(k["A"])
    host = build_host_module(code.files, "hinf", nx, ne, nu)
    twin = Q31Reference(code.q31, code.safety.fault_after, check=True)
    rng = np.random.default_rng(3)
    E = np.float32(code.safety.max_error)
    e = (rng.uniform(-1, 1, (3000, ne)) * E).astype(np.float32)
    e[rng.random((3000, ne)) < 0.3] = E
    e[rng.random((3000, ne)) < 0.3] = -E
    e[rng.random((3000, ne)) < 0.01] = np.nan
    lo, hi = np.float32(code.safety.u_min), np.float32(code.safety.u_max)
    state = host.new_state()
    for k_, row in enumerate(e):
        if k_ == 1500:  # bumpless transfer at an extreme output and input
            u0 = np.where(rng.random(nu) < 0.5, lo, hi).astype(np.float32)
            assert host.lib.hinf_set_output(state, host.ffi.new("float[]", [float(v) for v in u0]),
                                            host.ffi.new("float[]", [float(v) for v in e[0]])) \
                == twin.set_output(u0, e[0])
        u, st = host.step(state, row)
        ut, stt = twin.step_status(row)
        assert st == stt and np.array_equal(np.float32(u).view(np.uint32), ut.view(np.uint32)), (k_, u, ut)
        assert np.all(np.isfinite(u)) and np.all((np.float32(u) >= lo) & (np.float32(u) <= hi))
        assert [state.x[i] for i in range(nx)] == list(twin.x[0])


def test_q31_state_no_scale_fits_is_named_not_a_unit_pole(tmp_path, capsys):
    # expected: one line naming the sum that does not fit (before: "state 1 has |pole| 1 >= 1", a pole
    # the controller does not have: every mantissa of the state's sum had rounded to zero)
    k = {"A": [[0.5, 0.0], [0.0, 0.2]], "B": [[1, 0, 0], [0, 1, 0]], "C": [[0, 0], [0, 0], [0, 0]],
         "D": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "dt": 0.01}
    (tmp_path / "k.json").write_text(json.dumps(k))
    rc, err = _cli(["build", "--controller", str(tmp_path / "k.json"), "--arithmetic", "q31", "--target", "host",
                    "--out", str(tmp_path / "o")], capsys)
    _assert_one_line_exit_2(rc, err)
    assert "no accumulator scale fits state 1" in err and "pole" not in err, err


# ----------------------------------------------------------------------------- lazily computed design analysis

@pytest.mark.parametrize("attribute, function", [("margins", "loop_margins"), ("bandwidth", "smallest_bandwidth")])
def test_lazy_margins_and_bandwidth_keep_the_numerical_guard(monkeypatch, attribute, function):
    # expected: a numerical failure in the margins or the bandwidth search (now computed on first
    # use, after run_design returned) is a one-line DesignError naming the stage, as it was inside
    # run_design (before: the bare LinAlgError escaped to whoever read the attribute)
    import numpy as np

    from pygen.design import pipeline  # pygen.design, the attribute, is the API function
    from pygen.core.config import config_from_dict
    from pygen.core.errors import DesignError

    design = pipeline.run_design(config_from_dict({}))

    def broken(*_args, **_kwargs):
        raise np.linalg.LinAlgError("singular matrix")

    monkeypatch.setattr(pipeline, function, broken)
    with pytest.raises(DesignError, match="failed for"):
        getattr(design, attribute)


# ----------------------------------------------------------------------------- the overflow-checked q31 twin

def _tiny_q31():
    import dataclasses

    from pygen.codegen.render import generate
    from pygen.codegen.spec import spec_from_matrices

    return generate(dataclasses.replace(spec_from_matrices("hinf", [[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.01, None),
                                        arithmetic="q31"))


def test_q31_twin_catches_a_left_shift_that_wraps_int64():
    # expected: Q31OverflowError (before: numpy wrapped 2^30 * 2^34 = 2^64 to 0 silently, the check passed)
    import dataclasses

    from host_sim.reference_q31 import Q31OverflowError, Q31Reference
    from pygen.codegen.q31 import QSum, QTerm

    code = _tiny_q31()
    broken = QSum("x", 0, 0, (QTerm("e", 0, 2**30, 1.0),), 0, 2**30, -34)
    p = dataclasses.replace(code.q31, states=(broken,))
    with pytest.raises(Q31OverflowError, match="left shift"):
        Q31Reference(p, 10, check=True).step_q31([[1]])


def test_q31_twin_catches_a_state_update_that_wraps_int64():
    # expected: Q31OverflowError (before: a full-view free state's (2^63 - 2) + 2 wrapped to -2^63,
    # whose np.abs is -2^63 itself, under the check's limit, and passed)
    import dataclasses

    import numpy as np

    from host_sim.reference_q31 import Q31OverflowError, Q31Reference
    from pygen.codegen.q31 import FREE_VIEW_LIMIT, QSum, QTerm

    code = _tiny_q31()
    p = dataclasses.replace(code.q31, states=(QSum("x", 0, 0, (QTerm("e", 0, 1, 1.0),), 0, 2**31, 0),),
                            view_limit=(FREE_VIEW_LIMIT,))
    twin = Q31Reference(p, 10, check=True)
    twin.x[:] = np.iinfo(np.int64).max - 1
    with pytest.raises(Q31OverflowError, match="wraps"):
        twin.step_q31([[2]])
