"""NAME_force_to_setpoint: bit-exact with its numpy float32 twin, round trip to float32 rounding
within the limits, the documented clamp outside them, the safe output on invalid input,
reproducible and strict-flag clean; the libFuzzer run with sanitizers."""
import math
import shutil
import subprocess

import numpy as np
import pytest

from libfuzzer import run_harness, seed_inputs

from host_sim.cffi_build import build_host_module
from host_sim.setpoint import constants_from_manifest, force_to_setpoint, rebuild_force
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design, spec_from_matrices
from pygen.codegen.setpoint import THRUST_CAP
from pygen.core.config import config_from_dict
from pygen.design.pipeline import run_design
from pygen.toolchain import firmware as fw
from pygen.toolchain.targets import STRICT_WARNINGS
from user_controllers import large_coefficients

N = 100_000
F32 = np.float32
SPECIALS = np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, 1e-45, -1.2e-38, 3.4028235e38, -3.4028235e38,
                     1e20, -1e20, 1e-20, 52.92, -52.92, 2.646, -2.646, 26.46, -26.46], dtype=F32)


@pytest.fixture(scope="module")
def design(default_design):
    return default_design


@pytest.fixture(scope="module")
def paper(design):
    code = generate(spec_from_design(design))
    return code, build_host_module(code.files, "hinf", 7, 3, 3), constants_from_manifest(code.manifest)


def c_setpoints(host, f, yaw):
    """(thrust, roll, pitch) float32 arrays and status codes from the C, one call per force."""
    ffi, fn = host.ffi, getattr(host.lib, f"{host.name}_force_to_setpoint")
    fb, t, r, p = ffi.new("float[3]"), ffi.new("float *"), ffi.new("float *"), ffi.new("float *")
    out = np.zeros((len(f), 3), dtype=F32)
    status = np.zeros(len(f), dtype=int)
    for i in range(len(f)):
        fb[0], fb[1], fb[2] = (float(v) for v in f[i])
        status[i] = fn(fb, float(yaw[i]), t, r, p)
        out[i] = (t[0], r[0], p[0])
    return out, status


def assert_bit_exact(host, k, f, yaw):
    out, status = c_setpoints(host, f, yaw)
    twin = force_to_setpoint(f, yaw, k)
    mine = np.stack([twin.thrust, twin.roll, twin.pitch], axis=1)
    differing = np.flatnonzero(np.any(mine.view(np.uint32) != out.view(np.uint32), axis=1))
    assert differing.size == 0, (differing[:5], f[differing[:5]], yaw[differing[:5]])
    np.testing.assert_array_equal(status, twin.status)
    assert np.all(np.isfinite(out))
    return out, status


def mixed_forces(rng, n, k):
    """Forces inside and far outside the limits, with special values in a quarter of the components."""
    scale = rng.choice([1.0, k.thrust_max, 10 * k.thrust_max, 1e6], size=(n, 1))
    f = (rng.standard_normal((n, 3)) * scale).astype(F32)
    near_hover = rng.random(n) < 0.3  # mostly within the limits
    f[near_hover, :2] = rng.standard_normal((int(near_hover.sum()), 2)) * 0.2 * k.thrust_max
    f[near_hover, 2] = -rng.uniform(k.thrust_min, k.thrust_max, int(near_hover.sum()))
    special = rng.random((n, 3)) < 0.08
    f[special] = rng.choice(SPECIALS, size=int(special.sum()))
    yaw = rng.uniform(-20, 20, n).astype(F32)
    odd = rng.random(n) < 0.05
    yaw[odd] = rng.choice(np.array([np.nan, np.inf, -np.inf, 4096.0, -4096.0, np.nextafter(F32(4096), F32(1e9)),
                                    1e30, 0.0, -0.0, math.pi, -math.pi / 2, 1e-40], dtype=F32), size=int(odd.sum()))
    return f, yaw


