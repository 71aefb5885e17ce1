"""`pygen build` end to end: outputs, reproducibility, manifest, failures, wheel."""
import json
import os
import shutil
import subprocess
import sysconfig
import sys
import venv
from pathlib import Path

import pytest

from pygen.codegen.manifest import read_manifest
from pygen.core.errors import BuildError
from pygen.toolchain.build import BuildRequest, build

REPO = Path(__file__).resolve().parents[1]


def pygen(*args, cwd=None, env=None):
    return subprocess.run([sys.executable, "-m", "pygen.cli", *args], capture_output=True, text=True,
                          cwd=cwd or REPO, env=env)


def tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("b") / "out"
    r = pygen("build", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out, r.stdout


def test_all_targets_written(built):
    out, stdout = built
    for f in ("hinf.h", "hinf.c", "hinf.json", "host/hinf.o"):
        assert (out / f).is_file(), f
    for target in ("lpc2148", "cortex-m3", "cortex-m4f"):
        for ext in ("elf", "bin", "hex"):
            assert (out / target / f"hinf_{target}.{ext}").is_file()
        assert target in stdout and "flash" in stdout
    assert not list(out.parent.glob(".out.tmp-*")), "temporary directory left behind"


def test_manifest(built):
    out, _ = built
    m = json.loads((out / "hinf.json").read_text())
    assert m["dims"] == {"nx": 7, "ne": 3, "nu": 3}
    assert m["dt"] == 0.01 and m["realisation"] == "modal"
    assert m["symbols"]["step"] == "hinf_step" and m["symbols"]["macros"]["NX"] == "HINF_NX"
    assert m["gamma"] > 0 and len(m["config_hash"]) == 16
    assert set(m["targets"]) == {"host", "lpc2148", "cortex-m3", "cortex-m4f"}
    lpc = m["targets"]["lpc2148"]
    assert 0 < lpc["flash_bytes"] < 512 * 1024 and 0 < lpc["ram_bytes"] <= 32 * 1024
    assert lpc["step_stack_bytes"] > 0
    # the float64 controller in the manifest is the design's
    A = m["controller"]["A"]
    assert len(A) == 7 and all(len(r) == 7 for r in A)
    assert all(h.startswith("0x") and len(h) == 10 for row in m["realised"]["F"]["float32_hex"] for h in row)


def test_readelf_architecture(built):
    out, _ = built
    tags = subprocess.run(["arm-none-eabi-readelf", "-A", str(out / "lpc2148" / "hinf_lpc2148.elf")],
                          capture_output=True, text=True, check=True).stdout
    assert "Tag_CPU_arch: v4T" in tags
    tags = subprocess.run(["arm-none-eabi-readelf", "-A", str(out / "cortex-m4f" / "hinf_cortex-m4f.elf")],
                          capture_output=True, text=True, check=True).stdout
    assert "v7E-M" in tags and "VFPv4" in tags.replace("-D16", "")


def test_rebuild_is_byte_identical(built, tmp_path):
    out, _ = built
    again = tmp_path / "again"
    r = pygen("build", "--out", str(again))
    assert r.returncode == 0, r.stderr
    assert tree(out) == tree(again)


def test_controller_json_route(tmp_path):
    design = pygen("design", "--json")
    assert design.returncode == 0
    data = json.loads(design.stdout)
    path = tmp_path / "k.json"
    path.write_text(json.dumps(data["controller"]))
    r = pygen("build", "--controller", str(path), "--name", "mine", "--target", "host", "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "o" / "mine.json").read_text())
    assert m["controller"]["A"] == data["controller"]["A"]
    assert "#define MINE_NX 7" in (tmp_path / "o" / "mine.h").read_text()


def _one_line_error(r, needle):
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_unknown_target(tmp_path, cli):
    cli("build", "--target", "avr", "--out", tmp_path / "o").assert_one_line_error("build", "unknown target 'avr'")
    assert not (tmp_path / "o").exists()


def test_missing_cross_compiler_leaves_existing_output_untouched(tmp_path, built):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("previous build")
    env = dict(os.environ, PYGEN_ARM_GCC="/nonexistent/arm-none-eabi-gcc")
    r = pygen("build", "--out", str(out), "--force", env=env)
    _one_line_error(r, "arm-none-eabi-gcc")
    assert tree(out) == {"keep.txt": b"previous build"}
    assert [p.name for p in tmp_path.iterdir()] == ["o"]


def test_failed_build_midway_leaves_existing_output_untouched(tmp_path):
    """A compiler that fails on the firmware (after C was emitted) must not leave partial output."""
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("previous build")
    fake = tmp_path / "fake-gcc"
    fake.write_text("#!/bin/sh\necho 'fake.c:1:1: error: simulated failure' >&2\nexit 1\n")
    fake.chmod(0o755)
    env = dict(os.environ, PYGEN_ARM_GCC=str(fake))
    r = pygen("build", "--target", "lpc2148", "--out", str(out), "--force", env=env)
    _one_line_error(r, "simulated failure")
    assert tree(out) == {"keep.txt": b"previous build"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fake-gcc", "o"]


def test_unwritable_output_directory(tmp_path):
    if os.geteuid() == 0:
        target = Path("/proc/pygen-unwritable/o")  # even root cannot create directories in procfs
    else:
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o500)
        target = locked / "o"
    r = pygen("build", "--target", "host", "--out", str(target))
    _one_line_error(r, "cannot write output directory")


def test_output_path_under_a_file_is_an_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = pygen("build", "--target", "host", "--out", str(blocker / "o"))
    _one_line_error(r, "cannot write output directory")


@pytest.mark.slow
def test_wheel_installs_and_builds_outside_the_repo(tmp_path):
    wheels = tmp_path / "wheels"
    # Built from a copy: setuptools leaves build/lib and build/bdist.* in the source tree, which
    # would then be a user's directory where scripts/run-main writes `pygen build --out build`.
    source = tmp_path / "source"
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "dist", "*.egg-info", "__pycache__", "_cache", ".pytest_cache", ".hypothesis"))
    subprocess.run([sys.executable, "-m", "build", "--sdist", "--wheel", "--outdir", str(wheels), str(source)],
                   check=True, capture_output=True)
    assert not (REPO / "build").exists() or (REPO / "build" / ".pygen-output.json").exists()
    # the distribution's name (the import package stays pygen), and metadata PyPI accepts
    wheel = next(wheels.glob("pygen_hinf-*.whl"))
    assert len(list(wheels.glob("pygen_hinf-*.tar.gz"))) == 1
    check = subprocess.run([sys.executable, "-m", "twine", "check", "--strict", *map(str, wheels.iterdir())],
                           capture_output=True, text=True)
    assert check.returncode == 0, check.stdout + check.stderr
    env_dir = tmp_path / "venv"
    # The running environment's site-packages provide numpy/scipy/slycot (a plain path entry, so
    # its .pth files, pygen's editable hook among them, are not run); pygen comes from the wheel.
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    site_dir = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                              capture_output=True, text=True, check=True).stdout.strip()
    parent = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    Path(site_dir, "_pygen_test_parent_env.pth").write_text("\n".join(sorted(parent)) + "\n")
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--force-reinstall", str(wheel)], check=True)
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    where = subprocess.run([str(py), "-c", "import pygen, pygen.codegen.render as c; print(pygen.__file__); print(c.templates_root())"],
                           cwd=outside, capture_output=True, text=True, check=True).stdout.split()
    assert str(env_dir) in where[0] and str(env_dir) in where[1], where
    # the hand-written C host_sim compiles ships next to the Python that compiles it
    shipped = subprocess.run([str(py), "-c", "import host_sim, pathlib; root = pathlib.Path(host_sim.__file__).parent; "
                              "print(' '.join(sorted(p.relative_to(root).as_posix() for p in root.rglob('*.[chl]*') "
                              "if p.suffix in ('.c', '.h', '.ld', '.in'))))"],
                             cwd=outside, capture_output=True, text=True, check=True).stdout.split()
    in_repo = sorted(p.relative_to(REPO / "host_sim").as_posix() for p in (REPO / "host_sim").rglob("*")
                     if p.suffix in (".c", ".h", ".ld", ".in"))
    assert in_repo and shipped == in_repo, (shipped, in_repo)
    r = subprocess.run([str(env_dir / "bin" / "pygen"), "build", "--out", "b"], cwd=outside, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (outside / "b" / "lpc2148" / "hinf_lpc2148.elf").is_file()
    # the Python API from the wheel: design, fly the C (compiled here, from the shipped sources), plot
    api = ("import pygen; d = pygen.design(); fig = pygen.simulate(d).plot(); fig.savefig('flight.png'); "
           "print(pygen.__file__)")
    r = subprocess.run([str(py), "-c", api], cwd=outside, capture_output=True, text=True,
                       env=dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=""))
    assert r.returncode == 0, r.stderr[-3000:]
    assert str(env_dir) in r.stdout and (outside / "flight.png").stat().st_size > 20000


