"""The MAVLink serial budget: the per-step stream's bytes against ``[mavlink] baud``.

The figure ``pygen build`` checks (:func:`pygen.toolchain.mavlink.link_budget`, from mavgen's
C headers) is compared with pymavlink's own message definitions and with the bytes the
LPC2148 image sends per step in a firmware-in-the-loop run over its UART, where its transmit
interrupt drains the transmit ring (host_sim/fil/lpc2148.py models THRE).
"""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from host_sim.fil.run import run_fil
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import config_from_dict
from pygen.core.errors import ConfigError
from pygen.toolchain.mavlink import STEP_MESSAGES, STREAM_BUDGET, link_budget

ROOT = Path(__file__).resolve().parent.parent
_MAV2_OVERHEAD = 10 + 2  # MAVLink 2 header with its start byte, checksum; unsigned


def _pymavlink_frame(message: str) -> int:
    return _MAV2_OVERHEAD + getattr(mavlink2, f"MAVLink_{message.lower()}_message").unpacker.size


def test_budget_figure_is_pymavlinks_longest_frames_summed():
    budget = link_budget(921600, 0.01)
    expected = sum(max(_pymavlink_frame(m) for m in slot) for slot in STEP_MESSAGES)
    assert budget.step_bytes == expected == 123
    assert budget.wire_s == pytest.approx(expected * 10 / 921600)
    assert budget.fraction == pytest.approx(expected * 10 / 921600 / 0.01)


@pytest.fixture(scope="module")
def uart_run(default_design, tmp_path_factory):
    assert shutil.which("arm-none-eabi-gcc"), "arm-none-eabi-gcc missing: run scripts/setup"
    design = default_design
    # 250 steps: two HEARTBEAT steps (every 100th) and every status-round item many times
    return run_fil("lpc2148", generate(spec_from_design(design)), design, tmp_path_factory.mktemp("fil"),
                   transport="mavlink", steps=250)


def test_bytes_the_firmware_sends_per_step_fit_the_budget_figure(uart_run):
    res = uart_run
    assert res.steps == 250 and res.differing_force_bits == 0 and res.host_bad_frames == 0
    sent = res.record.wire_bytes[1:]  # the first step also carries the boot HEARTBEAT
    budget = link_budget(921600, 0.01)
    assert sent.max() <= budget.step_bytes
    # on the wire MAVLink 2 drops trailing zero payload bytes (the names are 10-byte fields):
    # each step is one of these, packed by pymavlink with the names the board sends
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
    force = len(mav.debug_vect_encode(b"u", 1, 1.0, 1.0, 1.0).pack(mav))
    third = [len(mav.named_value_int_encode(1, name.encode(), 1).pack(mav))
             for name in ("st", "ovr", "bad", "mis", "lat", "now", "ref")]
    third.append(len(mav.heartbeat_encode(mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID,
                                          0, 0, mavlink2.MAV_STATE_ACTIVE).pack(mav)))
    att = len(mav.set_attitude_target_encode(1, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5).pack(mav))
    allowed = {force + t + att for t in third}
    assert set(sent.tolist()) <= allowed and max(allowed) <= budget.step_bytes
    assert np.count_nonzero(res.record.reported[1:] == "") == 2  # the HEARTBEAT steps


def test_transmit_interrupt_sends_most_of_the_stream(uart_run):
    res = uart_run
    total = int(res.record.wire_bytes.sum())
    # the thread puts at most one 16-byte FIFO per frame into an idle transmitter, 3 frames a step
    assert res.tx_interrupt_bytes >= total - 16 * 3 * (res.steps + 1)
    assert res.tx_interrupt_bytes > total / 3


def test_build_refuses_a_baud_too_slow_for_the_stream(cli, tmp_path):
    config = tmp_path / "slow.toml"
    config.write_text("[mavlink]\nbaud = 115200\n", encoding="utf-8")
    out = tmp_path / "build"
    result = cli("build", "--config", config, "--out", out)
    result.assert_one_line_error("build", "mavlink.baud: 123 B per step take 10.68 ms at 115200 baud 8N1, "
                                          "107 % of the 10 ms period (budget 50 %)")
    assert not out.exists()


@pytest.mark.parametrize("value", [0, 9599, 3_000_001, 115200.0, True, "921600"])
def test_bad_baud_is_refused(value):
    with pytest.raises(ConfigError, match="^mavlink.baud: (must be a whole number|expected an integer)"):
        config_from_dict({"mavlink": {"baud": value}})


def test_offboard_doc_quotes_the_budget():
    doc = (ROOT / "docs" / "offboard.md").read_text(encoding="utf-8")
    frames = [max(_pymavlink_frame(m) for m in slot) for slot in STEP_MESSAGES]
    assert f"they are {frames[0]}, {frames[1]} and {frames[2]} bytes: **{sum(frames)} bytes per step**" in doc
    assert f"more than **{100 * STREAM_BUDGET:.0f} %**" in doc
    for baud in (115200, 460800, 921600):
        b = link_budget(baud, 0.01)
        verdict = "refused" if b.fraction > STREAM_BUDGET else "built"
        row = f"| {baud} | {b.wire_s * 1e3:.2f} ms | {100 * b.fraction:.0f} % | {verdict} |"
        assert row in doc, row
    lowest = re.search(r"the lowest rate at 10 ms is ([\d,]+) baud", doc)
    assert lowest and int(lowest.group(1).replace(",", "")) == round(sum(frames) * 10 / (STREAM_BUDGET * 0.01))
    assert f"a {_pymavlink_frame('STATUSTEXT')}-byte\n`STATUSTEXT`" in doc
    assert f"a {_pymavlink_frame('COMMAND_ACK')}-byte `COMMAND_ACK`" in doc