def in_limit_forces(rng, n, k, margin=1e-5):
    """Forces strictly within the thrust range and the tilt limit (by ``margin`` in float64)."""
    t_min, t_max = k.thrust_min, k.thrust_max
    thrust = rng.uniform(t_min, t_max, 3 * n)
    tilt = rng.uniform(0.0, math.radians(k.max_tilt_deg), 3 * n)
    azimuth = rng.uniform(-math.pi, math.pi, 3 * n)
    f = np.stack([thrust * np.sin(tilt) * np.cos(azimuth), thrust * np.sin(tilt) * np.sin(azimuth),
                  -thrust * np.cos(tilt)], axis=1).astype(F32)
    f64 = f.astype(np.float64)
    v, h = -f64[:, 2], np.hypot(f64[:, 0], f64[:, 1])
    inside = ((v >= t_min * (1 + margin)) & (np.linalg.norm(f64, axis=1) <= t_max * (1 - margin))
              & (h <= v * math.tan(math.radians(k.max_tilt_deg)) * (1 - margin)))
    f = f[inside][:n]
    assert len(f) == n
    return f, rng.uniform(-4 * math.pi, 4 * math.pi, n).astype(F32)


def documented_clamp(f, k):
    """The header's clamp in float64: -f_z into the thrust range, then |f_h| <= min(v tan, sqrt(T_max^2 - v^2))."""
    f = f.astype(np.float64)
    v = np.clip(-f[:, 2], k.thrust_min, k.thrust_max)
    h = np.hypot(f[:, 0], f[:, 1])
    h_max = np.minimum(v * math.tan(math.radians(k.max_tilt_deg)), np.sqrt(np.maximum(k.thrust_max ** 2 - v * v, 0)))
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(h > h_max, h_max / h, 1.0)
    return np.stack([f[:, 0] * scale, f[:, 1] * scale, -v], axis=1)


def ulps_of(reference, error):
    """``error`` in float32 ulps of the magnitude of ``reference`` (rows)."""
    return error / np.spacing(np.linalg.norm(reference, axis=1).astype(F32)).astype(np.float64)


def test_header_states_the_convention_and_the_limits(paper):
    code, _, k = paper
    h = code.files["hinf.h"]
    assert "ZYX Euler angles, R = Rz(yaw) Ry(pitch) Rx(roll)" in h and "body z down" in h
    assert "[2.646, 52.92]" in h and "35 deg" in h and "26.46 N" in h and "INVALID_INPUT" in h
    assert code.manifest.symbols.force_to_setpoint == "hinf_force_to_setpoint"
    # the vehicle limits of the paper's 2.7 kg vehicle (docs/safety.md)
    assert k.thrust_min == pytest.approx(0.1 * 2.7 * 9.8, rel=1e-6)
    assert k.thrust_max == pytest.approx(2.0 * 2.7 * 9.8, rel=1e-6)


def test_bit_exact_with_the_twin_on_100000_mixed_forces(paper):
    _, host, k = paper
    f, yaw = mixed_forces(np.random.default_rng(13), N, k)
    out, status = assert_bit_exact(host, k, f, yaw)
    counts = np.bincount(status, minlength=3)
    print(f"force_to_setpoint C == numpy twin on {N} forces: OK {counts[0]}, SATURATED {counts[1]}, "
          f"INVALID {counts[2]}")
    assert counts.min() > 1000  # every branch is exercised


def test_round_trip_within_the_limits_to_float32_rounding(paper):
    _, host, k = paper
    f, yaw = in_limit_forces(np.random.default_rng(7), N, k)
    out, status = assert_bit_exact(host, k, f, yaw)
    assert np.all(status == 0)
    rebuilt = rebuild_force(out[:, 0], out[:, 1], out[:, 2], yaw)
    err = ulps_of(f.astype(np.float64), np.abs(rebuilt - f.astype(np.float64)).max(axis=1))
    print(f"force_to_setpoint round trip on {N} forces within the limits: max error {err.max():.3f} ulps of |f|")
    assert err.max() <= 2.5


