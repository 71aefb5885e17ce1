"""Firmware in the loop: the firmware images boot in emulators and fly the paper
scenario against the host nonlinear plant (host_sim.fil, pygen fil).

qemu-system-arm, unicorn and arm-none-eabi-gcc are installed by scripts/setup; a
missing tool fails these tests.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import warnings

import numpy as np
import pytest

from host_sim.fil.images import SlowStep
from host_sim.fil.protocol import FrameParser, crc16, setpoint_frame
from host_sim.fil.run import run_fil
from pygen.toolchain import firmware as fw
from pygen.toolchain.targets import STRICT_WARNINGS
from pygen.cli.main import main
from pygen.codegen.render import generate, spec_from_design
from pygen.core.config import config_from_dict
from pygen.design.pipeline import run_design

TARGETS = ("lpc2148", "cortex-m3", "cortex-m4f")


@pytest.fixture(scope="module")
def paper():
    assert shutil.which("qemu-system-arm"), "qemu-system-arm missing: run scripts/setup"
    assert shutil.which("arm-none-eabi-gcc"), "arm-none-eabi-gcc missing: run scripts/setup"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        design = run_design(config_from_dict({}))
    return design, generate(spec_from_design(design))


# ---- protocol ------------------------------------------------------------------------

def _boot(version=1, fault=0) -> bytes:
    body = bytes([0x80, 8]) + version.to_bytes(4, "little") + fault.to_bytes(4, "little")
    return b"\xa5\x5a" + body + crc16(body).to_bytes(2, "little")


def test_crc16_ccitt_false_check_value():
    assert crc16(b"123456789") == 0x29B1
    assert crc16(b"") == 0xFFFF


def test_parser_resyncs_and_counts_bad_frames():
    good = _boot(fault=2)
    broken = bytearray(_boot())
    broken[6] ^= 1
    p = FrameParser()
    frames = p.feed(b"\x00\x13" + bytes(broken) + good[:5])
    assert frames == [] and p.bad == 2  # leading garbage, bad CRC
    frames = p.feed(good[5:] + b"\xa5")  # a trailing sync byte may start the next frame
    assert [f.clock_fault for f in frames] == [2] and p.bad == 2


# ---- the 6000-step paper run on every target, twice ------------------------------------

@pytest.mark.slow
def test_all_targets_paper_6000_steps_bit_identical_and_repeatable(paper, tmp_path, capsys):
    design, code = paper
    assert main(["fil", "--target", "all", "--steps", "6000", "--json", "--work", str(tmp_path / "a")]) == 0
    first = {r["target"]: r for r in json.loads(capsys.readouterr().out)["targets"]}
    assert sorted(first) == sorted(TARGETS)
    for target, r in first.items():
        assert r["steps"] == 6000, target
        assert r["differing_force_bits"] == 0 and r["status_mismatches"] == 0, target
        assert (r["overruns"], r["late_ticks"], r["bad_frames"], r["missing_frames"]) == (0, 0, 0, 0), target
        assert r["host_bad_frames"] == 0, target
        assert {"controller/hinf.o", "common/main.o"} <= set(r["identical_objects"]), target
    # QEMU does not model the STM32 RCC nor the LPC1768 SCB: the bounded waits time out and
    # the images run on from the internal oscillator, reporting PYGEN_CLOCK_FAULT_OSC.
    assert first["cortex-m4f"]["clock_fault"] == 1 and first["cortex-m3"]["clock_fault"] == 1
    assert first["lpc2148"]["clock_fault"] == 0  # the unicorn PLL model locks
    for target in TARGETS:
        again = run_fil(target, code, design, tmp_path / "b", steps=6000)
        assert again.digest == first[target]["trace_sha256"], f"{target}: second run differs"


# ---- overruns: a deliberately slow step ---------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("target", ["lpc2148", "cortex-m4f"])
def test_slow_step_overruns_are_counted_and_seen_by_the_plant(paper, tmp_path, target):
    design, code = paper
    res = run_fil(target, code, design, tmp_path, steps=1005, slow=SlowStep(every=100, ticks=2))
    rec = res.record
    assert res.differing_force_bits == 0 and res.status_mismatches == 0
    # steps 100, 200, ..., 1000 each wait for 2 more ticks: 2 overruns apiece
    assert res.overruns == 20
    gaps = np.diff(rec.tick)
    slow_rows = np.flatnonzero(gaps != 1)
    assert list(gaps[slow_rows]) == [2] * 10
    assert list(slow_rows + 1) == list(range(100, 1001, 100))  # frame index k is step k + 1
    # the plant held the slow steps' forces over the skipped tick and saw the late one
    assert res.late_ticks == res.overruns
    assert list(np.diff(rec.row)[slow_rows]) == [2] * 10


# ---- link faults: a corrupted and a dropped setpoint frame ------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("target, transport", [("lpc2148", "uart"), ("lpc2148", "semihosting"),
                                               ("cortex-m4f", "semihosting"), ("cortex-m3", "semihosting")])
def test_corrupted_and_dropped_frames_are_counted_and_ignored(paper, tmp_path, target, transport):
    design, code = paper
    res = run_fil(target, code, design, tmp_path, transport=transport, steps=200,
                  faults={50: "corrupt", 120: "drop"})
    rec = res.record
    # the corrupted frame is bad; both steps (rows 50 and 120) found no valid setpoint
    assert (res.bad_frames, res.missing_frames) == (1, 2)
    held = np.flatnonzero(rec.flags & 1)
    assert list(rec.row[held]) == [50, 120]
    assert list(rec.in_seq[held]) == [49, 119]  # the last good setpoint was held
    ok = np.setdiff1d(np.arange(len(rec.row)), held)
    assert np.array_equal(rec.in_seq[ok], rec.row[ok])
    # the controller only ever saw the setpoints it reports: bit-identical replay
    assert res.differing_force_bits == 0 and res.status_mismatches == 0
    assert res.steps == 200


# ---- clock fallback and the UART smoke run ------------------------------------------

def test_lpc2148_runs_on_without_pll_lock(paper, tmp_path):
    design, code = paper
    res = run_fil("lpc2148", code, design, tmp_path, steps=50, pll_locks=False)
    assert res.clock_fault == 2  # PYGEN_CLOCK_FAULT_PLL: running from the 12 MHz crystal
    assert res.steps == 50 and res.differing_force_bits == 0
    assert res.boot_instructions > 200000  # the bounded wait did time out


@pytest.mark.slow
@pytest.mark.parametrize("target, steps", [("cortex-m4f", 200), ("cortex-m3", 60)])
def test_uart_transport_data_are_bit_identical(paper, tmp_path, target, steps):
    design, code = paper
    res = run_fil(target, code, design, tmp_path, transport="uart", steps=steps)
    assert res.steps == steps
    assert res.differing_force_bits == 0 and res.status_mismatches == 0
    assert res.host_bad_frames == 0


# ---- command line --------------------------------------------------------------------

@pytest.mark.parametrize("argv, text", [
    (["--target", "lpc1768"], "--target: unknown target"),
    (["--steps", "0"], "--steps: must be 1..6000"),
    (["--steps", "6001"], "--steps: must be 1..6000"),
    (["--steps", "ten"], "--steps: expected a whole number"),
    (["--transport", "can"], "--transport: unknown transport"),
    (["--scenario", "nope"], "unknown scenario"),
    (["--work"], "cannot write output directory"),
])
def test_bad_arguments_are_one_line_and_exit_2(argv, text, capsys, tmp_path):
    if argv == ["--work"]:
        (tmp_path / "file").write_text("x")
        argv = ["--work", str(tmp_path / "file" / "sub")]
    assert main(["fil", *argv]) == 2
    err = capsys.readouterr().err
    assert text in err and err.count("\n") == 1


# ---- the board link's C on the host ---------------------------------------------------

LINK_DRIVER_C = r"""
#include <stdio.h>
#include <string.h>
#include <stdint.h>
#include "board.h"
#include "link.h"
#include "port.h"

