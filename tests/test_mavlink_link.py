"""The firmware's MAVLink 2 board link: the mavgen library it is built from, the receive path's
handling of every bad-frame class, commands and the velocity timeout (board_link.c on the host,
strict flags), a libFuzzer run of the receive path, and the shipped cortex-m4f image booted in
QEMU with its serial port to a file. Every frame is packed or parsed by pymavlink.
"""
from __future__ import annotations

import math
import re
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from libfuzzer import run_harness

from host_sim.fil.protocol import BAD_FRAMES, HostLink
from host_sim.setpoint import constants_from_manifest
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import MavlinkSpec, config_from_dict
from pygen.core.errors import ConfigError
from pygen.toolchain import firmware as fw
from pygen.toolchain import mavlink as mv
from pygen.toolchain.link_size import link_table
from pygen.toolchain.targets import STRICT_WARNINGS

ROOT = Path(__file__).resolve().parents[1]
COMMON = fw.firmware_root() / "common"
#: Inputs of the test's libFuzzer run: enough for every chunk shape and command to come up
#: (the seed corpus holds one frame of each message the board reads); the million-input run is
#: scripts/fuzz-mavlink.
FUZZ_RUNS = 4000


@pytest.fixture(scope="module")
def paper(default_design):
    return default_design, generate(spec_from_design(default_design))


def _parse(data: bytes) -> list:
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    return mav.parse_buffer(data) or []


# ---- the library -----------------------------------------------------------------------