def test_outside_the_limits_clamped_as_documented(paper):
    _, host, k = paper
    rng = np.random.default_rng(11)
    f = (rng.standard_normal((N, 3)) * rng.choice([20.0, 60.0, 1e4], size=(N, 1))).astype(F32)
    yaw = rng.uniform(-math.pi, math.pi, N).astype(F32)
    out, status = assert_bit_exact(host, k, f, yaw)
    saturated = status == 1
    assert saturated.sum() > N // 2
    expected = documented_clamp(f, k)
    rebuilt = rebuild_force(out[:, 0], out[:, 1], out[:, 2], yaw)
    err = ulps_of(np.maximum(np.abs(expected), k.thrust_min), np.abs(rebuilt - expected).max(axis=1))
    print(f"force_to_setpoint clamp on {saturated.sum()} forces outside the limits: max error {err.max():.3f} ulps")
    assert err.max() <= 3.0
    assert np.all((out[:, 0] >= F32(k.thrust_min)) & (out[:, 0] <= F32(k.thrust_max)))
    tilt = np.degrees(np.arccos(np.cos(out[:, 1].astype(np.float64)) * np.cos(out[:, 2].astype(np.float64))))
    assert tilt.max() <= k.max_tilt_deg + 1e-4
    # an inside force is never reported saturated, an outside one always is
    inside = np.all(np.abs(documented_clamp(f, k) - f) == 0, axis=1)
    assert not np.any(saturated & inside & (np.abs(f[:, 2]) < k.thrust_max * 0.99))


@pytest.mark.parametrize("yaw", [0.0, 1.0, -3.0, math.pi, 4096.0])
def test_downward_or_zero_demand_gives_minimum_thrust_level(paper, yaw):
    _, host, k = paper
    f = np.array([[0.0, 0.0, 5.0], [3.0, -4.0, 100.0], [0.0, 0.0, 0.0]], dtype=F32)
    y = np.full(3, yaw, dtype=F32)
    out, status = assert_bit_exact(host, k, f, y)
    assert np.all(status == 1)
    np.testing.assert_array_equal(out[[0, 2], 0], F32(k.thrust_min))
    np.testing.assert_array_equal(out[[0, 2], 1:], 0.0)
    # the vertical force is the minimum thrust; the horizontal one what the tilt limit allows, direction kept
    assert out[1, 0] == pytest.approx(k.thrust_min / math.cos(math.radians(k.max_tilt_deg)), rel=1e-6)
    rebuilt = rebuild_force(out[1:2, 0], out[1:2, 1], out[1:2, 2], y[1:2])[0]
    h = k.thrust_min * math.tan(math.radians(k.max_tilt_deg))
    np.testing.assert_allclose(rebuilt[:2], [h * 0.6, -h * 0.8], rtol=1e-5)


def test_invalid_input_gives_the_documented_safe_output(paper):
    _, host, k = paper
    bad = [np.nan, np.inf, -np.inf]
    f = np.array([[b, 0, -26.46] for b in bad] + [[0, b, -26.46] for b in bad] + [[0, 0, b] for b in bad]
                 + [[1.0, 2.0, -26.46]] * 5, dtype=F32)
    yaw = np.array([0.0] * 9 + [np.nan, np.inf, -np.inf, 4096.001, -1e30], dtype=F32)
    out, status = assert_bit_exact(host, k, f, yaw)
    assert np.all(status == 2)
    np.testing.assert_array_equal(out, np.tile([F32(k.thrust_hover), 0, 0], (len(f), 1)).astype(F32))
    # the largest yaw accepted is 4096 rad, reduced exactly
    out, status = assert_bit_exact(host, k, np.array([[1.0, 2.0, -26.46]], dtype=F32), np.array([-4096.0], dtype=F32))
    assert status[0] == 0
    rebuilt = rebuild_force(out[:, 0], out[:, 1], out[:, 2], np.array([-4096.0]))
    np.testing.assert_allclose(rebuilt[0], [1.0, 2.0, -26.46], atol=2e-5)