# ---- the build as a function (pygen.toolchain.build): what the command calls ----------------


def test_toolchain_build_returns_the_manifest_it_writes(tmp_path, built):
    out = tmp_path / "host-only"
    manifest = build(BuildRequest(out=out, target="host"))
    assert sorted(manifest.targets) == ["host"] and (out / "host" / "hinf.o").is_file()
    assert (out / "hinf.json").read_text() == manifest.to_json()
    assert read_manifest(out / "hinf.json") == manifest
    # the same C as the full build of the command, whose fixture designed the same default config
    assert (out / "hinf.c").read_bytes() == (built[0] / "hinf.c").read_bytes()


@pytest.mark.parametrize("request_args, message", [
    ({"target": "avr"}, "unknown target 'avr'; choose one of"),
    ({"target": "cortex-m4f", "arithmetic": "q31"}, "cortex-m4f has an FPU"),
    ({"arithmetic": "q31", "style": "loops"}, "q31 arithmetic needs --style straight"),
    ({"config": "a.toml", "controller": "k.json"}, "--config and --controller exclude each other"),
])
def test_toolchain_build_refuses_before_touching_the_output(tmp_path, request_args, message):
    with pytest.raises(BuildError, match=message.replace("(", r"\(")):
        build(BuildRequest(out=tmp_path / "out", **request_args))
    assert not (tmp_path / "out").exists()


