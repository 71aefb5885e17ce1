"""Tests for pygen.toolchain.firmware and the firmware/ tree.

Every target is built from the hand-written stand-in controller in
tests/fixtures/dummy_ctrl.  Tests that need arm-none-eabi-gcc fail when it
is not installed (scripts/setup installs it); the missing-compiler tests
simulate its absence with PYGEN_ARM_GCC.
"""

from __future__ import annotations

import json
import re
import shutil
import struct
import subprocess
from pathlib import Path

import pytest

from pygen.core.errors import BuildError, ConfigError
from pygen.toolchain import firmware as fw
from pygen.toolchain.mavlink import mavlink_c_dir
from pygen.toolchain.targets import STRICT_WARNINGS

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "dummy_ctrl"
DT = 0.01  # dummy controller: HINF_DT = 0.01f

have_gcc = shutil.which("arm-none-eabi-gcc") is not None
# scripts/setup installs the cross toolchain; a missing compiler fails the tests that need it
needs_gcc = pytest.mark.usefixtures("_require_gcc")


@pytest.fixture
def _require_gcc():
    assert have_gcc, "arm-none-eabi-gcc missing: run scripts/setup"

EXPECTED_ARCH = {"lpc2148": "v4T", "cortex-m3": "v7", "cortex-m4f": "v7E-M"}
EXPECTED_CPU_FLAGS = {
    "lpc2148": ("-marm", "-mcpu=arm7tdmi-s", "-mfloat-abi=soft"),
    "cortex-m3": ("-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft"),
    "cortex-m4f": ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"),
}
# Timer cycles per 10 ms tick: PCLK 60 MHz, CCLK 100 MHz, HCLK 168 MHz.
EXPECTED_COUNTS = {"lpc2148": 600_000, "cortex-m3": 1_000_000, "cortex-m4f": 1_680_000}


def _tool(name: str, *args: str) -> str:
    proc = subprocess.run(
        [f"arm-none-eabi-{name}", *map(str, args)], capture_output=True, text=True, check=True
    )
    return proc.stdout


def _symbols(elf: Path) -> dict[str, tuple[int, str]]:
    """name -> (value, nm type letter)."""
    out = {}
    for line in _tool("nm", elf).splitlines():
        parts = line.split()
        if len(parts) == 3:
            out[parts[2]] = (int(parts[0], 16), parts[1])
    return out


def _words(path: Path, offset: int, count: int) -> tuple[int, ...]:
    data = path.read_bytes()
    return struct.unpack_from(f"<{count}I", data, offset)


@pytest.fixture(scope="session")
def builds(tmp_path_factory) -> dict[str, fw.FirmwareImage]:
    assert have_gcc, "arm-none-eabi-gcc missing: run scripts/setup"
    out = tmp_path_factory.mktemp("fw-a")
    return {t: fw.build_firmware(t, FIXTURE, "hinf", out / t, DT) for t in fw.TARGETS}


@pytest.fixture(scope="session")
def rebuilds(tmp_path_factory) -> dict[str, fw.FirmwareImage]:
    """Same inputs, but another output folder and a copy of the controller
    in another folder: the outputs must still be byte-identical."""
    assert have_gcc, "arm-none-eabi-gcc missing: run scripts/setup"
    base = tmp_path_factory.mktemp("fw-b")
    ctrl = base / "elsewhere" / "ctrl"
    shutil.copytree(FIXTURE, ctrl)
    return {
        t: fw.build_firmware(t, ctrl, "hinf", base / "deeper" / "out" / t, DT)
        for t in fw.TARGETS
    }


# ---- target descriptions -------------------------------------------------


def test_firmware_root_is_repo_tree():
    root = fw.firmware_root()
    assert (root / "common" / "main.c").is_file()
    assert (root / "common" / "board.h").is_file()


@pytest.mark.parametrize("target", fw.TARGETS)
def test_load_target(target):
    spec = fw.load_target(target)
    assert spec.name == target
    assert spec.cpu_flags == EXPECTED_CPU_FLAGS[target]
    assert spec.linker_script_path.is_file()
    assert all(p.is_file() for p in spec.source_paths)
    assert spec.cpu_arch == EXPECTED_ARCH[target]
    assert spec.flash_bytes > 0 and spec.ram_bytes > 0
    with pytest.raises(AttributeError):
        spec.name = "x"  # frozen