def test_other_limits_bit_exact_and_finite(tmp_path):
    """No minimum thrust (a thrust range from 0) and a bare controller with derived bounds (1e25
    coefficients: the thrust range is capped at 2^60 N so no square overflows)."""
    cfg = config_from_dict({"limits": {"min_thrust_fraction": 0.0, "max_tilt_deg": 60.0}})
    code = generate(spec_from_design(run_design(cfg)))
    c = large_coefficients()
    bare = generate(spec_from_matrices("hinf", c["A"], c["B"], c["C"], c["D"], c["dt"], c.get("trim")))
    assert constants_from_manifest(bare.manifest).thrust_max <= THRUST_CAP
    for gen in (code, bare):
        k = constants_from_manifest(gen.manifest)
        host = build_host_module(gen.files, "hinf", gen.manifest.dims.nx, 3, 3)
        f, yaw = mixed_forces(np.random.default_rng(3), 20_000, k)
        out, _ = assert_bit_exact(host, k, f, yaw)
        assert np.all((out[:, 0] >= F32(k.thrust_min)) & (out[:, 0] <= F32(k.thrust_max)))
    assert constants_from_manifest(code.manifest).thrust_min == 0.0


def test_no_setpoint_for_a_controller_that_is_not_three_outputs():
    code = generate(spec_from_matrices("ctl", [[0.5]], [[1.0, 0.0]], [[1.0], [2.0]], [[0.0, 0.0], [0.0, 0.0]], 0.01))
    assert "force_to_setpoint" not in code.files["ctl.h"] + code.files["ctl.c"]
    assert code.manifest.setpoint is None and code.manifest.symbols.force_to_setpoint is None


def test_reproducible_and_strict_flag_clean(design, tmp_path):
    a = generate(spec_from_design(design)).files
    b = generate(spec_from_design(design)).files
    assert a == b
    for name, text in a.items():
        (tmp_path / name).write_text(text)
    for cc in ("gcc", "arm-none-eabi-gcc"):
        exe = shutil.which(cc)
        if exe is None:
            pytest.fail(f"{cc} missing: scripts/setup installs it")
        subprocess.run([exe, "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion",
                        "-Wfloat-conversion", "-Wswitch-default", "-Werror", "-ffp-contract=off", "-O2",
                        *(["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"] if "arm" in cc else []),
                        "-c", str(tmp_path / "hinf.c"), "-o", str(tmp_path / f"{cc}.o")], check=True)
        # no libm: the object calls no sqrtf, atan2f, sinf or cosf
        nm = shutil.which("arm-none-eabi-nm" if "arm" in cc else "nm")
        syms = subprocess.run([nm, "-u", str(tmp_path / f"{cc}.o")], capture_output=True, text=True, check=True).stdout
        assert not [s for s in ("sqrt", "atan", "sin", "cos") if s in syms], syms


# every special value on every entry and steady forces from the seed corpus, then 500 mutated
# inputs (libfuzzer.seed_inputs; tests/test_safety.py says how the count was chosen)
FUZZ_RUNS = 500


@pytest.mark.slow
def test_libfuzzer_setpoint_no_sanitizer_report(tmp_path, design):
    """libFuzzer with ASan+UBSan on force_to_setpoint (forces and yaws from raw bytes mixed with
    special values): every output finite, thrust in range, tilt within the limit."""
    code = generate(spec_from_design(design))
    k = constants_from_manifest(code.manifest)
    cos_tilt = math.cos(math.radians(k.max_tilt_deg)) * (1 - 1e-6)
    calls, invalid = run_harness(tmp_path, "fuzz_setpoint.c", code.files, [
        "-DPYGEN_FORCE_TO_SETPOINT=hinf_force_to_setpoint",
        f"-DPYGEN_THRUST_MIN={float(F32(k.thrust_min))!r}f", f"-DPYGEN_THRUST_MAX={float(F32(k.thrust_max))!r}f",
        f"-DPYGEN_THRUST_HOVER={float(F32(k.thrust_hover))!r}f", f"-DPYGEN_COS_TILT={cos_tilt!r}",
        "-DPYGEN_INVALID_INPUT=HINF_INVALID_INPUT"], runs=FUZZ_RUNS, marker="pygen-fuzz-setpoint calls ",
        libs=("-lm",), seeds=seed_inputs(4, (1.0, 20.0)))
    print(f"libFuzzer force_to_setpoint: {calls} calls, {invalid} invalid inputs, no sanitizer report")
    assert calls >= 400_000 and invalid > 0, (calls, invalid)


