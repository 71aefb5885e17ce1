"""Firmware in the loop: the firmware images boot in emulators and fly the paper
scenario against the host nonlinear plant (host_sim.fil, pygen fil).

qemu-system-arm, unicorn and arm-none-eabi-gcc are installed by scripts/setup; a
missing tool fails these tests.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from host_sim.fil.images import SlowStep
from host_sim.fil.protocol import BAD_FRAMES, FrameParser
from host_sim.fil.run import run_fil
from pygen.cli.main import main
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design

REPO = Path(__file__).resolve().parents[1]
TARGETS = ("lpc2148", "cortex-m3", "cortex-m4f")


@pytest.fixture(scope="module")
def paper(default_design):
    assert shutil.which("qemu-system-arm"), "qemu-system-arm missing: run scripts/setup"
    assert shutil.which("arm-none-eabi-gcc"), "arm-none-eabi-gcc missing: run scripts/setup"
    return default_design, generate(spec_from_design(default_design))


# ---- protocol ------------------------------------------------------------------------

def test_parser_assembles_steps_from_pymavlink_frames():
    board = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
    rows = {120: 12}
    data = board.heartbeat_encode(18, 8, 0, 0, 4).pack(board)
    data += board.debug_vect_encode(b"u", 120_000, 1.5, -2.0, -26.5).pack(board)
    data += board.named_value_int_encode(130, b"st", 3 | (1 << 8) | (2 << 16)).pack(board)
    step = board.set_attitude_target_encode(130, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.5).pack(board)
    p = FrameParser(10_000, rows)
    frames = p.feed(data + step[:9])
    assert [type(f).__name__ for f in frames] == ["BootFrame"]
    (f,) = p.feed(step[9:] + b"\x00\x13")  # trailing garbage is counted, never a frame
    assert (f.tick, f.in_seq, f.status, f.held, f.clock_fault, f.reported) == (13, 12, 3, True, 2, "st")
    assert f.force.tolist() == [1.5, -2.0, -26.5] and f.thrust == 0.5
    assert p.bad >= 1


# ---- the 6000-step paper run on every target, again on each emulator -----------------------

# The second run checks that a run is repeatable (the same trace digest): the host side is one
# code path for every target, so what can differ is the emulator: unicorn (lpc2148, whose row
# docs/fil.md quotes) and QEMU with -icount (cortex-m4f; cortex-m3 runs in the same QEMU).
REPEATED = ("lpc2148", "cortex-m4f")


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
    for target in REPEATED:
        again = run_fil(target, code, design, tmp_path / "b", steps=6000)
        assert again.digest == first[target]["trace_sha256"], f"{target}: second run differs"
        if target == "lpc2148":  # deterministic in instructions: docs/fil.md quotes its row
            lat = " / ".join(str(n) for n in again.latency_instructions)
            row = f"| lpc2148 | 6000 | 0 | {again.boot_instructions} insns ("
            doc = (REPO / "docs" / "fil.md").read_text()
            assert row in doc and f"| {lat} | 0 | 0 / 0 | 0 |" in doc, (row, lat)


# ---- overruns: a deliberately slow step ---------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("target", ["lpc2148", "cortex-m4f"])
def test_slow_step_overruns_are_counted_and_seen_by_the_plant(paper, tmp_path, target):
    design, code = paper
    res = run_fil(target, code, design, tmp_path, steps=1012, slow=SlowStep(every=100, ticks=2))
    rec = res.record
    assert res.differing_force_bits == 0 and res.status_mismatches == 0
    # steps 100, 200, ..., 1000 each wait for 2 more ticks: 2 overruns apiece (the board's
    # "ovr" item, one of six in its status round, came after step 1000)
    assert res.overruns == 20
    gaps = np.diff(rec.tick)
    slow_rows = np.flatnonzero(gaps != 1)
    assert list(gaps[slow_rows]) == [2] * 10
    assert list(slow_rows + 1) == list(range(100, 1001, 100))  # frame index k is step k + 1
    # the plant held the slow steps' forces over the skipped tick (one tick jumped per slow step)
    assert res.late_ticks >= 10
    assert list(np.diff(rec.row)[slow_rows]) == [2] * 10


# ---- link faults: every bad-frame class and a dropped frame -----------------------------

@pytest.mark.slow
@pytest.mark.parametrize("target, transport", [("lpc2148", "semihosting"), ("cortex-m4f", "semihosting"),
                                               ("cortex-m3", "semihosting")])
def test_bad_and_dropped_frames_are_counted_and_ignored(paper, tmp_path, target, transport):
    design, code = paper
    faults = {30 + 15 * i: kind for i, kind in enumerate(BAD_FRAMES)}
    faults[120] = "drop"
    res = run_fil(target, code, design, tmp_path, transport=transport, steps=200, faults=faults)
    rec = res.record
    # each bad frame is counted; each faulted row's step found no valid velocity
    assert (res.bad_frames, res.missing_frames) == (len(BAD_FRAMES), len(BAD_FRAMES) + 1)
    held = np.flatnonzero(rec.flags & 1)
    assert list(rec.row[held]) == sorted(faults)
    assert list(rec.in_seq[held]) == [r - 1 for r in sorted(faults)]  # the last good velocity was held
    ok = np.setdiff1d(np.arange(len(rec.row)), held)
    assert np.array_equal(rec.in_seq[ok], rec.row[ok])
    # the controller only ever saw the velocities it reports: bit-identical replay
    assert res.differing_force_bits == 0 and res.status_mismatches == 0
    assert res.steps == 200 and res.host_bad_frames == 0


def test_lpc2148_mavlink_uart_counts_a_corrupted_frame(paper, tmp_path):
    design, code = paper
    res = run_fil("lpc2148", code, design, tmp_path, transport="mavlink", steps=60, faults={30: "corrupt"})
    assert (res.bad_frames, res.missing_frames, res.differing_force_bits) == (1, 1, 0)


# ---- clock fallback and the UART smoke run ------------------------------------------

def test_lpc2148_runs_on_without_pll_lock(paper, tmp_path):
    design, code = paper
    res = run_fil("lpc2148", code, design, tmp_path, steps=50, pll_locks=False)
    assert res.clock_fault == 2  # PYGEN_CLOCK_FAULT_PLL: running from the 12 MHz crystal
    assert res.steps == 50 and res.differing_force_bits == 0
    assert res.boot_instructions > 200000  # the bounded wait did time out


@pytest.mark.slow
@pytest.mark.parametrize("target, steps", [("cortex-m4f", 200), ("cortex-m3", 60)])
def test_mavlink_uart_transport_data_are_bit_identical(paper, tmp_path, target, steps):
    design, code = paper
    res = run_fil(target, code, design, tmp_path, transport="mavlink", steps=steps)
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


# ---- work folder ---------------------------------------------------------------------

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
    capsys.readouterr()
    assert main(["fil", "--target", "lpc2148", "--steps", "20", "--work", str(work)]) == 0
    # each stage on stderr as it starts (a run of minutes is never silent), the table on stdout
    stages = [line.rsplit(" (", 1)[0] for line in capsys.readouterr().err.splitlines() if "still running" not in line]
    assert stages == ["pygen fil: designing",
                      "pygen fil: lpc2148: building the image, booting it and flying 20 steps over semihosting"]
    (work / "user.txt").write_bytes(b"u")
    assert main(["fil", "--target", "lpc2148", "--steps", "20", "--work", str(work)]) == 0
    assert (work / "user.txt").read_bytes() == b"u" and (work / ".pygen-output.json").is_file()
    assert not [p for p in work.rglob("*") if not (p.is_file() or p.is_dir())]
