"""Hostile input: every case is one line on stderr, exit code 2, no traceback.

The cases run ``pygen.cli.main.main`` in-process (the ``cli`` fixture of
conftest.py). Config cases are TOML files given to ``pygen design``;
controller cases are JSON files given to ``pygen build --controller``; name
cases are ``pygen build --name``; flag cases are the other commands' options.
Cases that used to be *accepted although wrong* assert the specific message.
"""
import json
import os

import pytest

from designs import POINT_MASS_TOML, point_mass
from pygen.core.config import config_from_dict
from pygen.design.pipeline import run_design
from pygen.design.summary import design_to_json


# --------------------------------------------------------------------- config files

def _toml(text):
    return lambda: text.encode("utf-8")


CONFIG_CASES = {
    # undecodable or not a config at all
    "latin-1 config": (lambda: "[plant]\n# caf\xe9\nm_L = 0.2\n".encode("latin-1"), "not UTF-8 text"),
    "random binary": (lambda: bytes(range(128, 256)) * 16 + bytes(range(256)), "not UTF-8 text"),
    "NUL bytes": (lambda: b"[plant]\x00\nm_L = 1\n", "invalid TOML"),
    "2 MB config": (lambda: b"# " + b"x" * (2 << 20) + b"\n", "larger than 1024 kB"),
    "50 MB string value": (lambda: b'[target]\nname = "' + b"a" * (50 << 20) + b'"\n', "larger than 1024 kB"),
    "deeply nested arrays": (lambda: b"[weights]\nw_bs = " + b"[" * 50_000 + b"]" * 50_000 + b"\n", "invalid TOML"),
    "900 kB array value": (_toml("[weights]\nw_bs = [" + ",".join(["1.0"] * 200_000) + "]\n"),
                           "weights.w_bs: expected a list of 3 numbers, got <list of 200000 items>"),
    "900 kB name": (_toml('[target]\nname = "' + "a" * 900_000 + '"\n'), "characters long; at most 20"),
    "ragged array": (_toml("[weights]\nw_bs = [1, [2, 3], 4]\n"), "weights.w_bs[1]: expected a number"),
    "table as number": (_toml("[plant]\nm_L = {a = 1}\n"), "plant.m_L: expected a number"),
    "section as number": (_toml("limits = 3\n"), "limits: expected a table"),
    "huge integer": (_toml("[plant]\nm_L = 1" + "0" * 400 + "\n"), "plant.m_L: must be finite"),
    "huge order": (_toml("[reduction]\norder = 99999999999999999999\n"), "reduction.order: <integer of 20 digits>"),
    "negative dt": (_toml("[discretisation]\ndt = -1\n"), "discretisation.dt: must be > 0"),
    # numerical failures deep in the pipeline
    "m_L = 1e300": (_toml("[plant]\nm_L = 1e300\n"), "plant: the hover force"),
    "L = 1e-300": (_toml("[plant]\nL = 1e-300\n"), "hover linearisation failed for [plant]"),
    "g = 1e300": (_toml("[plant]\ng = 1e300\n"), "does not fit the float32 C"),
    "dt = 1e300": (_toml("[discretisation]\ndt = 1e300\n"), "discretisation.dt: 1e+300 s is above 60 s"),
    "thrust_to_weight = 1e300": (_toml("[limits]\nthrust_to_weight = 1e300\n"), "limits.thrust_to_weight: the thrust limit"),
    # accepted although wrong
    "gamma_max = 1e-6": (_toml("[synthesis]\ngamma_max = 1e-6\n"),
                         "synthesis.gamma_max: infeasible: the best achievable gamma is 0.0134607"),
    "max_error = 1e-46": (_toml("[limits]\nmax_error = 1e-46\n"), "limits.max_error: must be in [1e-06, 10000] m/s"),
    "max_error = 1e39": (_toml("[limits]\nmax_error = 1e39\n"), "limits.max_error: must be in [1e-06, 10000] m/s"),
    "fault_after = 2**40": (_toml(f"[limits]\nfault_after = {2**40}\n"),
                            "limits.fault_after: must be in [1, 4294967295] samples"),
    "target.name = __x": (_toml('[target]\nname = "__x"\n'), "target.name: '__x' must not start with an underscore"),
    "integrator_cutoff = 1e300": (_toml("[limits]\nintegrator_cutoff = 1e300\n"),
                                  "limits.integrator_cutoff: 1e+300 rad/s is above the Nyquist frequency"),
    # misleading before
    "dt = 1e-300": (_toml("[discretisation]\ndt = 1e-300\n"), "discretisation.dt: 1e-300 s is below 1e-06 s"),
    "d = 0": (_toml(POINT_MASS_TOML + "[plant]\nd = 0\n"), "set reduction.order = 16 (the full order)"),
}


