"""Generated C: golden files, invariants, literal round-trip, strict compiles, numerics."""
import difflib
import json
import re
import shutil
import subprocess
from pathlib import Path

import control as ct
import numpy as np
import pytest

from host_sim.cffi_build import build_host_module
from host_sim.reference import Float64Reference
from pygen.codegen.render import generate
from pygen.codegen.spec import STYLES, spec_from_design, spec_from_json, spec_from_matrices, spec_from_statespace
from pygen.core.errors import BuildError
from pygen.codegen.float32 import f32_bits
from pygen.codegen.realise import REALISATIONS

GOLDEN = Path(__file__).parent / "golden"
STRICT = [
    "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion",
    "-Wfloat-conversion", "-Wswitch-default", "-Werror", "-ffp-contract=off", "-O2",
]
ARM_CPUS = {
    "lpc2148": ["-mcpu=arm7tdmi-s", "-marm", "-mfloat-abi=soft"],
    "cortex-m3": ["-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft"],
    "cortex-m4f": ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"],
}


def tiny_spec(realisation="delta", style="straight", limited=True):
    """A fixed 3-state design small enough to read in a diff."""
    bounds = dict(u_min=[-10.0, -10.0, -50.0], u_max=[10.0, 10.0, -2.0]) if limited else {}
    A = [[0.99, 0.02, 0.0], [-0.02, 0.99, 0.0], [0.0, 0.0, 0.999999]]
    B = [[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 1e-3]]
    C = [[1.5, 0.0, 0.0], [0.0, -2.25, 0.0], [0.0, 0.0, 3.0e-7]]
    D = [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.75]]
    return spec_from_matrices(
        "tiny", A, B, C, D, 0.01, [0.0, 0.0, -26.46], realisation=realisation, style=style,
        method="tustin", provenance={"gamma": 0.125, "config_hash": "0123456789abcdef"}, **bounds,
    )


@pytest.fixture(scope="module")
def paper_code(paper_design):
    return {(r, s): generate(spec_from_design(paper_design, realisation=r, style=s))
            for r in REALISATIONS for s in STYLES}


@pytest.fixture(scope="module")
def paper_design(default_design):
    return default_design


@pytest.mark.parametrize("realisation, style, limited", [("delta", "straight", True), ("dense", "loops", False)])
def test_golden_files(request, realisation, style, limited):
    code = generate(tiny_spec(realisation, style, limited))
    update = request.config.getoption("--update-golden")
    # tiny.json: the manifest pygen build writes (without build targets), the contract of the checks
    texts = {"tiny.h": code.files["tiny.h"], "tiny.c": code.files["tiny.c"], "tiny.json": code.manifest.to_json()}
    for fname, text in texts.items():
        path = GOLDEN / f"{realisation}-{style}" / fname
        if update:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            continue
        expected = path.read_text()
        if text != expected:
            diff = "".join(difflib.unified_diff(expected.splitlines(True), text.splitlines(True), str(path), "generated"))
            pytest.fail(f"{path} differs (rerun with --update-golden if intended):\n{diff}")


def test_generation_is_reproducible(paper_design):
    a = generate(spec_from_design(paper_design))
    b = generate(spec_from_design(paper_design))
    assert a.files == b.files
    assert a.manifest.to_json() == b.manifest.to_json()


@pytest.mark.parametrize("realisation", REALISATIONS)
@pytest.mark.parametrize("style", STYLES)
def test_invariants(paper_code, realisation, style):
    code = paper_code[realisation, style]
    h, c = code.files["hinf.h"], code.files["hinf.c"]
    both = h + c
    assert "double" not in both
    assert not re.search(r"\b(malloc|calloc|realloc|free)\s*\(", both)
    assert "#include <math.h>" not in both
    assert h.count("#ifndef HINF_H") == 1 and "#define HINF_H" in h and 'extern "C"' in h
    assert "#include <stdint.h>" in h
    for macro in ("HINF_NX 7", "HINF_NE 3", "HINF_NU 3", "HINF_DT 0.01f"):
        assert f"#define {macro}" in h
    # file-scope statics are const tables or functions, never mutable variables
    for decl in re.findall(r"^static\s+(?!const)[^\n]*", c, re.M):
        assert "(" in decl, f"mutable file-scope state: {decl}"
    assert re.search(r"\d{4}-\d{2}-\d{2}", both) is None, "no date stamp"
    # every floating literal carries the f suffix
    code_only = re.sub(r"/\*.*?\*/", "", both, flags=re.S)
    for lit in re.findall(r"(?<![\w.])(\d+\.\d*(?:e[-+]?\d+)?|\d+e[-+]?\d+)([fF]?)", code_only):
        assert lit[1] == "f", f"literal {lit[0]} lacks the f suffix"