MAIN_DRIVER_C = r"""
#include <stdio.h>
#include <stdint.h>
#include "board.h"
#include "port.h"

int pygen_service_tick(void);
void pygen_on_tick(void);
int pygen_port_start_tick(uint32_t counts) { (void)counts; return 0; }
void pygen_port_irq_disable(void) {}
void pygen_port_irq_enable(void) {}
void pygen_port_wait(void) {}

static char order[8];
static unsigned n_order;
static float force[3];
static float attitude[3];
void board_init(void) {}
void board_read_velocity(float v[3]) { v[0] = -3.0f; v[1] = 1.5f; v[2] = 0.5f; }
void board_read_reference(float r[3]) { r[0] = 0.0f; r[1] = 0.0f; r[2] = 0.0f; }
uint32_t board_read_mode(void) { return 0u; }
void board_set_hover_thrust(float thrust) { (void)thrust; }
void board_write_force(const float f[3])
{
    force[0] = f[0]; force[1] = f[1]; force[2] = f[2];
    order[n_order++] = 'F';
}
float board_read_yaw(void) { order[n_order++] = 'Y'; return 0.75f; }
void board_write_attitude(float thrust, float roll, float pitch)
{
    attitude[0] = thrust; attitude[1] = roll; attitude[2] = pitch;
    order[n_order++] = 'A';
}
void board_on_fault(int status) { (void)status; order[n_order++] = 'X'; }

int main(void)
{
    pygen_on_tick();
    if (pygen_service_tick() != 1) {
        return 1;
    }
    order[n_order] = '\0';
    printf("%s %a %a %a %a %a %a\n", order, (double)force[0], (double)force[1], (double)force[2],
           (double)attitude[0], (double)attitude[1], (double)attitude[2]);
    return 0;
}
"""


def test_firmware_loop_writes_the_setpoint_of_the_force_through_the_board(tmp_path, paper):
    """main.c (host-compiled with the generated controller): force first, then yaw, then the
    attitude set-point, which is the twin's set-point of that force at that yaw, bit for bit."""
    code, _, k = paper
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc is not None, "no host C compiler"
    common = fw.firmware_root() / "common"
    strict = list(STRICT_WARNINGS)
    for name, text in code.files.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "driver.c").write_text(MAIN_DRIVER_C)
    subprocess.run([cc, *strict, "-O1", "-ffp-contract=off", f"-I{common}", f"-I{tmp_path}", "-DPYGEN_NAME=hinf",
                    "-DPYGEN_NAME_UPPER=HINF", "-DPYGEN_TIMER_COUNTS=1000u", "-Dmain=pygen_firmware_main",
                    "-c", str(common / "main.c"), "-o", str(tmp_path / "main.o")], check=True, capture_output=True, text=True)
    exe = tmp_path / "loop"
    subprocess.run([cc, *strict, "-ffp-contract=off", f"-I{common}", str(tmp_path / "driver.c"), str(tmp_path / "main.o"),
                    str(tmp_path / "hinf.c"), "-o", str(exe)], check=True, capture_output=True, text=True)
    fields = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    assert fields[0] in ("FYA", "XFYA"), fields
    force = np.array([float.fromhex(x) for x in fields[1:4]], dtype=F32)
    attitude = np.array([float.fromhex(x) for x in fields[4:7]], dtype=F32)
    sp = force_to_setpoint(force[None, :], np.array([0.75], dtype=F32), k)
    np.testing.assert_array_equal(attitude.view(np.uint32),
                                  np.array([sp.thrust[0], sp.roll[0], sp.pitch[0]], dtype=F32).view(np.uint32))
    assert abs(attitude[1]) + abs(attitude[2]) > 0.01  # a non-trivial tilt