@pytest.mark.parametrize("case", sorted(CONFIG_CASES))
def test_hostile_config(tmp_path, cli, case):
    content, needle = CONFIG_CASES[case]
    path = tmp_path / "hostile.toml"
    path.write_bytes(content())
    cli("design", "--config", path).assert_one_line_error("design", needle)


def test_config_that_is_a_directory_or_missing_or_unreadable(tmp_path, cli):
    cli("design", "--config", tmp_path).assert_one_line_error("design", "cannot read configuration")
    cli("design", "--config", tmp_path / "nope.toml").assert_one_line_error("design", "No such file")
    locked = tmp_path / "locked.toml"
    locked.write_text("")
    locked.chmod(0)
    if os.geteuid() != 0:  # root reads anything; the directory case above covers the read failure
        cli("design", "--config", locked).assert_one_line_error("design", "Permission denied")


def test_empty_config_is_the_default_design(tmp_path, cli):
    path = tmp_path / "empty.toml"
    path.write_bytes(b"")
    r = cli("design", "--config", path)
    default = cli("design")
    assert r.code == 0 and "gamma              0.0134607" in r.out, r.err
    assert [l for l in r.out.splitlines() if not l.startswith("  time")] == \
        [l for l in default.out.splitlines() if not l.startswith("  time")]


def test_full_order_needs_no_stable_controller():
    """d = 0: the full controller is unstable, so it cannot be reduced (the error above says to keep
    the full order); at the full order the design goes through instead of repeating that advice."""
    d = run_design(config_from_dict(point_mass(plant={"d": 0.0}, reduction={"order": 16})))
    assert d.reduction.controller.nstates == 16
    assert all(p.real < 0 for p in d.reduction.closed_loop_poles)


# --------------------------------------------------------------------- --controller files

@pytest.fixture(scope="module")
def design_json(default_design):
    return design_to_json(default_design)


def _with(key, i, j, value):
    def make(d):
        k = json.loads(json.dumps(d["controller"]))
        k[key][i][j] = value
        return json.dumps(k)
    return make


def _replace_first(key, token):
    def make(d):
        k = d["controller"]
        text = json.dumps(k)
        return text.replace(json.dumps(k[key][0][0]), token, 1)
    return make


def _controller(**changes):
    def make(d):
        k = dict(d["controller"], **changes)
        return json.dumps({key: v for key, v in k.items() if v is not None})
    return make


CONTROLLER_CASES = {
    "entry 1e39": (_with("A", 0, 0, 1e39), "A[0][0]: 1e+39 is beyond float32"),
    "entry 10**400": (_replace_first("A", "1" + "0" * 400), "A[0][0]: <integer of 401 digits> is beyond float64"),
    "entry Infinity": (_replace_first("B", "Infinity"), "B[0][0]: inf is not a finite number"),
    "entry -Infinity": (_replace_first("B", "-Infinity"), "B[0][0]: -inf is not a finite number"),
    "entry NaN": (_replace_first("C", "NaN"), "C[0][0]: nan is not a finite number"),
    "entry -1e39 in D": (_with("D", 2, 2, -1e39), "D[2][2]: -1e+39 is beyond float32"),
    "C with an overflowing pseudo-inverse": (
        lambda d: json.dumps(dict(d["controller"], C=[[1e-300 if v else 0.0 for v in row] for row in d["controller"]["C"]])),
        "below the smallest normal float32"),  # refused before its pseudo-inverse could overflow
    "dt true": (_controller(dt=True), "dt: expected a number, got True"),
    "dt string": (_controller(dt="0.01"), "dt: expected a number"),
    "ragged A": (_controller(A=[[1.0, 2.0], [3.0]]), "A: ragged matrix"),
    "empty A": (_controller(A=[]), "A: expected a non-empty matrix"),
    "zero-column B": (_controller(B=[[] for _ in range(7)]), "B: expected a non-empty matrix"),
    "object inside A": (_controller(A=[[{"x": 1}]]), "A[0][0]: expected a number"),
    "wrong shapes": (_controller(A=[[0.5]]), "inconsistent shapes"),
    "missing D": (_controller(D=None), "controller object lacks D"),
    "code in method": (_controller(method="*/ int evil; /*"), "method: expected a short name"),
    "1 MB method": (_controller(method="x" * (1 << 20)), "(1048576 characters)"),
    "u_min beyond float32": (_controller(u_min=[-1e39, -1.0, -1.0], u_max=[1.0, 1.0, 1.0]), "u_min[0]: -1e+39"),
    "top level a list": (lambda d: "[1, 2, 3]", "expected a JSON object, got list"),
    "empty file": (lambda d: "", "invalid JSON"),
    "nested 100000 deep": (lambda d: "[" * 100_000 + "]" * 100_000, "nested too deeply"),
    "9 MB file": (lambda d: '{"A": [' + ",".join(["1.0"] * 2_300_000) + "]}", "larger than 8 MB"),
    "code in config_hash": (lambda d: json.dumps(dict(d, config_hash="*/ evil")), "config_hash: expected a hex digest"),
    "gamma a string": (lambda d: json.dumps(dict(d, gamma="big")), "gamma: expected a number"),
}


