"""Tests for the toolchain helpers every build goes through (pygen.toolchain).

One source of targets and flags, the one first-error-line helper, run_tool, the one
host compile, the one ARM link, the one ``.su`` reader and the compile cache.
Tests that need arm-none-eabi-gcc fail when it is missing (scripts/setup installs it).
"""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from pygen.core.errors import BuildError
from pygen.core.targets import BUILD_TARGETS, FIRMWARE_TARGETS, FPU_LESS_TARGETS, Q31_TARGETS
from pygen.toolchain.cache import native_module
from pygen.toolchain.compile import compile_host_object, compile_object
from pygen.toolchain.compiler import first_error_line, run_tool
from pygen.toolchain import targets as toolchain_targets
from pygen.toolchain.link import link_image
from pygen.toolchain.measure import stack_usage
from pygen.toolchain.targets import (HOST_CFLAGS, STRICT_WARNINGS, TARGETS, firmware_root, load_target)

ROOT = Path(__file__).resolve().parents[1]


# ---- one source of targets and flags ---------------------------------------


def test_target_names_are_the_firmware_folders():
    folders = sorted(p.parent.name for p in firmware_root().glob("*/target.json"))
    assert sorted(TARGETS) == folders and TARGETS == FIRMWARE_TARGETS
    assert BUILD_TARGETS == (*FIRMWARE_TARGETS, "host")


def test_fpu_less_targets_are_the_soft_float_boards():
    soft = tuple(t for t in TARGETS if "-mfloat-abi=soft" in load_target(t).cpu_flags)
    assert soft == FPU_LESS_TARGETS
    assert Q31_TARGETS == (*FPU_LESS_TARGETS, "host")


def test_host_flags_hold_every_strict_warning():
    assert set(STRICT_WARNINGS) <= set(HOST_CFLAGS)
    assert "-Werror" in HOST_CFLAGS and "-ffp-contract=off" in HOST_CFLAGS


def test_target_name_lists_are_defined_only_in_core():
    """Every layer imports the target lists from pygen.core.targets: no module names a set of its own."""
    defined = [f"{path.relative_to(ROOT)}: {line.strip()}" for path in sorted((ROOT / "pygen").rglob("*.py"))
               if path != ROOT / "pygen" / "core" / "targets.py"
               for line in path.read_text().splitlines() if re.match(r"[A-Z_]*TARGETS\b(: [^=]*)? =", line)]
    assert defined == ["pygen/toolchain/targets.py: TARGETS: tuple[str, ...] = FIRMWARE_TARGETS"], defined


# ---- first error line and run_tool ------------------------------------------


@pytest.mark.parametrize(
    "output, line",
    [
        ("a.c: In function 'f':\na.c:2:9: error: expected ';' before '}' token\n",
         "a.c:2:9: error: expected ';' before '}' token"),
        ("/usr/bin/ld: x.o: in function `main':\nx.c:(.text+0x8): undefined reference to `g'\n"
         "collect2: error: ld returned 1 exit status\n", "x.c:(.text+0x8): undefined reference to `g'"),
        ("ld: y.o: multiple definition of `h'; x.o: first defined here\ncollect2: error: ld returned 1\n",
         "ld: y.o: multiple definition of `h'; x.o: first defined here"),
        ("warning: something odd\n", "warning: something odd"),
        ("collect2: error: ld returned 1 exit status\n", "collect2: error: ld returned 1 exit status"),
        ("", "no diagnostic output"),
    ],
)
def test_first_error_line(output, line):
    assert first_error_line(output) == line


def test_run_tool_missing_program_is_one_line(tmp_path):
    with pytest.raises(BuildError) as exc:
        run_tool([str(tmp_path / "no-such-gcc"), "-v"], tmp_path, "host: compiling x.c")
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("host: compiling x.c failed: cannot run")


def test_run_tool_silent_failure_names_the_status(tmp_path):
    with pytest.raises(BuildError, match=r"^probe failed: false exited with status 1$"):
        run_tool([shutil.which("false")], tmp_path, "probe")