def _literals(c_text):
    """Float literals of the coefficient tables (from the first table to the first function)."""
    code_only = re.sub(r"/\*.*?\*/", "", c_text, flags=re.S)
    code_only = code_only[code_only.index("static const float") : code_only.index("\nvoid ")]
    return re.findall(r"(?<![\w.])(-?\d+\.\d*(?:e[-+]?\d+)?f|-?\d+e[-+]?\d+f)", code_only)


@pytest.mark.parametrize("realisation", REALISATIONS)
def test_every_literal_round_trips_to_the_manifest_bits(paper_code, realisation):
    code = paper_code[realisation, "loops"]
    lits = _literals(code.files["hinf.c"])
    m = code.manifest
    safety = m.safety
    bits = lambda values: [f32_bits(v) for v in values]  # noqa: E731
    projecting = safety.anti_windup != "none" and not safety.freeze
    tables = [m.realised.F, m.realised.B, m.realised.C, m.realised.D] + ([safety.Q] if projecting else []) + [safety.P]
    expected = (
        [int(h, 16) for h in m.trim.float32_hex]
        + bits(safety.u_safe) + bits(safety.u_min) + bits(safety.u_max)
        + [int(h, 16) for rec in tables for row in rec.float32_hex for h in row]
    )
    # source order: trim, u_safe, u_min, u_max, then F, B, C, D, (Q), P row-major
    assert [f32_bits(float(s[:-1])) for s in lits] == expected
    # the state bound is emitted as bit patterns
    table = re.search(r"x_bound_bits\[HINF_NX\] = \{([^}]*)\}", code.files["hinf.c"]).group(1)
    assert [int(h.strip().rstrip("u"), 16) for h in table.split(",")] == bits(safety.x_bound)