def test_target_parts_and_memory():
    m = {t: fw.load_target(t) for t in fw.TARGETS}
    assert (m["lpc2148"].flash_origin, m["lpc2148"].flash_bytes) == (0x0, 512 * 1024)
    assert (m["lpc2148"].ram_origin, m["lpc2148"].ram_bytes) == (0x40000000, 32 * 1024)
    assert m["lpc2148"].clock_hz == 60_000_000
    assert "LPC1768" in m["cortex-m3"].part
    assert (m["cortex-m3"].flash_origin, m["cortex-m3"].ram_origin) == (0x0, 0x10000000)
    assert m["cortex-m3"].clock_hz == 100_000_000
    assert "STM32F407" in m["cortex-m4f"].part
    assert (m["cortex-m4f"].flash_origin, m["cortex-m4f"].flash_bytes) == (0x08000000, 1 << 20)
    assert (m["cortex-m4f"].ram_origin, m["cortex-m4f"].ram_bytes) == (0x20000000, 128 * 1024)
    assert m["cortex-m4f"].clock_hz == 168_000_000


def test_unknown_target():
    with pytest.raises(ConfigError, match="unknown firmware target"):
        fw.load_target("avr")


# ---- missing compiler ----------------------------------------------------


def test_missing_compiler_env_override(monkeypatch, tmp_path):
    monkeypatch.setenv("PYGEN_ARM_GCC", "/nonexistent")
    with pytest.raises(BuildError) as exc:
        fw.cross_compiler()
    msg = str(exc.value)
    assert "\n" not in msg and "/nonexistent" in msg
    with pytest.raises(BuildError) as exc:
        fw.build_firmware("lpc2148", FIXTURE, "hinf", tmp_path, DT)
    assert "\n" not in str(exc.value)
    assert not list(tmp_path.glob("**/*.o"))


