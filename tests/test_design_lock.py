"""The design lock: `pygen design --lock` stores a design's numbers exactly, `pygen build --lock`
emits from them, byte-identical under every BLAS kernel, and refuses a lock of another config."""
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pygen.core.config import config_from_dict
from pygen.design.lock import lock_from_design, read_lock, write_lock
from pygen.design.pipeline import run_design
from pygen.core.errors import BuildError

REPO = Path(__file__).resolve().parents[1]
# OpenBLAS kernels that differ from each other and run on any x86-64 CPU with AVX (the default
# kernel of the machine is the third); threadpoolctl shows which one a process runs.
KERNELS = ("Prescott", "Sandybridge", None)
X86 = platform.machine() in ("x86_64", "AMD64")


def pygen(*args, cwd, kernel=None):
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    if kernel is not None:
        env["OPENBLAS_CORETYPE"] = kernel
    return subprocess.run([sys.executable, "-m", "pygen.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env=env)


def tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def shaped_config(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "shaped.toml"
    path.write_text("[reference]\nenabled = true\n")
    return path


@pytest.fixture(scope="module")
def locked(tmp_path_factory, shaped_config):
    """A lock of the shaped default design, written by `pygen design --lock` in a fresh process."""
    work = tmp_path_factory.mktemp("lock")
    r = pygen("design", "--config", shaped_config, "--lock", "d.lock", cwd=work)
    assert r.returncode == 0, r.stderr
    assert "wrote lock d.lock" in r.stdout
    return work


def test_lock_holds_the_design_exactly(tmp_path):
    cfg = config_from_dict({"reference": {"enabled": True}})
    d = run_design(cfg)
    write_lock(lock_from_design(d), tmp_path / "x.lock")
    back = read_lock(tmp_path / "x.lock", cfg)
    K = d.discrete.sys
    for m in "ABCD":
        assert np.array_equal(getattr(back.controller, m), getattr(K, m))  # bit for bit
    assert back.dt == d.discrete.dt and np.array_equal(back.trim, d.plant.trim_force)
    assert back.gamma == d.synthesis.gamma and back.method == d.discrete.method
    for a in range(3):
        assert np.array_equal(back.shaper.taps[a], d.shaper.taps[a])
        assert np.array_equal(back.shaper.ff_taps[a], d.shaper.ff_taps[a])
    assert back.shaper.predicted == d.shaper.predicted
    data = json.loads((tmp_path / "x.lock").read_text())
    assert set(data["versions"]) >= {"pygen", "numpy", "scipy", "slycot", "control"}


def test_build_from_lock_equals_build_that_designs(locked, shaped_config, tmp_path):
    """On the machine that wrote the lock, the lock changes nothing in what is emitted."""
    a = pygen("build", "--config", shaped_config, "--lock", locked / "d.lock", "--target", "host",
              "--out", tmp_path / "a", cwd=locked)
    b = pygen("build", "--config", shaped_config, "--target", "host", "--out", tmp_path / "b", cwd=locked)
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    assert tree(tmp_path / "a") == tree(tmp_path / "b")
    assert "hinf_track" in (tmp_path / "a" / "hinf.c").read_text()


@pytest.mark.slow
@pytest.mark.skipif(not X86, reason="OpenBLAS kernel names are those of x86-64")
@pytest.mark.parametrize("flags", [("--target", "cortex-m4f"), ("--target", "lpc2148", "--arithmetic", "q31")],
                         ids=["float32", "q31"])
def test_build_from_lock_is_byte_identical_under_every_blas_kernel(locked, shaped_config, tmp_path, flags):
    """C, manifest and firmware images: the same bytes whichever kernel OpenBLAS runs. Only the
    Python side (the realisation, the literals, the manifest) calls BLAS/LAPACK; the firmware
    build around the C is the same for every target of an arithmetic (tests/test_firmware.py
    checks every target's rebuild is byte-identical), so one float32 target (cortex-m4f) and the
    q31 one (lpc2148) cover both arithmetics."""
    trees = []
    for kernel in KERNELS:
        out = tmp_path / (kernel or "default")
        r = pygen("build", "--config", shaped_config, "--lock", locked / "d.lock", "--out", out, *flags,
                  cwd=locked, kernel=kernel)
        assert r.returncode == 0, (kernel, r.stderr)
        trees.append(tree(out))
    assert any(name.endswith(".elf") for name in trees[0])
    for kernel, t in zip(KERNELS[1:], trees[1:]):
        assert t.keys() == trees[0].keys()
        assert [f for f in t if t[f] != trees[0][f]] == [], kernel


def test_lock_of_another_config_is_refused(locked, tmp_path, cli):
    before = (locked / "d.lock").read_bytes()
    r = cli("build", "--lock", locked / "d.lock", "--target", "host", "--out", tmp_path / "o")
    r.assert_one_line_error("build", "was made from config")
    assert not (tmp_path / "o").exists() and (locked / "d.lock").read_bytes() == before


def test_redesign_rewrites_the_lock_after_the_build(locked, tmp_path, cli):
    lock = tmp_path / "d.lock"
    lock.write_bytes((locked / "d.lock").read_bytes())  # a lock of another config (the shaped one)
    r = cli("build", "--lock", lock, "--redesign", "--target", "host", "--out", tmp_path / "o")
    assert r.code == 0, r.err
    cfg = config_from_dict({})
    assert read_lock(lock, cfg).shaper is None  # now the default config's lock
    r = cli("build", "--lock", lock, "--target", "host", "--out", tmp_path / "o2")
    assert r.code == 0, r.err
    assert (tmp_path / "o" / "hinf.c").read_bytes() == (tmp_path / "o2" / "hinf.c").read_bytes()


@pytest.mark.parametrize("argv, needle", [
    (("build", "--redesign", "--target", "host"), "--redesign rewrites a lock"),
    (("build", "--controller", "k.json", "--lock", "d.lock", "--target", "host"), "exclude each other"),
    (("build", "--lock", "missing.lock", "--target", "host"), "no such file"),
])
def test_lock_flags_refused_in_one_line(tmp_path, cli, argv, needle, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = cli(*argv, "--out", tmp_path / "o")
    r.assert_one_line_error("build", needle)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("edit, needle", [
    (lambda d: d.update(pygen_lock=7), "not a pygen lock of format"),
    (lambda d: d["controller"]["A"][0].__setitem__(0, "zz"), "controller.A[0][0]"),
    (lambda d: d["controller"]["A"][0].__setitem__(0, 1.5), "expected a float64 as hex text"),
    (lambda d: d["controller"]["A"][0].__setitem__(0, "inf"), "not finite"),
    (lambda d: d["controller"].__setitem__("B", d["controller"]["B"][:-1]), "inconsistent shapes"),
    (lambda d: d.__setitem__("trim", []), "trim"),
    (lambda d: d["controller"].__setitem__("dt", "-0x1p-7"), "must be positive"),
    (lambda d: d.__setitem__("warnings", "none"), "warnings"),
])
def test_malformed_lock_refused_in_one_line(tmp_path, cli, edit, needle, default_design):
    cfg = config_from_dict({})
    write_lock(lock_from_design(default_design), tmp_path / "d.lock")
    data = json.loads((tmp_path / "d.lock").read_text())
    edit(data)
    (tmp_path / "d.lock").write_text(json.dumps(data))
    with pytest.raises(BuildError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        read_lock(tmp_path / "d.lock", cfg)
    r = cli("build", "--lock", tmp_path / "d.lock", "--target", "host", "--out", tmp_path / "o")
    r.assert_one_line_error("build", needle)


def test_lock_never_replaces_a_file_pygen_did_not_write(tmp_path, cli):
    mine = tmp_path / "notes.txt"
    mine.write_text("my notes\n")
    r = cli("design", "--lock", mine)
    r.assert_one_line_error("design", "is not a pygen lock")
    assert mine.read_text() == "my notes\n"
    r = cli("design", "--lock", tmp_path)
    r.assert_one_line_error("design", "is a directory")
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_lock_differences_name_the_largest_change(tmp_path, default_design):
    from pygen.design.lock import lock_differences
    write_lock(lock_from_design(default_design), tmp_path / "a.lock")
    data = json.loads((tmp_path / "a.lock").read_text())
    v = float.fromhex(data["controller"]["D"][2][2])
    data["controller"]["D"][2][2] = (v * (1 + 1e-7)).hex()
    (tmp_path / "b.lock").write_text(json.dumps(data))
    same = lock_differences(tmp_path / "a.lock", tmp_path / "a.lock")
    assert all(line.endswith("difference 0") for line in same) and len(same) == 5
    lines = dict(line.split(None, 1) for line in lock_differences(tmp_path / "a.lock", tmp_path / "b.lock"))
    assert lines["controller.D"].startswith("largest relative difference 1e-07 at [2][2]")
    assert lines["controller.A"] == "largest relative difference 0"


@pytest.mark.parametrize("edit, needle", [
    (lambda d: d["controller"].__setitem__("method", "tustin */\n#define X 1\n/*"), "controller.method"),
    (lambda d: d["controller"].__setitem__("dt", (0.0625).hex()), "discretisation.dt is 0.01"),
    (lambda d: d["controller"].update(B=[r[:2] for r in d["controller"]["B"]],
                                      D=[r[:2] for r in d["controller"]["D"]]), "3 inputs and 3 outputs"),
    (lambda d: d.__setitem__("warnings", ["x\npygen build: error: fake"]), "printable text"),
    (lambda d: d.__setitem__("pygen_lock", True), "not a pygen lock of format"),
    (lambda d: d["controller"].update(C=[[(-float.fromhex(v)).hex() for v in r] for r in d["controller"]["C"]],
                                      D=[[(-float.fromhex(v)).hex() for v in r] for r in d["controller"]["D"]]),
     "point-mass plant is unstable"),
])
def test_a_lock_edited_into_unsafe_numbers_or_text_is_refused(tmp_path, cli, edit, needle, default_design):
    write_lock(lock_from_design(default_design), tmp_path / "d.lock")
    data = json.loads((tmp_path / "d.lock").read_text())
    edit(data)
    (tmp_path / "d.lock").write_text(json.dumps(data))
    r = cli("build", "--lock", tmp_path / "d.lock", "--target", "host", "--out", tmp_path / "o")
    r.assert_one_line_error("build", needle)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("edit, needle", [
    (lambda d: d["shaper"]["predicted"].pop("peak_swing_deg"), "shaper.predicted: expected an object with the keys"),
    (lambda d: d["shaper"]["predicted"].__setitem__("rise_s", ["0x1p0"]), "shaper.predicted.rise_s: expected float"),
    (lambda d: d["shaper"].__setitem__("dt", "0x1p-1"), "shaper.dt: not the controller's dt"),
    (lambda d: d["shaper"]["taps"][0].__setitem__(1, "0x1p+100"), "must sum to 1"),
])
def test_a_lock_with_a_bad_shaper_is_refused(locked, shaped_config, tmp_path, cli, edit, needle):
    data = json.loads((locked / "d.lock").read_text())
    edit(data)
    (tmp_path / "d.lock").write_text(json.dumps(data))
    r = cli("build", "--config", shaped_config, "--lock", tmp_path / "d.lock", "--target", "host",
            "--out", tmp_path / "o")
    r.assert_one_line_error("build", needle)


def test_a_shaper_the_config_does_not_enable_is_refused(locked, tmp_path, cli, default_design):
    shaped = json.loads((locked / "d.lock").read_text())
    write_lock(lock_from_design(default_design), tmp_path / "d.lock")
    data = json.loads((tmp_path / "d.lock").read_text())
    data["shaper"] = shaped["shaper"]
    (tmp_path / "d.lock").write_text(json.dumps(data))
    r = cli("build", "--lock", tmp_path / "d.lock", "--target", "host", "--out", tmp_path / "o")
    r.assert_one_line_error("build", "config disables [reference]")


def test_a_redesign_whose_lock_cannot_be_written_touches_no_output(tmp_path, cli):
    r = cli("build", "--lock", tmp_path / "nodir" / "x.lock", "--redesign", "--target", "host", "--out", tmp_path / "o")
    r.assert_one_line_error("build", "is not a directory")
    assert not (tmp_path / "o").exists()
    r = cli("build", "--lock", tmp_path / "o" / "x.lock", "--redesign", "--target", "host", "--out", tmp_path / "o")
    r.assert_one_line_error("build", "is inside --out")
    assert not (tmp_path / "o").exists()


def test_a_lock_path_that_is_a_symbolic_link_is_not_replaced(tmp_path, cli):
    (tmp_path / "real.lock").write_text("{}")
    (tmp_path / "link.lock").symlink_to(tmp_path / "real.lock")
    r = cli("design", "--lock", tmp_path / "link.lock")
    r.assert_one_line_error("design", "is a symbolic link")
    assert (tmp_path / "link.lock").is_symlink() and (tmp_path / "real.lock").read_text() == "{}"


@pytest.mark.parametrize("name, text, command", [
    ("big.json", '{"A": [[' + "9" * 5000 + ']], "B": [[1]], "C": [[1]], "D": [[0]], "dt": 0.01}', "build"),
    ("big.toml", "[limits]\nfault_after = " + "9" * 5000 + "\n", "design"),
])
def test_an_integer_of_thousands_of_digits_is_one_line(tmp_path, cli, name, text, command):
    path = tmp_path / name
    path.write_text(text)
    flag = "--controller" if name.endswith(".json") else "--config"
    argv = [command, flag, path] + (["--target", "host", "--out", tmp_path / "o"] if command == "build" else [])
    cli(*argv).assert_one_line_error(command, "invalid")


def test_lock_differences_refuse_tables_of_other_shapes(tmp_path, default_design):
    from pygen.design.lock import lock_differences
    write_lock(lock_from_design(default_design), tmp_path / "a.lock")
    data = json.loads((tmp_path / "a.lock").read_text())
    data["controller"]["A"] = [r[:-1] for r in data["controller"]["A"]]
    (tmp_path / "b.lock").write_text(json.dumps(data))
    lines = dict(line.split(None, 1) for line in lock_differences(tmp_path / "a.lock", tmp_path / "b.lock"))
    assert lines["controller.A"] == "shapes differ"
    data["controller"]["A"] = "x"
    (tmp_path / "b.lock").write_text(json.dumps({"config_hash": data["config_hash"]}))
    with pytest.raises(BuildError, match="lacks its controller"):
        lock_differences(tmp_path / "a.lock", tmp_path / "b.lock")