/* main.c's globals */
const uint32_t pygen_tick_period_counts = 1000u;
volatile uint32_t pygen_tick_count, pygen_served_tick, pygen_step_count, pygen_overrun_count;
volatile uint32_t pygen_fault_count, pygen_clock_fault;
volatile int32_t pygen_last_status;

/* fake port: every elapsed() read advances the clock by 10 counts */
static uint32_t elapsed, elapsed_reads;
uint32_t pygen_port_tick_elapsed(void) { elapsed_reads++; return elapsed += 10u; }

/* fake UART transport: bytes queued by the test, frames sent recorded */
const uint32_t pygen_link_rx_waits = 1u;
static uint8_t rxq[512]; static uint32_t rx_len, rx_pos;
static uint8_t tx[256]; static uint32_t tx_len;
void pygen_link_hw_init(uint32_t fault) { (void)fault; }
void pygen_link_hw_send(const uint8_t *p, uint32_t n) { memcpy(tx, p, n); tx_len = n; }
uint32_t pygen_link_hw_receive(uint8_t *p, uint32_t cap)
{
    uint32_t n = 0u;
    while (n < cap && rx_pos < rx_len) p[n++] = rxq[rx_pos++];
    return n;
}

static void put(const char *hex)   /* queue one frame given as hex */
{
    unsigned b;
    while (sscanf(hex, "%2x", &b) == 1) { rxq[rx_len++] = (uint8_t)b; hex += 2; }
}