def test_mavlink_library_is_mavgens_output_pinned_and_reproducible(tmp_path):
    assert mv._installed_version() == mv.PYMAVLINK_VERSION
    assert f"pymavlink=={mv.PYMAVLINK_VERSION}" in (ROOT / "pyproject.toml").read_text()
    assert f"pymavlink=={mv.PYMAVLINK_VERSION}" in (ROOT / "scripts" / "setup").read_text()
    cached = mv.mavlink_c_dir()
    again = tmp_path / "c"
    mv._generate(again)  # a second generation, today: byte-identical to the cached one
    files = sorted(p.relative_to(cached) for p in cached.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    assert all((cached / f).read_bytes() == (again / f).read_bytes() for f in files)
    version_h = (cached / "common" / "version.h").read_text()
    assert f'MAVLINK_BUILD_DATE "pymavlink {mv.PYMAVLINK_VERSION}"' in version_h
    assert '#define MAVLINK_WIRE_PROTOCOL_VERSION "2.0"' in version_h
    # no heap in the library the firmware compiles, nor in the board link
    for text in [p.read_text() for p in cached.glob("*.h")] + [(COMMON / "board_link.c").read_text()]:
        assert not re.search(r"\b(malloc|calloc|realloc|free)\s*\(", text)


def test_mavlink_settings_are_checked():
    assert config_from_dict({"mavlink": {"hover_thrust": 0.42}}).mavlink.hover_thrust == 0.42
    for bad, text in [({"hover_thrust": 1.0}, "mavlink.hover_thrust"), ({"system_id": 0}, "mavlink.system_id"),
                      ({"component_id": 256}, "mavlink.component_id"),
                      ({"velocity_timeout": 0.0}, "mavlink.velocity_timeout"),
                      ({"velocity_timeout": 61.0}, "mavlink.velocity_timeout")]:
        with pytest.raises(ConfigError, match=text):
            config_from_dict({"mavlink": bad})
    assert fw.link_defines(MavlinkSpec(velocity_timeout=0.001), 0.01)["PYGEN_MAV_TIMEOUT_TICKS"] == "1u"
    d = fw.link_defines(MavlinkSpec(velocity_timeout=0.25, hover_thrust=0.3), 0.01)
    assert (d["PYGEN_MAV_TIMEOUT_TICKS"], d["PYGEN_MAV_HEARTBEAT_TICKS"], d["PYGEN_MAV_PERIOD_US"]) == (
        "25u", "100u", "10000u")
    assert d["PYGEN_MAV_HOVER_THRUST"] == "0.300000012f"


# ---- board_link.c on the host ------------------------------------------------------------

LINK_DRIVER_C = r"""
#include <stdio.h>
#include <string.h>
#include <stdint.h>
#include "board.h"
#include "link.h"
#include "port.h"

const uint32_t pygen_tick_period_counts = 1000u;
volatile uint32_t pygen_tick_count, pygen_served_tick, pygen_step_count, pygen_overrun_count;
volatile uint32_t pygen_fault_count, pygen_clock_fault;
volatile int32_t pygen_last_status;

static uint32_t elapsed;
uint32_t pygen_port_tick_elapsed(void) { return elapsed += 10u; }

const uint32_t pygen_link_rx_waits = 1u;
static uint8_t rxq[4096]; static uint32_t rx_len, rx_pos;
static FILE *tx;
void pygen_link_hw_init(uint32_t fault) { (void)fault; }
void pygen_link_hw_send(const uint8_t *p, uint32_t n) { fwrite(p, 1u, n, tx); }
void pygen_link_hw_flush(void) { }
uint32_t pygen_link_hw_receive(uint8_t *p, uint32_t cap)
{
    uint32_t n = 0u;
    while (n < cap && rx_pos < rx_len) p[n++] = rxq[rx_pos++];
    return n;
}

static void put(const char *hex)
{
    unsigned b;
    while (sscanf(hex, "%2x", &b) == 1) { rxq[rx_len++] = (uint8_t)b; hex += 2; }
}

int main(int argc, char **argv)
{
    float v[3], r[3];
    const float f[3] = {1.0f, -2.0f, -30.0f};
    int i;
    unsigned k;
    tx = fopen(argv[1], "wb");
    pygen_clock_fault = 1u;
    board_init();
    board_set_hover_thrust(25.0f);
    for (i = 2; i < argc; ++i) {
        uint32_t mode;
        pygen_last_status = 0;
        if (strcmp(argv[i], "fault") == 0) {  /* the step reports FAULT (3) */
            pygen_last_status = 3;
            board_on_fault(3);
        } else if (strcmp(argv[i], "-") != 0) put(argv[i]);
        elapsed = 0u;
        pygen_tick_count++;
        pygen_served_tick = pygen_tick_count;
        board_read_velocity(v);
        board_read_reference(r);
        mode = board_read_mode();
        pygen_step_count++;
        board_write_force(f);
        board_write_attitude(30.0f, 0.2f, -0.1f);
        printf("v %g %g %g r %g %g %g mode %u rej", (double)v[0], (double)v[1], (double)v[2], (double)r[0],
               (double)r[1], (double)r[2], (unsigned)mode);
        for (k = 0u; k < PYGEN_LINK_REJECT_CLASSES; ++k) printf(" %u", (unsigned)pygen_link_rejected[k]);
        printf(" missing %u q %.9g %.9g %.9g %.9g t %.9g\n", (unsigned)pygen_link_missing_frames,
               (double)pygen_link_target[0], (double)pygen_link_target[1], (double)pygen_link_target[2],
               (double)pygen_link_target[3], (double)pygen_link_target[4]);
    }
    fclose(tx);
    return 0;
}
"""


def _run_driver(tmp_path: Path, chunks: list[bytes | str | None]) -> tuple[list[dict], list]:
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc is not None, "no host C compiler"
    (tmp_path / "driver.c").write_text(LINK_DRIVER_C)
    exe = tmp_path / "link"
    # pygen's strict flags on board_link.c; mavgen's headers as system headers (docs: -isystem)
    subprocess.run([cc, *STRICT_WARNINGS, "-Wno-unused-parameter", "-O1", f"-I{COMMON}", "-isystem",
                    str(mv.mavlink_c_dir()), "-DPYGEN_MAV_TIMEOUT_TICKS=3u", "-DPYGEN_MAV_HOVER_THRUST=0.4f",
                    str(tmp_path / "driver.c"), str(COMMON / "board_link.c"), "-o", str(exe), "-lm"],
                   check=True, capture_output=True, text=True)
    args = [c if isinstance(c, str) else c.hex() if c else "-" for c in chunks]
    out = subprocess.run([str(exe), str(tmp_path / "tx.bin"), *args], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    rows = []
    for line in out:
        w = line.split()
        rows.append({"v": tuple(map(float, w[1:4])), "r": tuple(map(float, w[5:8])), "mode": int(w[9]),
                     "rej": tuple(map(int, w[11:17])), "missing": int(w[18]),
                     "q": tuple(map(float, w[20:24])), "t": float(w[25])})
    return rows, _parse((tmp_path / "tx.bin").read_bytes())


def test_each_bad_frame_class_is_counted_and_never_reaches_the_controller(tmp_path):
    host = HostLink()
    good = host.velocity(10, [1.0, 2.0, 3.0])
    chunks: list[bytes | None] = [host.reference(0, [4.0, 5.0, 6.0]) + good]
    for kind in BAD_FRAMES:
        chunks.append(host.bad_velocity(kind, 20, [9.0, 9.0, 9.0]))
        if kind == "truncate":  # steps without a byte: the open frame was cut short at the 5th
            chunks += [None] * 5
    chunks.append(host.velocity(30, [-1.0, -2.0, -3.0]))
    rows, sent = _run_driver(tmp_path, chunks)
    assert rows[0]["v"] == (1, 2, 3) and rows[0]["r"] == (4, 5, 6) and rows[0]["rej"] == (0,) * 6
    # classes in link.h's order: crc, truncated, unknown, mavlink1, foreign (fields untouched)
    crc, cut = (1, 0, 0, 0, 0, 0), (1, 1, 0, 0, 0, 0)
    expected = [crc, crc, crc, crc, crc, crc, cut, (1, 1, 1, 0, 0, 0), (1, 1, 1, 1, 0, 0), (1, 1, 1, 1, 1, 0)]
    assert [r["rej"] for r in rows[1:11]] == expected
    assert all(r["v"] == (1, 2, 3) for r in rows[1:11])  # the last good velocity was held
    assert rows[-1]["v"] == (-1, -2, -3) and rows[-1]["missing"] == 10
    # everything the board sent parses in pymavlink, CRC good, from its own component
    assert sent and not [m for m in sent if m.get_type() == "BAD_DATA"]
    assert {m.get_srcSystem() for m in sent} == {1} and {m.get_srcComponent() for m in sent} == {191}
    kinds = [m.get_type() for m in sent]
    assert kinds[:2] == ["STATUSTEXT", "HEARTBEAT"]  # clock fault reported at boot, then presence
    assert kinds.count("SET_ATTITUDE_TARGET") == len(rows) == kinds.count("DEBUG_VECT")
    att = [m for m in sent if m.get_type() == "SET_ATTITUDE_TARGET"]
    assert {(m.target_system, m.target_component, m.type_mask) for m in att} == {(1, 1, 7)}


def test_velocity_timeout_holds_then_levels_at_hover_thrust(tmp_path):
    host = HostLink()
    chunks = [host.velocity(0, [0.5, 0.0, 0.0]), None, None, None, None, host.velocity(50, [0.5, 0.0, 0.0])]
    rows, sent = _run_driver(tmp_path, chunks)
    roll, pitch = 0.2, -0.1
    tilted = (math.cos(roll / 2) * math.cos(pitch / 2), math.sin(roll / 2) * math.cos(pitch / 2),
              math.cos(roll / 2) * math.sin(pitch / 2), -math.sin(roll / 2) * math.sin(pitch / 2))
    thrust = np.float32(np.float32(30.0) / np.float32(25.0)) * np.float32(0.4)
    for k in (0, 1, 2, 5):  # fresh, or held for fewer than the timeout's 3 steps
        assert np.allclose(rows[k]["q"], tilted, atol=1e-6) and rows[k]["t"] == pytest.approx(float(thrust))
    for k in (3, 4):  # 3 and 4 steps without a velocity: level at the [mavlink] hover thrust
        assert rows[k]["q"] == (1.0, 0.0, 0.0, 0.0) and rows[k]["t"] == pytest.approx(0.4)
    texts = [m.text for m in sent if m.get_type() == "STATUSTEXT"]
    assert texts.count("pygen: no velocity, level at hover thrust") == 1


def test_commands_reset_standby_and_shaper_are_acknowledged(tmp_path):
    host = HostLink()
    v = host.velocity(0, [0.0, 0.0, 0.0])
    arm = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
    user = mavlink2.MAV_CMD_USER_1
    chunks = [v, host.command(user, 1, 1) + v, host.command(user, 0, 0) + v, v, host.command(arm, 0) + v, v,
              host.command(arm, 1) + v, host.command(arm, 7) + v, host.command(user, 0, 1) + v,
              host.reference(0, [1.0, 0.0, 0.0], type_mask=0x0FFF) + v]
    rows, sent = _run_driver(tmp_path, chunks)
    reset, no_shaper = 1, 2
    assert [r["mode"] for r in rows] == [0, reset, no_shaper, no_shaper, no_shaper | reset, no_shaper | reset,
                                         no_shaper | reset, no_shaper, 0, 0]
    assert rows[4]["q"] == (1.0, 0.0, 0.0, 0.0) and rows[4]["t"] == pytest.approx(0.4)  # standby: level hover
    assert rows[7]["rej"][5] == 1 and rows[9]["rej"][5] == 2  # a bad param; velocity ignored by the mask
    assert rows[9]["r"] == (0, 0, 0)
    acks = [(m.command, m.result) for m in sent if m.get_type() == "COMMAND_ACK"]
    ok, denied = mavlink2.MAV_RESULT_ACCEPTED, mavlink2.MAV_RESULT_DENIED
    assert acks == [(user, ok), (user, ok), (arm, ok), (arm, ok), (arm, denied), (user, ok)]
    states = [m.system_status for m in sent if m.get_type() == "HEARTBEAT"]
    assert states[0] == mavlink2.MAV_STATE_ACTIVE


# ---- libFuzzer ----------------------------------------------------------------------------

def fuzz_mavlink(work: Path, code, runs: int, seed: int = 1, max_time: int = 300) -> list[int]:
    """Build tests/fuzz/fuzz_mavlink.c with main.c, board_link.c, mavgen's library and ``code``; run
    ``runs`` inputs from a corpus of one frame per message the board reads. Returns inputs, ticks,
    fresh velocities, rejected frames, fixed checksums and bytes sent."""
    k = constants_from_manifest(code.manifest)
    spec = MavlinkSpec()
    cos_tilt = math.cos(math.radians(k.max_tilt_deg)) * (1 - 1e-5)
    thrust_max = min(1.0, float(np.float32(k.thrust_max)) / float(np.float32(k.thrust_hover)) * spec.hover_thrust)
    host = HostLink()
    seeds = [host.velocity(10, [1.0, -2.0, 0.5]), host.reference(0, [5.0, 0.0, -1.0]),
             host.command(mavlink2.MAV_CMD_USER_1, 1, 0), host.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0),
             *[host.bad_velocity(kind, 20, [3.0, 3.0, 3.0]) for kind in BAD_FRAMES],
             host.mav.attitude_encode(0, 0.1, 0.2, 2.5, 0, 0, 0).pack(host.mav)]
    corpus = tuple(bytes([i % 2, len(f)]) + f + bytes([len(f)]) + f for i, f in enumerate(seeds))
    defines = ["-DPYGEN_NAME=hinf", "-DPYGEN_NAME_UPPER=HINF", "-DPYGEN_TIMER_COUNTS=1000u", "-Dmain=pygen_main",
               f"-DPYGEN_COS_TILT={cos_tilt!r}f", f"-DPYGEN_THRUST_NORM_MAX={thrust_max * (1 + 1e-6)!r}f"]
    return run_harness(work, "fuzz_mavlink.c", code.files, defines, runs=runs, seed=seed,
                       marker="pygen-fuzz-mavlink inputs ", counts=6, libs=("-lm",), seeds=corpus, max_time=max_time,
                       extra_flags=(f"-I{COMMON}", "-isystem", str(mv.mavlink_c_dir()), str(COMMON / "main.c"),
                                    str(COMMON / "board_link.c")))


def test_fuzzed_receive_path_keeps_the_attitude_target_finite_and_in_limits(paper, tmp_path):
    _, code = paper
    inputs, ticks, fresh, rejected, fixed, sent = fuzz_mavlink(tmp_path, code, FUZZ_RUNS)
    print(f"libFuzzer MAVLink receive path: {inputs} inputs, {ticks} ticks, {fresh} velocities accepted, "
          f"{rejected} frames rejected, {fixed} checksums fixed, no sanitizer report")
    assert inputs >= FUZZ_RUNS and ticks > inputs and fresh > 0 and rejected > 0 and fixed > 0 and sent > 0


# ---- the shipped cortex-m4f image in QEMU, no host attached --------------------------------

def test_cortex_m4f_image_in_qemu_heartbeats_then_levels_at_hover_thrust(paper, tmp_path):
    assert shutil.which("qemu-system-arm"), "qemu-system-arm missing: run scripts/setup"
    _, code = paper
    for fname, text in code.files.items():
        (tmp_path / fname).write_text(text)
    spec = MavlinkSpec()
    image = fw.build_firmware("cortex-m4f", tmp_path, "hinf", tmp_path / "fw", 0.01, mavlink=spec)
    serial = tmp_path / "serial.bin"
    proc = subprocess.Popen(["qemu-system-arm", "-M", "netduinoplus2", "-nographic", "-monitor", "none",
                             "-icount", "shift=3,sleep=off", "-kernel", str(image.elf), "-serial", f"file:{serial}"],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:  # 2.5 s of emulated flight: 250 steps, 3 heartbeats; a few seconds of wall time
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            msgs = _parse(serial.read_bytes()) if serial.exists() else []
            if sum(m.get_type() == "HEARTBEAT" for m in msgs) >= 3:
                break
            time.sleep(0.2)
    finally:
        proc.kill()
        proc.wait()
    msgs = _parse(serial.read_bytes())
    assert not [m for m in msgs if m.get_type() == "BAD_DATA"]
    beats = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    assert len(beats) >= 3 and {(m.get_srcSystem(), m.get_srcComponent(), m.type) for m in beats} == {
        (1, 191, mavlink2.MAV_TYPE_ONBOARD_CONTROLLER)}
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    assert texts[0].startswith("pygen: clock fault")  # QEMU's RCC reads zero: the HSE wait times out
    assert "pygen: no velocity, level at hover thrust" in texts
    att = [m for m in msgs if m.get_type() == "SET_ATTITUDE_TARGET"]
    timeout_ms = math.ceil(spec.velocity_timeout / 0.01) * 10
    after = [m for m in att if m.time_boot_ms > timeout_ms]
    assert len(after) >= 100
    assert {tuple(m.q) for m in after} == {(1.0, 0.0, 0.0, 0.0)}
    assert {m.thrust for m in after} == {float(np.float32(spec.hover_thrust))}
    # one SET_ATTITUDE_TARGET per 10 ms tick, stamped with the tick
    stamps = [m.time_boot_ms for m in att]
    assert stamps == list(range(stamps[0], stamps[0] + 10 * len(stamps), 10))


# ---- the quoted sizes (docs/measured.md) ---------------------------------------------------------------------

def test_docs_quote_the_measured_flash_and_ram(tmp_path):
    rows = {r.target: r for r in link_table(tmp_path)}
    readme = (ROOT / "docs" / "measured.md").read_text()
    for r in rows.values():
        line = (f"| {r.target} | {r.flash} B | {r.ram} B | {r.link_flash} B ({100 * r.link_flash / r.flash:.0f} %) "
                f"| {r.link_ram} B ({100 * r.link_ram / r.ram:.0f} %) |")
        assert line in readme, f"docs/measured.md's size row for {r.target} is not the measured {line}"
        assert re.search(rf"\| {r.target} \| [^|]+ \| {r.flash} B \| {r.ram} B \| \d+ B \|", readme), r.target
        assert 0 < r.link_flash < r.flash and 0 < r.link_ram < r.ram


def test_a_controller_fault_is_reported_once_per_episode(tmp_path):
    host = HostLink()
    v = host.velocity(0, [0.0, 0.0, 0.0])
    _, sent = _run_driver(tmp_path, [v, "fault", "fault", v, "fault"])
    texts = [m.text for m in sent if m.get_type() == "STATUSTEXT"]
    severities = {m.severity for m in sent if m.get_type() == "STATUSTEXT"}
    assert texts.count("pygen: controller fault, safe output") == 2 and severities == {mavlink2.MAV_SEVERITY_CRITICAL}
