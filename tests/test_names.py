"""The controller name's identifier list matches the templates; firmware clashes are found."""
import re

import pytest

from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_matrices
from pygen.toolchain.firmware import firmware_root
from pygen.core.names import FUNCTION_SUFFIXES, MACRO_SUFFIXES, generated_identifiers, name_problem


@pytest.mark.parametrize("realisation", ["modal", "dense", "delta"])
@pytest.mark.parametrize("style", ["straight", "loops"])
def test_suffix_lists_are_every_identifier_the_templates_form(realisation, style):
    """Every identifier N_* / NUPPER_* in the generated files is in names.py's lists, so the
    firmware-clash check sees all of them."""
    spec = spec_from_matrices("zq", [[0.5, 0.1], [0.0, 0.9]], [[1.0], [0.5]], [[1.0, 0.0]], [[0.1]], 0.01,
                              realisation=realisation, style=style, u_min=[-1.0], u_max=[1.0])
    text = "".join(generate(spec).files.values())
    found = set(re.findall(r"\b(?:zq|ZQ)_[A-Za-z0-9_]*\b", text))
    assert found <= generated_identifiers("zq"), sorted(found - generated_identifiers("zq"))
    assert len(FUNCTION_SUFFIXES) == len(set(FUNCTION_SUFFIXES)) and len(MACRO_SUFFIXES) == len(set(MACRO_SUFFIXES))


def test_a_generated_identifier_that_the_firmware_defines_is_refused(tmp_path):
    (tmp_path / "common").mkdir()
    (tmp_path / "common" / "extra.c").write_text(
        "/* ctl_step in a comment does not count */\n"
        "const char *s = \"ctl_init in a string neither\";\n"
        "void ctl_reset(void) {}\n#define MINE_NX 3\n")
    assert "ctl_reset" in name_problem("ctl", tmp_path)
    assert "MINE_NX" in name_problem("mine", tmp_path)
    assert name_problem("other", tmp_path) is None
    assert "extra.h" not in (name_problem("extra", tmp_path) or "")  # a .c file is not a header


def test_default_and_documented_names_are_accepted():
    for name in ("hinf", "mine", "k", "main", "ctrl_xy", "a" * 20):
        assert name_problem(name, firmware_root()) is None, name