int main(int argc, char **argv)
{
    float v[3], r[3];
    int i;
    board_init();
    printf("crc %04x\n", pygen_link_crc16((const uint8_t *)"123456789", 9u));
    for (i = 1; i < argc; ++i) {
        if (strcmp(argv[i], "-") != 0) put(argv[i]);
        elapsed = 0u; elapsed_reads = 0u;
        board_read_velocity(v);
        board_read_reference(r);
        printf("step %d v %g %g %g r %g %g %g bad %u missing %u reads %u\n", i, (double)v[0], (double)v[1],
               (double)v[2], (double)r[0], (double)r[1], (double)r[2], (unsigned)pygen_link_bad_frames,
               (unsigned)pygen_link_missing_frames, (unsigned)elapsed_reads);
    }
    return 0;
}
"""


def test_board_link_c_parses_holds_and_bounds_its_wait(tmp_path):
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc is not None, "no host C compiler"
    common = fw.firmware_root() / "common"
    strict = STRICT_WARNINGS
    (tmp_path / "driver.c").write_text(LINK_DRIVER_C)
    exe = tmp_path / "link"
    subprocess.run([cc, *strict, "-Wno-unused-parameter", "-O1", f"-I{common}", str(tmp_path / "driver.c"),
                    str(common / "board_link.c"), "-o", str(exe)], check=True, capture_output=True, text=True)
    good1 = setpoint_frame(1, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]).hex()
    good2 = setpoint_frame(2, [7.0, 8.0, 9.0], [0.5, 0.25, 0.125]).hex()
    bad = bytearray(setpoint_frame(3, [9.0, 9.0, 9.0], [9.0, 9.0, 9.0]))
    bad[12] ^= 0x01
    split = setpoint_frame(4, [-1.0, -2.0, -3.0], [1.0, 1.0, 1.0]).hex()
    out = subprocess.run([str(exe), good1, "-", "ffff" + bad.hex(), good1 + good2, split[:20], split[20:]],
                         capture_output=True, text=True, check=True).stdout.splitlines()
    assert out[0] == "crc 29b1"  # the C CRC is the host's CRC-16/CCITT-FALSE
    steps = [line.split() for line in out[1:]]
    vals = [tuple(float(x) for x in s[3:6] + s[7:10]) for s in steps]
    counters = [(int(s[11]), int(s[13])) for s in steps]
    reads = [int(s[15]) for s in steps]
    assert vals[0] == (1, 2, 3, 4, 5, 6) and counters[0] == (0, 0) and reads[0] == 0
    # no frame: waits until half the period (500 counts, 10 per read), then holds
    assert vals[1] == vals[0] and counters[1] == (0, 1) and reads[1] == 50
    # garbage and a frame with a bad CRC: ignored, counted, held
    assert vals[2] == vals[0] and counters[2] == (1, 2)
    # two frames queued: the newest wins
    assert vals[3] == (7, 8, 9, 0.5, 0.25, 0.125) and counters[3] == (1, 2)
    # a frame split over two steps: the first step holds, the second takes it
    assert vals[4] == vals[3] and counters[4] == (1, 3)
    assert vals[5] == (-1, -2, -3, 1, 1, 1) and counters[5] == (1, 3)


def test_work_folder_of_a_user_is_refused_and_kept(tmp_path, capsys):
    work = tmp_path / "mine"
    work.mkdir()
    (work / "notes.txt").write_bytes(b"keep me")
    assert main(["fil", "--target", "lpc2148", "--steps", "5", "--work", str(work)]) == 2
    err = capsys.readouterr().err
    assert "not a pygen output directory" in err and err.count("\n") == 1
    assert [p.name for p in work.iterdir()] == ["notes.txt"] and (work / "notes.txt").read_bytes() == b"keep me"


def test_work_folder_is_kept_and_reused(tmp_path, capsys):
    work = tmp_path / "w"
    assert main(["fil", "--target", "lpc2148", "--steps", "20", "--work", str(work)]) == 0
    (work / "user.txt").write_bytes(b"u")
    assert main(["fil", "--target", "lpc2148", "--steps", "20", "--work", str(work)]) == 0
    assert (work / "user.txt").read_bytes() == b"u" and (work / ".pygen-output.json").is_file()
    assert not [p for p in work.rglob("*") if not (p.is_file() or p.is_dir())]