@pytest.mark.parametrize("case", sorted(CONTROLLER_CASES))
def test_hostile_controller_file(tmp_path, cli, design_json, case):
    make, needle = CONTROLLER_CASES[case]
    path = tmp_path / "k.json"
    path.write_text(make(design_json))
    r = cli("build", "--controller", path, "--target", "host", "--out", tmp_path / "o")
    r.assert_one_line_error("build", needle)
    assert not (tmp_path / "o").exists()


def test_controller_file_not_utf8_or_a_directory(tmp_path, cli):
    path = tmp_path / "k.json"
    path.write_bytes('{"A": "caf\xe9"}'.encode("latin-1"))
    cli("build", "--controller", path, "--target", "host", "--out", tmp_path / "o").assert_one_line_error(
        "build", "not UTF-8 text")
    cli("build", "--controller", tmp_path, "--target", "host", "--out", tmp_path / "o").assert_one_line_error(
        "build", "cannot read controller file")


def test_whole_design_output_with_infinity_outside_the_matrices_builds(tmp_path, cli, design_json):
    """NaN/Infinity are refused where a number goes into the C, not in the report beside it."""
    path = tmp_path / "design.json"
    path.write_text(json.dumps(dict(design_json, report={"disk_gain_margin": float("inf")})))
    r = cli("build", "--controller", path, "--target", "host", "--out", tmp_path / "o")
    assert r.code == 0, r.err
    assert (tmp_path / "o" / "hinf.c").is_file()


def test_config_and_controller_together_are_refused(tmp_path, cli, design_json):
    k = tmp_path / "k.json"
    k.write_text(json.dumps(design_json["controller"]))
    cfg = tmp_path / "c.toml"
    cfg.write_text("")
    cli("build", "--config", cfg, "--controller", k, "--target", "host", "--out", tmp_path / "o").assert_one_line_error(
        "build", "--config and --controller exclude each other")


# --------------------------------------------------------------------- --name

NAME_CASES = {
    "_": "must not start with an underscore",
    "__x": "must not start with an underscore",
    "_Foo": "must not start with an underscore",
    "a" * 250: "250 characters long; at most 20",
    "a" * 21: "21 characters long",
    "": "must not be empty",
    "Hinf": "lower-case C identifier",
    "9lives": "lower-case C identifier",
    "hinf\n": "lower-case C identifier",
    "h\u00e9": "lower-case C identifier",
    "a-b": "lower-case C identifier",
    "hinf_": "must not contain '__' or end in '_'",
    "a__b": "must not contain '__'",
    "int": "C or C++ keyword",
    "static": "C or C++ keyword",
    "class": "C or C++ keyword",
    "board": "firmware's own 'board' namespace",
    "board_read": "firmware's own 'board' namespace",
    "pygen": "firmware's own 'pygen' namespace",
    "pygen_board": "firmware's own 'pygen' namespace",
    "port": "shadow the firmware's own port.h",
    "armv7m": "shadow the firmware's own armv7m.h",
    "stdint": "shadow the C standard header <stdint.h>",
    "math": "shadow the C standard header <math.h>",
    "strafe": "reserved by the C library",
    "memo": "reserved by the C library",
}


