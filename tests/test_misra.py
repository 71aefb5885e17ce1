"""MISRA C:2012: the generated C breaks no Mandatory or Required rule that cppcheck's misra addon checks.

The category of each rule comes from ``tests/misra/misra_c2012_categories.txt``
(MISRA C:2012 Appendix A; the file cites it). Advisory rules still reported
are listed, with the reason each is kept, in ``docs/misra.md``; this test also
fails when a rule shows up that the table does not know, so a new cppcheck
cannot slip an unclassified rule through.
"""
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from pygen.codegen.render import generate
from pygen.codegen.spec import STYLES, spec_from_design, spec_from_matrices
from pygen.codegen.realise import REALISATIONS
from user_controllers import large_coefficients, unstable_with_limits

CATEGORIES_FILE = Path(__file__).parent / "misra" / "misra_c2012_categories.txt"
BLOCKING = ("Mandatory", "Required")


def rule_categories() -> dict[str, str]:
    """``{"15.7": "Required", ...}`` from the table (cppcheck's --rule-texts layout)."""
    text = CATEGORIES_FILE.read_text(encoding="utf-8")
    return dict(re.findall(r"^Rule (\d+\.\d+) (Mandatory|Required|Advisory)$", text, re.M))


def misra_findings(directory: Path, sources: list[str]) -> list[tuple[str, str]]:
    """(rule, location) for every misra finding cppcheck reports on ``sources``."""
    cppcheck = shutil.which("cppcheck")
    if cppcheck is None:
        pytest.fail("cppcheck missing: scripts/setup installs it (apt-get install cppcheck)")
    addon = directory / "misra.json"
    addon.write_text(json.dumps({"script": "misra.py", "args": [f"--rule-texts={CATEGORIES_FILE}"]}))
    proc = subprocess.run(
        [cppcheck, f"--addon={addon}", "--std=c99", "--enable=style", "-q", f"-I{directory}",
         "--template={id}|{file}:{line}", *sources],
        cwd=directory, capture_output=True, text=True,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    found = re.findall(r"^misra-c2012-(\d+\.\d+)\|(\S+)$", proc.stderr, re.M)
    other = [l for l in proc.stderr.splitlines() if l and not l.startswith("misra-c2012-")]
    assert not [l for l in other if "|" in l and not l.startswith(("misra", "missingInclude"))], other
    return found


def blocking(findings, categories):
    unknown = sorted({rule for rule, _ in findings if rule not in categories})
    assert not unknown, f"rules missing from {CATEGORIES_FILE.name}: {unknown}"
    return [(rule, where) for rule, where in findings if categories[rule] in BLOCKING]


@pytest.fixture(scope="module")
def paper_design(default_design):
    return default_design


def test_category_table_covers_every_rule_the_addon_checks():
    addon = Path(shutil.which("cppcheck") or "/usr/bin/cppcheck").resolve().parent
    candidates = list(Path("/usr/lib").glob("*/cppcheck/addons/misra.py")) + list(Path("/usr/share/cppcheck/addons").glob("misra.py"))
    candidates += list(addon.glob("addons/misra.py"))
    if not candidates:
        pytest.fail("cppcheck's misra.py not found: scripts/setup installs cppcheck")
    implemented = set(re.findall(r"def misra_(\d+)_(\d+)\b", candidates[0].read_text()))
    categories = rule_categories()
    assert {f"{a}.{b}" for a, b in implemented} <= set(categories)
    assert set(categories.values()) == {"Mandatory", "Required", "Advisory"}


def test_checker_catches_a_required_rule(tmp_path):
    """The check itself can fail: 16.4 (switch without default) and 14.4 are flagged."""
    (tmp_path / "bad.c").write_text(
        "int pick(int k);\nint pick(int k)\n{\n    int r = 0;\n    switch (k) {\n    case 1:\n        r = 2;\n"
        "        break;\n    }\n    if (k) {\n        r = 3;\n    }\n    return r;\n}\n"
    )
    rules = {rule for rule, _ in blocking(misra_findings(tmp_path, ["bad.c"]), rule_categories())}
    assert {"16.4", "14.4"} <= rules


def _code(source, paper_design, realisation, style):
    if source == "design":
        return generate(spec_from_design(paper_design, realisation=realisation, style=style))
    controller = large_coefficients() if source == "derived-limits" else unstable_with_limits()
    return generate(spec_from_matrices(
        "hinf", controller["A"], controller["B"], controller["C"], controller["D"], controller["dt"],
        controller.get("trim"), realisation=realisation, style=style, u_min=controller.get("u_min"),
        u_max=controller.get("u_max"), allow_unstable=source == "unstable"))


@pytest.mark.parametrize("source", ["design", "derived-limits", "unstable"])
@pytest.mark.parametrize("realisation", REALISATIONS)
@pytest.mark.parametrize("style", STYLES)
def test_generated_c_has_no_required_misra_violation(tmp_path, paper_design, source, realisation, style):
    """The paper design (vehicle limits, anti-windup), a controller without limits (derived
    bounds, no anti-windup) and an unstable one: every template branch, every realisation and style."""
    code = _code(source, paper_design, realisation, style)
    for name, text in code.files.items():
        if not name.endswith(".cdef.h"):  # the cffi declarations are not C for a compiler
            (tmp_path / name).write_text(text)
    findings = misra_findings(tmp_path, ["hinf.c", "hinf.h"])
    bad = blocking(findings, rule_categories())
    assert not bad, bad


# ---------------------------------------------------------------- the q31 (fixed-point) step
#
# The q31 C is the same for lpc2148, cortex-m3 and host (`pygen build --arithmetic q31 --target
# all` writes one NAME.c; the target only changes the compiler flags), so each case is checked
# once; test_q31_c_is_the_same_for_every_target makes sure that stays true.

Q31_TARGETS = ("lpc2148", "cortex-m3", "host")


def _q31_code(source, dt=0.01):
    """The q31 C of the default design at ``dt`` (integral action, frozen modes), of that design
    with limits derived from its coefficients, or of a small user controller without anti-windup."""
    import dataclasses
    import warnings

    from pygen.core.config import config_from_dict
    from pygen.design.pipeline import run_design

    if source == "user":
        spec = spec_from_matrices("hinf", [[0.5, 0.1], [0.0, 0.9]], [[1.0], [0.5]], [[1.0, 0.0]], [[0.1]], dt,
                                  u_min=[-1.0], u_max=[1.0])
        return generate(dataclasses.replace(spec, arithmetic="q31"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        design = run_design(config_from_dict({"discretisation": {"dt": dt}}))
    spec = spec_from_design(design)
    if source == "derived-limits":
        spec = dataclasses.replace(spec, u_min=None, u_max=None)
    return generate(dataclasses.replace(spec, arithmetic="q31"))


def _write(code, directory):
    for name, text in code.files.items():
        if not name.endswith(".cdef.h"):
            (directory / name).write_text(text)


@pytest.fixture(scope="module", params=[("design", 0.01), ("design", 0.001), ("derived-limits", 0.01), ("user", 0.01)],
                ids=["design-10ms", "design-1ms", "derived-limits", "user"])
def q31_code(request):
    return _q31_code(*request.param)


def test_q31_c_has_no_required_misra_violation(tmp_path, q31_code):
    """The q31 step: integer entry, float API with its bit-level conversions, set_output."""
    _write(q31_code, tmp_path)
    findings = misra_findings(tmp_path, ["hinf.c", "hinf.h"])
    assert findings, "cppcheck reported nothing at all: the advisory rules of docs/misra.md are expected"
    bad = blocking(findings, rule_categories())
    assert not bad, bad


def signed_shifts(directory: Path, source: str) -> list[str]:
    """Every ``<<``/``>>`` (and ``<<=``/``>>=``) in the function bodies of ``source`` whose left
    operand has a signed type, from clang's AST: rule 10.1 for the int64_t shifts that
    cppcheck's essential-type tracking does not see."""
    clang = shutil.which("clang")
    if clang is None:
        pytest.fail("clang missing: scripts/setup installs it")
    proc = subprocess.run([clang, "-std=c99", "-fsyntax-only", "-Xclang", "-ast-dump=json", source],
                          cwd=directory, capture_output=True, text=True, check=True)
    unit = json.loads(proc.stdout)
    signed = {"char", "signed char", "short", "int", "long", "long long", "__int128"}
    found = []

    def walk(node, function):
        if node.get("kind") in ("BinaryOperator", "CompoundAssignOperator") and node.get("opcode") in ("<<", ">>", "<<=", ">>="):
            t = node["inner"][0]["type"]
            if t.get("desugaredQualType", t["qualType"]).replace("const ", "") in signed:
                found.append(f"{function}: {node['opcode']} of {t['qualType']} at offset {node['range']['begin'].get('offset')}")
        for child in node.get("inner", []):
            walk(child, function)

    for decl in unit["inner"]:
        if decl.get("kind") == "FunctionDecl" and any(c.get("kind") == "CompoundStmt" for c in decl.get("inner", [])):
            walk(decl, decl["name"])
    return found


def test_q31_c_shifts_no_signed_value(tmp_path, q31_code):
    _write(q31_code, tmp_path)
    assert signed_shifts(tmp_path, "hinf.c") == []


def test_signed_shift_check_can_fail(tmp_path):
    (tmp_path / "bad.c").write_text(
        "#include <stdint.h>\nint64_t f(int64_t a);\nint64_t f(int64_t a)\n{\n    uint32_t u = 3u;\n"
        "    u <<= 2;\n    a >>= 3;\n    return (a >> 1) + (int64_t)(u >> 1);\n}\n")
    assert len(signed_shifts(tmp_path, "bad.c")) == 2


def test_q31_c_is_the_same_for_every_target(tmp_path):
    """`pygen build --arithmetic q31` writes the same NAME.c and NAME.h for each target it builds."""
    from pygen.cli.main import main

    texts = []
    for target in Q31_TARGETS:
        out = tmp_path / target
        assert main(["build", "--arithmetic", "q31", "--target", target, "--out", str(out)]) == 0
        texts.append(((out / "hinf.c").read_text(), (out / "hinf.h").read_text()))
    assert texts[0] == texts[1] == texts[2]