@pytest.mark.parametrize(
    "content, message",
    [
        (b'{"name": "lpc2148",', r"target\.json: invalid JSON \(Expecting"),
        (b"[1, 2]", r"target\.json: expected a JSON object, got list"),
        (b'{"name": "\xff"}', r"target\.json: not UTF-8 text .*; not a firmware target description"),
        (b" " * ((1 << 20) + 1), r"target\.json: larger than 1024 kB; not a firmware target description"),
        (None, r"target\.json: cannot read firmware target description"),
    ],
)
def test_bad_target_json_is_one_line_naming_the_file(tmp_path, monkeypatch, content, message):
    """target.json goes through the one bounded JSON reader (pygen.core.jsonfile)."""
    (tmp_path / "lpc2148").mkdir()
    if content is not None:
        (tmp_path / "lpc2148" / "target.json").write_bytes(content)
    monkeypatch.setattr(toolchain_targets, "firmware_root", lambda: tmp_path)
    with pytest.raises(BuildError, match=message) as exc:
        load_target("lpc2148")
    assert "\n" not in str(exc.value) and str(tmp_path / "lpc2148" / "target.json") in str(exc.value)


# ---- the one host compile ----------------------------------------------------


def test_host_compile_is_strict_and_one_line(tmp_path):
    src = tmp_path / "bad.c"
    src.write_text("float f(double d) { return d; }\n")
    with pytest.raises(BuildError) as exc:
        compile_host_object(src, tmp_path / "bad.o")
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("host: compiling bad.c failed:") and "float-conversion" in msg


def test_host_compile_is_reproducible_across_folders(tmp_path):
    objects = []
    for folder in ("a", "b/deeper"):
        d = tmp_path / folder
        d.mkdir(parents=True)
        (d / "ok.c").write_text("#include <stdint.h>\nint32_t twice(int32_t x);\nint32_t twice(int32_t x) { return 2 * x; }\n")
        flags = compile_host_object(d / "ok.c", d / "ok.o", extra_flags=["-fPIC"])
        assert flags == [*HOST_CFLAGS, "-fPIC"]
        objects.append((d / "ok.o").read_bytes())
    assert objects[0] == objects[1]
    assert str(tmp_path).encode() not in objects[0]


# ---- the one .su reader ----------------------------------------------------------


def test_stack_usage_reads_the_named_function(tmp_path):
    su = tmp_path / "hinf.su"
    su.write_text("controller/hinf.c:10:6:hinf_init\t0\tstatic\n"
                  "controller/hinf.c:20:14:hinf_step\t48\tstatic\n"
                  "controller/hinf.c:30:14:hinf_step_q31\t96\tstatic\n")
    assert stack_usage(su, "hinf_step") == 48
    assert stack_usage(su, "hinf_step_q31") == 96
    assert stack_usage(su, "hinf_reset") is None
    with pytest.raises(BuildError, match="cannot read stack usage file"):
        stack_usage(tmp_path / "missing.su", "hinf_step")


# ---- the one ARM link ----------------------------------------------------------------


@pytest.fixture
def _require_gcc():
    assert shutil.which("arm-none-eabi-gcc"), "arm-none-eabi-gcc missing: run scripts/setup"


@pytest.mark.usefixtures("_require_gcc")
def test_link_error_names_the_undefined_symbol(tmp_path):
    src = tmp_path / "caller.c"
    src.write_text("void missing_fn(void);\nvoid caller(void);\nvoid caller(void) { missing_fn(); }\n")
    board = load_target("cortex-m3")
    obj = compile_object(board, src, tmp_path / "obj")
    with pytest.raises(BuildError) as exc:
        link_image(board, tmp_path / "x.elf", [obj], options=["-nostartfiles", "-Wl,-u,caller", "-Wl,-e,caller"])
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("cortex-m3: linking x.elf failed:") and "missing_fn" in msg


# ---- the compile cache ------------------------------------------------------------------


def test_native_module_is_built_once_per_content(tmp_path, monkeypatch):
    monkeypatch.setenv("PYGEN_CACHE", str(tmp_path / "cache"))
    (tmp_path / "twice.h").write_text("#ifndef TWICE_H\n#define TWICE_H\nint twice(int x);\n#endif\n")
    (tmp_path / "twice.c").write_text('#include "twice.h"\nint twice(int x) { return 2 * x; }\n')
    first = native_module("_pygen_test_twice", tmp_path / "twice.h", tmp_path / "twice.c")
    assert first.lib.twice(21) == 42
    assert native_module("_pygen_test_twice", tmp_path / "twice.h", tmp_path / "twice.c") is first
    (tmp_path / "twice.c").write_text('#include "twice.h"\nint twice(int x) { return x + x + 1; }\n')
    changed = native_module("_pygen_test_twice", tmp_path / "twice.h", tmp_path / "twice.c")
    assert changed is not first and changed.lib.twice(21) == 43
    assert len(list((tmp_path / "cache" / "host").glob("_pygen_test_twice_*"))) == 2