def test_literals_parse_back_through_the_compiler(tmp_path, paper_code):
    """gcc's own decimal -> float rounding must give the manifest's bits."""
    code = paper_code["modal", "loops"]
    lits = _literals(code.files["hinf.c"])
    src = tmp_path / "lits.c"
    body = ",\n".join(lits)
    src.write_text(
        "#include <stdio.h>\n#include <string.h>\n#include <stdint.h>\n"
        f"static const float v[] = {{\n{body}\n}};\n"
        "int main(void){ unsigned i; for(i=0;i<sizeof v/sizeof v[0];++i){uint32_t b; memcpy(&b,&v[i],4); printf(\"%08x\\n\", (unsigned)b);} return 0; }\n"
    )
    exe = tmp_path / "lits"
    subprocess.run(["cc", "-std=c99", "-O0", str(src), "-o", str(exe)], check=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    assert [int(b, 16) for b in out] == [f32_bits(float(s[:-1])) for s in lits]


@pytest.mark.parametrize("realisation", REALISATIONS)
@pytest.mark.parametrize("style", STYLES)
@pytest.mark.kernel_neutral  # gcc and arm-none-eabi-gcc: whether the text compiles, not its numbers
def test_strict_host_and_arm_compiles(tmp_path, paper_code, realisation, style):
    code = paper_code[realisation, style]
    for fname, text in code.files.items():
        (tmp_path / fname).write_text(text)
    subprocess.run(["cc", *STRICT, "-c", "hinf.c", "-o", "host.o"], cwd=tmp_path, check=True)
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.fail("arm-none-eabi-gcc missing: scripts/setup installs gcc-arm-none-eabi")
    for target, cpu in ARM_CPUS.items():
        r = subprocess.run(["arm-none-eabi-gcc", *STRICT, *cpu, "-c", "hinf.c", "-o", f"{target}.o"],
                           cwd=tmp_path, capture_output=True, text=True)
        assert r.returncode == 0, f"{target}: {r.stderr}"
        assert r.stderr == ""


def test_self_contained_header_compiles_in_cxx(tmp_path, paper_code):
    (tmp_path / "hinf.h").write_text(paper_code["modal", "straight"].files["hinf.h"])
    (tmp_path / "use.cpp").write_text('#include "hinf.h"\nint main() { hinf_state_t s; hinf_init(&s); return 0; }\n')
    subprocess.run(["g++", "-std=c++11", "-Wall", "-Werror", "-c", "use.cpp"], cwd=tmp_path, check=True)


@pytest.mark.parametrize("realisation", REALISATIONS)
def test_host_build_matches_float64_design_on_random_vectors(paper_design, paper_code, realisation):
    code = paper_code[realisation, "straight"]
    host = build_host_module(code.files, "hinf", 7, 3, 3)
    rng = np.random.default_rng(2024)
    # small enough that no output saturates: this checks the linear map itself. The
    # controller integrates (the default rejects constant forces), so the scale comes
    # from the float64 reference: the largest force deviation stays at half the limit.
    E = rng.normal(size=(10_000, 3))
    probe = Float64Reference.from_generated(code)
    tiny = 1e-4  # far below any limit, so the probe's map is linear: scale it back up
    dev1 = (np.array([probe.step(tiny * e) for e in E]) - paper_design.plant.trim_force) / tiny
    room = np.minimum(np.array(code.manifest.safety.u_max) - paper_design.plant.trim_force,
                      paper_design.plant.trim_force - np.array(code.manifest.safety.u_min))
    E = (E * 0.5 * float(np.min(room / np.abs(dev1).max(axis=0)))).astype(np.float32)
    U = np.empty((len(E), 3), dtype=np.float32)
    status = np.empty(len(E), dtype=np.intc)
    state = host.new_state()
    host.lib.hinf_run_batch(state, host.ffi.from_buffer("float[]", E), host.ffi.from_buffer("float[]", U),
                            host.ffi.from_buffer("int[]", status), len(E))
    ref = Float64Reference.from_generated(code)
    F = np.array([ref.step(e) for e in E.astype(np.float64)])
    dev = F - paper_design.plant.trim_force
    rel = np.abs(U - F).max() / np.abs(dev).max()
    # float32 has a 6e-8 unit roundoff; a ~17-term sum and the state recursion
    # allow a few units, not more. The dense shift form stores A itself, whose
    # integrator poles at 1 - 2.4e-6 float32 cannot hold exactly (its DC-gain error
    # in `pygen bench` is 1e-2); with the default's integral gain that drift reaches
    # 4.7e-6 over these 100 s, so it gets 1e-5.
    assert rel < (1e-5 if realisation == "dense" else 2e-6), rel
    assert np.all(status == 0)


def test_any_statespace_and_json_round_trip(tmp_path):
    sys = ct.ss([[0.5, 0.1], [0.0, 0.8]], [[1.0], [0.5]], [[1.0, -1.0]], [[0.25]], 0.005)
    spec = spec_from_statespace(sys, trim=[2.0], name="mine")
    code = generate(spec)
    assert "#define MINE_NX 2" in code.files["mine.h"] and "#define MINE_NE 1" in code.files["mine.h"]
    path = tmp_path / "k.json"
    path.write_text(json.dumps({"A": sys.A.tolist(), "B": sys.B.tolist(), "C": sys.C.tolist(), "D": sys.D.tolist(), "dt": 0.005, "trim": [2.0]}))
    again = generate(spec_from_json(path, name="mine", realisation=spec.realisation))
    assert again.manifest.realised == code.manifest.realised
    host = build_host_module(code.files, "mine", 2, 1, 1)
    s = host.new_state()
    u, _ = host.step(s, [1.0])
    assert u[0] == pytest.approx(2.25)
    u, _ = host.step(s, [0.0])
    assert u[0] == pytest.approx(2.0 + (1.0 - 0.5) * 1.0, rel=1e-6)


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(A=[[1.0, 2.0]]), "square"),
        (dict(B=[[1.0], [2.0], [3.0]]), "inconsistent shapes"),
        (dict(A=[[float("nan")]]), "NaN"),
        (dict(dt=0.0), "dt"),
        (dict(name="Bad-Name"), "C identifier"),
        (dict(realisation="jordan"), "unknown realisation"),
    ],
)
def test_bad_controller_inputs(kwargs, needle):
    args = dict(name="k", A=[[0.5]], B=[[1.0]], C=[[1.0]], D=[[0.0]], dt=0.01)
    extra = {k: kwargs.pop(k) for k in list(kwargs) if k in ("realisation",)}
    args.update(kwargs)
    with pytest.raises(BuildError, match=needle):
        spec_from_matrices(args.pop("name"), args["A"], args["B"], args["C"], args["D"], args["dt"], **extra)


def test_continuous_statespace_is_rejected():
    with pytest.raises(BuildError, match="discrete-time"):
        spec_from_statespace(ct.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]))