def test_q31_for_all_targets_says_which_were_built_and_that_cortex_m4f_was_skipped(tmp_path, cli):
    r = cli("build", "--arithmetic", "q31", "--target", "all", "--out", tmp_path / "q")
    assert r.code == 0, r.err
    lines = [line for line in r.err.splitlines() if "the sampled loop through [vehicle]" not in line]
    assert lines == ["pygen build: q31 arithmetic: built lpc2148, cortex-m3, host; skipped cortex-m4f: "
                     "it has an FPU and q31 is for the FPU-less parts (build it with --arithmetic float32)"]
    assert sorted(read_manifest(tmp_path / "q" / "hinf.json").targets) == ["cortex-m3", "host", "lpc2148"]
    assert "cortex-m4f" not in r.out and not (tmp_path / "q" / "cortex-m4f").exists()


def test_float32_for_all_targets_builds_every_target(built):
    out, stdout = built
    assert all(f"  {t:<11} {t}/hinf_{t}.elf" in stdout for t in ("lpc2148", "cortex-m3", "cortex-m4f"))


@pytest.mark.parametrize("mcu, built_targets", [("host", ["host"]), ("cortex-m3", ["cortex-m3"])])
def test_target_mcu_of_the_config_is_the_default_target(tmp_path, cli, mcu, built_targets):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[target]\nmcu = "{mcu}"\n')
    r = cli("build", "--config", cfg, "--out", tmp_path / "b")
    assert r.code == 0, r.err
    assert sorted(read_manifest(tmp_path / "b" / "hinf.json").targets) == built_targets
    # --target still wins over the config
    r = cli("build", "--config", cfg, "--target", "host", "--out", tmp_path / "h")
    assert r.code == 0 and sorted(read_manifest(tmp_path / "h" / "hinf.json").targets) == ["host"]


def test_target_mcu_with_an_fpu_and_q31_is_refused_naming_the_key(tmp_path, cli):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[target]\nmcu = "cortex-m4f"\narithmetic = "q31"\n')
    r = cli("build", "--config", cfg, "--out", tmp_path / "b")
    r.assert_one_line_error("build", "cortex-m4f has an FPU (target.mcu of the config)")
    assert not (tmp_path / "b").exists()