@pytest.mark.parametrize("name", sorted(NAME_CASES))
def test_hostile_name(tmp_path, cli, name):
    r = cli("build", "--name", name, "--target", "host", "--out", tmp_path / "o")
    r.assert_one_line_error("build", NAME_CASES[name])
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------- other flags

FLAG_CASES = [
    (["build", "--target", "x86"], "unknown target 'x86'"),
    (["build", "--realisation", "fancy"], "unknown realisation 'fancy'"),
    (["build", "--style", "weird"], "unknown code style 'weird'"),
    (["build", "--bogus"], "unrecognized arguments: --bogus"),
    (["design", "--config"], "argument --config: expected one argument"),
    (["build", "--controller", ""], "cannot read controller file"),
    (["design", "extra"], "unrecognized arguments: extra"),
    (["report", "--mc", "abc"], "--mc: expected a whole number"),
    (["report", "--mc", "0"], "--mc: must be in [1, 1000000]"),
    (["report", "--jobs", "9" * 30], "--jobs: must be in [1, 256], got <integer of 30 digits>"),
    (["report", "--seed", "-1"], "--seed: must be in [0, 2**128 - 1]"),
    (["sim", "--dt", "nan"], "--dt: must be a positive number"),
    (["sim", "--dt", "1e-300"], "discretisation.dt: 1e-300 s is below 1e-06 s"),
    (["sim", "--seed", "1e5"], "--seed: expected a whole number"),
    (["sim", "--seed", str(2**200)], "--seed: must be in [0, 2**128 - 1]"),
    (["bench", "--dt", "0"], "--dt: must be a positive number"),
    (["bench", "--qemu", "-5"], "--qemu: expected a number of steps in [0, 60000]"),
    (["bench", "--qemu", "x"], "argument --qemu: invalid int value"),
]


@pytest.mark.parametrize("argv, needle", FLAG_CASES, ids=[" ".join(a)[:40] for a, _ in FLAG_CASES])
def test_hostile_flag(tmp_path, cli, argv, needle):
    command = argv[0]
    extra = ["--out", str(tmp_path / "o")] if command == "build" else []
    cli(*argv, *extra).assert_one_line_error(command, needle)


def test_report_out_file_is_refused_before_any_work(tmp_path, cli, monkeypatch):
    """`pygen report --out FILE` fails at once: the report is never started."""
    import pygen.analysis.report

    def never(*args, **kwargs):
        raise AssertionError("the report was started")

    monkeypatch.setattr(pygen.analysis.report, "build_report", never)
    blocker = tmp_path / "file"
    blocker.write_text("mine")
    cli("report", "--out", blocker).assert_one_line_error("report", "exists and is not a directory")
    assert blocker.read_text() == "mine"


def test_build_prints_the_design_warnings_on_stderr(tmp_path, cli):
    """What pygen design prints as warnings (dt = 0.1 s), pygen build prints too, and keeps in the manifest."""
    cfg = tmp_path / "slow.toml"
    cfg.write_text(POINT_MASS_TOML + "[discretisation]\ndt = 0.1\n")
    design = cli("design", "--config", cfg)
    assert design.code == 0
    warnings = [line.split("warning: ", 1)[1] for line in design.out.splitlines() if "warning: " in line]
    assert any("x the loop crossover" in w and "want >= 20x" in w for w in warnings), design.out
    r = cli("build", "--config", cfg, "--target", "host", "--out", tmp_path / "o")
    assert r.code == 0, r.err
    # and, after the design's, what its own check of the loop through [vehicle] found
    loop = "the sampled loop through [vehicle]"
    assert [line for line in r.err.splitlines() if loop not in line] == [f"pygen build: warning: {w}" for w in warnings]
    manifest = json.loads((tmp_path / "o" / "hinf.json").read_text())
    assert manifest["warnings"][:len(warnings)] == warnings
    assert all(loop in w for w in manifest["warnings"][len(warnings):])


def test_long_error_values_are_cut_to_one_readable_line(tmp_path, cli):
    """A value of a million characters inside an error: the line stays short."""
    path = tmp_path / "k.json"
    path.write_text(json.dumps({"A": [["x" * 1_000_000]], "B": [[1]], "C": [[1]], "D": [[0]], "dt": 0.01}))
    r = cli("build", "--controller", path, "--target", "host", "--out", tmp_path / "o")
    r.assert_one_line_error("build", "A[0][0]: expected a number")
    assert len(r.err) < 300
