"""The fixed C of templates/c: each file compiles on its own, is copied whole and renamed."""
import dataclasses
import re
import shutil
import subprocess

import pytest

from pygen.codegen.fixed_c import MARKER, PLACEHOLDER, fixed_c, fixed_c_root
from pygen.codegen.render import generate, templates_root
from pygen.codegen.spec import spec_from_matrices

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion", "-Werror",
          "-Wno-unused-function", "-ffp-contract=off", "-fsyntax-only"]
FIXED = sorted(p.name for p in fixed_c_root().glob("*.c"))


def test_there_are_fixed_c_files_and_each_has_its_marker():
    assert {"bits.c", "key_clamp.c", "valid.c", "q31_words.c", "q31_convert.c"} <= set(FIXED)
    for name in FIXED:
        assert (fixed_c_root() / name).read_text().count(MARKER) == 1, name


@pytest.mark.parametrize("name", FIXED)
def test_each_fixed_c_file_compiles_on_its_own(name, tmp_path):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.fail("gcc missing: scripts/setup installs it")
    r = subprocess.run([gcc, *STRICT, str(fixed_c_root() / name)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_each_fixed_c_file_is_copied_by_a_template():
    templates = "".join(p.read_text() for p in templates_root().glob("*.j2"))
    for name in FIXED:
        assert f'fixed_c("{name}"' in templates, name


def test_the_copy_renames_every_placeholder_and_nothing_else():
    body = (fixed_c_root() / "key_clamp.c").read_text().partition(MARKER)[2].rstrip("\n")
    copied = fixed_c("key_clamp.c", "zq")
    assert copied == re.sub(r"\bCTL_", "ZQ_", re.sub(r"\bctl_", "zq_", body))
    assert "zq_clamp" in copied and "ZQ_NU" in copied


@pytest.mark.parametrize("arithmetic", ["float32", "q31"])
def test_the_generated_c_holds_no_placeholder_and_each_fixed_body(arithmetic):
    spec = spec_from_matrices("zq", [[0.5, 0.1], [0.0, 0.9]], [[1.0], [0.5]], [[1.0, 0.0]], [[0.1]], 0.01,
                              u_min=[-1.0], u_max=[1.0])
    c_text = generate(dataclasses.replace(spec, arithmetic=arithmetic)).files["zq.c"]
    assert not re.search(rf"\b(?:{PLACEHOLDER}|{PLACEHOLDER.upper()})_", c_text)
    used = ["bits.c", "valid.c"] + (["key_clamp.c"] if arithmetic == "float32" else ["q31_words.c", "q31_convert.c"])
    for name in used:
        assert fixed_c(name, "zq") in c_text, name