def test_missing_compiler_on_path(monkeypatch, tmp_path):
    monkeypatch.delenv("PYGEN_ARM_GCC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(BuildError) as exc:
        fw.cross_compiler()
    assert str(exc.value) == (
        "arm-none-eabi-gcc not found on PATH; "
        "install gcc-arm-none-eabi and libnewlib-arm-none-eabi"
    )


@needs_gcc
def test_env_override_is_used(monkeypatch):
    real = shutil.which("arm-none-eabi-gcc")
    monkeypatch.setenv("PYGEN_ARM_GCC", real)
    assert fw.cross_compiler() == real


# ---- the builds ----------------------------------------------------------


@needs_gcc
@pytest.mark.parametrize("target", fw.TARGETS)
def test_outputs_exist(builds, target):
    img = builds[target]
    assert img.target == target
    assert img.elf.name == f"hinf_{target}.elf"
    for path in (img.elf, img.bin, img.hex):
        assert path.is_file() and path.stat().st_size > 0
    assert img.elf.read_bytes()[:4] == b"\x7fELF"
    hex_lines = img.hex.read_text().split()
    assert hex_lines[0].startswith(":") and hex_lines[-1] == ":00000001FF"
    assert img.controller_object == img.objects[0]
    assert img.controller_object.name == "hinf.o" and img.controller_object.is_file()
    assert all(o.is_file() for o in img.objects)
    assert [o.name for o in img.objects[1:]][0] == "main.o"


@needs_gcc
@pytest.mark.parametrize("target", fw.TARGETS)
def test_manifest_entry(builds, target):
    img = builds[target]
    entry = img.manifest_entry(img.elf.parent)
    assert entry["elf"] == img.elf.name and entry["controller_object"] == "obj/controller/hinf.o"
    assert entry["part"] == fw.load_target(target).part
    assert (entry["flash_bytes"], entry["ram_bytes"], entry["step_stack_bytes"]) == (
        img.flash_bytes, img.ram_bytes, img.step_stack_bytes)
    json.dumps(entry)  # serialisable


@needs_gcc
@pytest.mark.parametrize("target", fw.TARGETS)
def test_cpu_architecture(builds, target):
    img = builds[target]
    attrs = _tool("readelf", "-A", img.elf)
    arch = re.search(r"^\s*Tag_CPU_arch:\s*(\S+)\s*$", attrs, re.MULTILINE)
    assert arch and arch.group(1) == EXPECTED_ARCH[target]
    flags = re.search(r"^\s*Flags:\s*(.*)$", _tool("readelf", "-h", img.elf), re.MULTILINE).group(1)
    if target == "cortex-m4f":
        assert re.search(r"Tag_FP_arch:\s*VFPv4-D16", attrs)
        assert re.search(r"Tag_ABI_VFP_args:\s*VFP registers", attrs)
        assert "hard-float ABI" in flags
    else:
        assert "Tag_FP_arch" not in attrs
        assert "soft-float ABI" in flags
    if target == "lpc2148":
        assert "Tag_CPU_arch_profile" not in attrs  # classic ARM, not M-profile
        assert re.search(r"Tag_ARM_ISA_use:\s*Yes", attrs)
    else:
        assert re.search(r"Tag_CPU_arch_profile:\s*Microcontroller", attrs)


@needs_gcc
@pytest.mark.parametrize("target", fw.TARGETS)
def test_sizes_fit_the_part(builds, target):
    img, spec = builds[target], fw.load_target(target)
    assert 0 < img.flash_bytes <= spec.flash_bytes
    assert 0 < img.ram_bytes <= spec.ram_bytes
    # The raw binary is the flash image: text + data, contiguous from the origin.
    assert img.bin.stat().st_size == img.flash_bytes
    # RAM includes the stacks the linker script reserves (>= 2 KiB main stack).
    assert img.ram_bytes >= 2048
    text, data, bss = map(int, _tool("size", "-B", "-d", img.elf).splitlines()[1].split()[:3])
    assert (img.flash_bytes, img.ram_bytes) == (text + data, data + bss)


@needs_gcc
@pytest.mark.parametrize("target", fw.TARGETS)
def test_step_stack(builds, target):
    img = builds[target]
    assert img.step_stack_bytes > 0
    su = img.controller_object.with_suffix(".su").read_text()
    line = next(ln for ln in su.splitlines() if ln.split("\t")[0].endswith(":hinf_step"))
    assert int(line.split("\t")[1]) == img.step_stack_bytes
    assert img.step_stack_bytes < 1024


@needs_gcc
@pytest.mark.parametrize("target", fw.TARGETS)
def test_rebuild_is_byte_identical(builds, rebuilds, target):
    a, b = builds[target], rebuilds[target]
    assert a.elf.parent != b.elf.parent
    assert a.bin.read_bytes() == b.bin.read_bytes()
    assert a.hex.read_bytes() == b.hex.read_bytes()
    assert a.elf.read_bytes() == b.elf.read_bytes()
    # and no absolute build path leaked into the image
    blob = a.elf.read_bytes()
    assert str(a.elf.parent).encode() not in blob
    assert str(FIXTURE).encode() not in blob


@needs_gcc
@pytest.mark.parametrize("target", fw.TARGETS)
def test_entry_point_and_vectors(builds, target):
    img, spec = builds[target], fw.load_target(target)
    header = _tool("readelf", "-h", img.elf)
    entry = int(re.search(r"Entry point address:\s*(0x[0-9a-f]+)", header).group(1), 16)
    flash = range(spec.flash_origin, spec.flash_origin + spec.flash_bytes)
    ram = range(spec.ram_origin, spec.ram_origin + spec.ram_bytes + 1)
    syms = _symbols(img.elf)
    assert entry in flash
    assert entry & ~1 == syms["Reset_Handler"][0] & ~1
    if target == "lpc2148":
        assert entry & 1 == 0  # ARM state
        words = _words(img.bin, 0, 8)
        assert words[0] == 0xE59FF018  # ldr pc, [pc, #0x18] -> reset address
        assert words[6] == 0xE51FFFF0  # IRQ: ldr pc, [pc, #-0xFF0] (VICVectAddr)
        assert _words(img.bin, 0x20, 1)[0] == syms["Reset_Handler"][0]
        assert sum(words) % (1 << 32) == 0  # valid-user-code checksum
        assert _words(img.bin, 0x1FC, 1)[0] == 0xFFFFFFFF  # no CRP
    else:
        sp, reset = _words(img.bin, 0, 2)
        assert sp in ram and sp % 8 == 0
        assert reset & 1 == 1 and reset == entry | 1  # Thumb bit set
        systick = _words(img.bin, 15 * 4, 1)[0]
        assert systick == syms["SysTick_Handler"][0] | 1
        if target == "cortex-m3":
            assert sum(_words(img.bin, 0, 8)) % (1 << 32) == 0  # LPC17xx checksum
            assert _words(img.bin, 0x2FC, 1)[0] == 0xFFFFFFFF  # no CRP


@needs_gcc
@pytest.mark.parametrize("target", fw.TARGETS)
def test_counters_live_in_ram(builds, target):
    img, spec = builds[target], fw.load_target(target)
    syms = _symbols(img.elf)
    for name in ("pygen_tick_count", "pygen_overrun_count", "pygen_step_count"):
        value, kind = syms[name]
        assert kind == "B"  # global, zero-initialised
        assert spec.ram_origin <= value < spec.ram_origin + spec.ram_bytes


@needs_gcc
@pytest.mark.parametrize("target", fw.TARGETS)
def test_float_code(builds, target):
    img = builds[target]
    syms = _symbols(img.elf)
    step = _tool("objdump", "-d", "--disassemble=hinf_step", img.elf)
    if target == "cortex-m4f":
        assert not [s for s in syms if s.startswith("__aeabi_f")]
        assert "vmul.f32" in step and "vfma" not in step  # -ffp-contract=off
    else:
        # soft float: the helpers come from libgcc
        assert "__aeabi_fmul" in syms and "__aeabi_fadd" in syms
        link_map = img.elf.with_suffix(".map").read_text()
        assert re.search(r"libgcc\.a\(_arm_mulsf3\.o\)", link_map)
        assert "vmul" not in step


@needs_gcc
@pytest.mark.parametrize("target", fw.TARGETS)
def test_tick_period_reaches_the_timer(builds, target):
    """pygen_start() (main.c, before the loop) passes PYGEN_TIMER_COUNTS to pygen_port_start_tick."""
    img = builds[target]
    main_dis = _tool("objdump", "-d", "--disassemble=pygen_start", img.elf)
    counts = EXPECTED_COUNTS[target]
    assert re.search(rf"\.word\s+0x{counts:08x}", main_dis) or f"#{counts}" in main_dis


# ---- strict compilation --------------------------------------------------


@needs_gcc
@pytest.mark.parametrize("target", fw.TARGETS)
def test_firmware_sources_compile_clean(target, tmp_path):
    spec = fw.load_target(target)
    root = fw.firmware_root()
    incs = [FIXTURE, root / "common", spec.directory]
    defines = {
        "PYGEN_NAME": "hinf",
        "PYGEN_NAME_UPPER": "HINF",
        "PYGEN_TIMER_CLOCK_HZ": f"{spec.timer_clock_hz}u",  # counts from HINF_DT
    }
    for src in (root / "common" / "main.c", root / "common" / "board_none.c", *spec.source_paths):
        obj = fw.compile_object(spec, src, tmp_path / src.stem, incs, defines,
                                system_include_dirs=[mavlink_c_dir()])
        assert obj.is_file()
        if src.suffix == ".c":
            assert obj.with_suffix(".su").is_file()


@needs_gcc
@pytest.mark.parametrize(
    "code, flag",
    [
        ("float f(double d) { return d; }\n", "float-conversion"),
        ("double g(float x) { return x * 2.0; }\n", "double-promotion"),
        ("unsigned char h(int i) { return i; }\n", "conversion"),
        ("int k(void) { int unused; return 0; }\n", "unused-variable"),
    ],
)
def test_warnings_are_errors(tmp_path, code, flag):
    src = tmp_path / "bad.c"
    src.write_text(code)
    with pytest.raises(BuildError) as exc:
        fw.compile_object("cortex-m3", src, tmp_path / "o")
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith("cortex-m3:") and "error" in msg and flag in msg


@needs_gcc
def test_controller_compile_error_is_one_line(tmp_path):
    ctrl = tmp_path / "ctrl"
    shutil.copytree(FIXTURE, ctrl)
    c = ctrl / "hinf.c"
    c.write_text(c.read_text().replace("return HINF_OK;", "return HINF_OK"))
    with pytest.raises(BuildError) as exc:
        fw.build_firmware("lpc2148", ctrl, "hinf", tmp_path / "out", DT)
    msg = str(exc.value)
    assert "\n" not in msg
    assert "lpc2148" in msg and "hinf.c" in msg and "error:" in msg


# ---- names, rates, board hooks -------------------------------------------


def _renamed_controller(dst: Path, name: str, dt: str | None = None) -> Path:
    dst.mkdir(parents=True)
    for ext in ("h", "c"):
        text = (FIXTURE / f"hinf.{ext}").read_text()
        text = text.replace("hinf", name).replace("HINF", name.upper())
        if dt is not None:
            text = text.replace("_DT 0.01f", f"_DT {dt}")
        (dst / f"{name}.{ext}").write_text(text)
    return dst


@needs_gcc
def test_other_controller_name(tmp_path):
    ctrl = _renamed_controller(tmp_path / "ctrl", "my_ctrl")
    img = fw.build_firmware("cortex-m3", ctrl, "my_ctrl", tmp_path / "out", DT)
    assert img.elf.name == "my_ctrl_cortex-m3.elf"
    assert img.controller_object.name == "my_ctrl.o"
    syms = _symbols(img.elf)
    assert "my_ctrl_step" in syms and "hinf_step" not in syms
    assert img.step_stack_bytes > 0


def test_invalid_name(tmp_path):
    with pytest.raises(ConfigError, match="C identifier"):
        fw.build_firmware("lpc2148", FIXTURE, "9lives", tmp_path, DT)


def test_missing_controller_files(tmp_path):
    with pytest.raises(BuildError, match="does not exist"):
        fw.build_firmware("lpc2148", tmp_path, "hinf", tmp_path / "out", DT)


@pytest.mark.parametrize("dt", [0.0, -0.01, float("nan"), float("inf"), "fast", None])
def test_sample_time_must_be_positive_and_finite(tmp_path, dt):
    with pytest.raises(ConfigError, match="sample time"):
        fw.build_firmware("cortex-m4f", FIXTURE, "hinf", tmp_path, dt)
    assert not list(tmp_path.glob("**/*.o"))


@pytest.mark.parametrize(
    "target, dt, counts",
    [("lpc2148", 0.01, 600_000), ("cortex-m3", 0.001, 100_000), ("cortex-m4f", 0.01, 1_680_000),
     ("cortex-m4f", 0.002, 336_000), ("lpc2148", 1.0, 60_000_000)],
)
def test_timer_counts_from_dt(target, dt, counts):
    """Timer cycles per tick are the timer clock times dt (PCLK 60 MHz, CCLK 100 MHz, HCLK 168 MHz)."""
    assert fw.timer_counts(fw.load_target(target), dt) == counts


@pytest.mark.parametrize(
    "target, dt, problem",
    [("cortex-m4f", 1.0, "tick timer"),             # 168e6 counts: more than the 24-bit SysTick
     ("lpc2148", 1e-8, "tick timer"),                # 0.6 counts: fewer than 2
     ("cortex-m4f", 1.0 / 6.9e6, "within 0.01%")],   # 24.35 counts: 24 give 7.0 MHz, 1.4 % off
)
def test_timer_counts_out_of_reach(target, dt, problem):
    with pytest.raises(ConfigError, match=problem):
        fw.timer_counts(fw.load_target(target), dt)


@needs_gcc
def test_slow_tick_builds_where_the_timer_reaches(tmp_path):
    # 1 Hz: 168e6 counts do not fit the 24-bit SysTick, but do fit Timer0.
    ctrl = _renamed_controller(tmp_path / "slow", "slow", dt="1.0f")
    with pytest.raises(ConfigError, match="tick timer"):
        fw.build_firmware("cortex-m4f", ctrl, "slow", tmp_path / "m4", 1.0)
    img = fw.build_firmware("lpc2148", ctrl, "slow", tmp_path / "arm7", 1.0)
    main_dis = _tool("objdump", "-d", "--disassemble=pygen_start", img.elf)
    assert re.search(rf"\.word\s+0x{60_000_000:08x}", main_dis)


@needs_gcc
def test_board_hooks_can_be_overridden(tmp_path, builds):
    board = tmp_path / "board.c"
    board.write_text(
        '#include "board.h"\n'
        "volatile float last_force[3];\n"
        "void board_write_force(const float f[3])\n"
        "{\n    last_force[0] = f[0];\n    last_force[1] = f[1];\n    last_force[2] = f[2];\n}\n"
    )
    img = fw.build_firmware(
        "cortex-m4f", FIXTURE, "hinf", tmp_path / "out", DT, extra_sources=[board]
    )
    assert _symbols(img.elf)["board_write_force"][1] == "T"  # the strong one won
    assert _symbols(builds["cortex-m4f"].elf)["board_write_force"][1] == "W"  # default is weak
    assert "last_force" in _symbols(img.elf)


# ---- the main loop's logic, on the host ----------------------------------

HOST_SPY_H = r"""
#ifndef SPY_H
#define SPY_H
#define SPY_NX 1
#define SPY_NE 3
#define SPY_NU 3
#define SPY_DT 0.01f
typedef enum { SPY_OK = 0, SPY_ERR_SATURATED = 3 } spy_status_t;
typedef struct { float x[SPY_NX]; } spy_state_t;
void spy_init(spy_state_t *s);
void spy_reset(spy_state_t *s);
spy_status_t spy_step(spy_state_t *s, const float e[SPY_NE], float u[SPY_NU]);
#endif
"""

HOST_DRIVER_C = r"""
#include <stdio.h>
#include <stdint.h>
#include "board.h"
#include "port.h"
#include "spy.h"

int pygen_service_tick(void);

/* host port */
static int irq_masked;
int pygen_port_start_tick(uint32_t counts) { (void)counts; return 0; }
void pygen_port_irq_disable(void) { irq_masked = 1; }
void pygen_port_irq_enable(void) { irq_masked = 0; }
void pygen_port_wait(void) {}

/* spy controller */
static float last_e[3];
static unsigned ticks_during_step;
static spy_status_t next_status = SPY_OK;
static int step_calls;
static int init_calls;
void spy_init(spy_state_t *s) { s->x[0] = 0.0f; init_calls++; }
void spy_reset(spy_state_t *s) { s->x[0] = 0.0f; }
spy_status_t spy_step(spy_state_t *s, const float e[SPY_NE], float u[SPY_NU])
{
    unsigned i;
    (void)s;
    for (i = 0u; i < ticks_during_step; ++i) {
        pygen_on_tick(); /* timer interrupt arrives while the step runs */
    }
    for (i = 0u; i < 3u; ++i) {
        last_e[i] = e[i];
        u[i] = (float)(i + 1u) * 10.0f;
    }
    step_calls++;
    return next_status;
}

/* board: v = (1, 2, 3), r = (10, 20, 30); log the order of calls.  main.c
 * has no default hooks (firmware/common/board_link.c has them), so the
 * driver defines every one. */
static char order[64];
void board_init(void) {}
static unsigned n_order;
static int fault_status = -100;
static float last_u[3];
void board_read_velocity(float v[3]) { v[0] = 1.0f; v[1] = 2.0f; v[2] = 3.0f; }
void board_read_reference(float r[3]) { r[0] = 10.0f; r[1] = 20.0f; r[2] = 30.0f; }
static uint32_t next_mode;
uint32_t board_read_mode(void) { return next_mode; }
void board_set_hover_thrust(float thrust) { (void)thrust; }
void board_write_force(const float f[3])
{
    last_u[0] = f[0]; last_u[1] = f[1]; last_u[2] = f[2];
    if (n_order < sizeof order - 1u) order[n_order++] = 'W';
}
void board_on_fault(int status)
{
    fault_status = status;
    if (n_order < sizeof order - 1u) order[n_order++] = 'F';
}

static int failures;
#define CHECK(cond) do { if (!(cond)) { printf("FAIL line %d: %s\n", __LINE__, #cond); failures++; } } while (0)

int main(void)
{
    CHECK(pygen_service_tick() == 0);             /* no tick yet */
    CHECK(step_calls == 0);

    pygen_on_tick();                              /* tick 1, on time */
    CHECK(pygen_service_tick() == 1);
    CHECK(last_e[0] == 9.0f && last_e[1] == 18.0f && last_e[2] == 27.0f);
    CHECK(last_u[0] == 10.0f && last_u[1] == 20.0f && last_u[2] == 30.0f);
    CHECK(pygen_overrun_count == 0u && pygen_step_count == 1u);
    CHECK(pygen_service_tick() == 0);             /* nothing pending */
    CHECK(irq_masked == 0);

    ticks_during_step = 1u;                       /* tick 3 while serving 2 */
    pygen_on_tick();
    CHECK(pygen_service_tick() == 1);
    CHECK(pygen_overrun_count == 1u);
    ticks_during_step = 0u;
    CHECK(pygen_service_tick() == 1);             /* late tick 3 is served */
    CHECK(pygen_service_tick() == 0);
    CHECK(pygen_overrun_count == 1u && pygen_step_count == 3u);

    ticks_during_step = 2u;                       /* ticks 5, 6 while serving 4 */
    pygen_on_tick();
    CHECK(pygen_service_tick() == 1);
    ticks_during_step = 0u;
    CHECK(pygen_overrun_count == 3u);
    CHECK(pygen_service_tick() == 1);             /* one step for the newest */
    CHECK(pygen_service_tick() == 0);
    CHECK(pygen_step_count == 5u && pygen_tick_count == 6u);

    pygen_on_tick();                              /* 7 and 8 before the loop */
    pygen_on_tick();                              /* picks 7 up: 8 overruns */
    CHECK(pygen_overrun_count == 4u);
    CHECK(pygen_service_tick() == 1);
    CHECK(pygen_service_tick() == 0);
    CHECK(pygen_overrun_count == 4u);

    n_order = 0u;                                 /* non-OK status */
    next_status = SPY_ERR_SATURATED;
    pygen_on_tick();
    CHECK(pygen_service_tick() == 1);
    CHECK(fault_status == 3 && pygen_fault_count == 1u && pygen_last_status == 3);
    CHECK(n_order == 2u && order[0] == 'F' && order[1] == 'W'); /* fault first */
    next_status = SPY_OK;
    pygen_on_tick();
    CHECK(pygen_service_tick() == 1);
    CHECK(pygen_fault_count == 1u && pygen_last_status == 0);
    CHECK(irq_masked == 0);

    init_calls = 0;                               /* PYGEN_MODE_RESET: init before the step */
    next_mode = 1u;
    pygen_on_tick();
    CHECK(pygen_service_tick() == 1);
    CHECK(init_calls == 1 && step_calls > 0);
    next_mode = 0u;
    pygen_on_tick();
    CHECK(pygen_service_tick() == 1);
    CHECK(init_calls == 1);

    if (failures == 0) {
        printf("OK\n");
    }
    return failures == 0 ? 0 : 1;
}
"""


def test_main_loop_logic_on_host(tmp_path):
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc is not None, "no host C compiler"
    (tmp_path / "spy.h").write_text(HOST_SPY_H)
    (tmp_path / "driver.c").write_text(HOST_DRIVER_C)
    common = fw.firmware_root() / "common"
    strict = STRICT_WARNINGS
    exe = tmp_path / "loop"
    cmd = [
        cc, *strict, "-O1", f"-I{common}", f"-I{tmp_path}",
        "-DPYGEN_NAME=spy", "-DPYGEN_NAME_UPPER=SPY", "-DPYGEN_TIMER_COUNTS=1000u",
        "-Dmain=pygen_firmware_main",  # main.c's main() is an endless loop
        "-c", str(common / "main.c"), "-o", str(tmp_path / "main.o"),
    ]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    subprocess.run(
        [cc, *strict, f"-I{common}", f"-I{tmp_path}", str(tmp_path / "driver.c"),
         str(tmp_path / "main.o"), "-o", str(exe)],
        check=True, capture_output=True, text=True,
    )
    run = subprocess.run([str(exe)], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout
    assert run.stdout.strip() == "OK"
