"""The board link's transmit ring (firmware/common/board_link.c) on the host: whole frames or
nothing, the bytes out in order, drops and the peak counted."""
from __future__ import annotations

import shutil
import subprocess

from pygen.toolchain import firmware as fw
from pygen.toolchain import mavlink as mv
from pygen.toolchain.targets import STRICT_WARNINGS

COMMON = fw.firmware_root() / "common"

_DRIVER_C = r"""
#include <stdio.h>
#include <stdint.h>
#include "board.h"
#include "link.h"
#include "port.h"

const uint32_t pygen_tick_period_counts = 1000u;
volatile uint32_t pygen_tick_count, pygen_served_tick, pygen_step_count, pygen_overrun_count;
volatile uint32_t pygen_fault_count, pygen_clock_fault;
volatile int32_t pygen_last_status;
uint32_t pygen_port_tick_elapsed(void) { return 0u; }
const uint32_t pygen_link_rx_waits = 0u;
void pygen_link_hw_init(uint32_t fault) { (void)fault; }
void pygen_link_hw_send(const uint8_t *p, uint32_t n) { (void)p; (void)n; }
void pygen_link_hw_flush(void) { }
uint32_t pygen_link_hw_receive(uint8_t *p, uint32_t cap) { (void)p; (void)cap; return 0u; }

int main(void)
{
    uint8_t frame[100], out[2048];
    uint32_t i, k, n, bad = 0u, taken = 0u;

    for (k = 0u; k < 11u; ++k) {  /* 10 frames of 100 B fit in 1023 usable bytes, the 11th not */
        for (i = 0u; i < 100u; ++i) frame[i] = (uint8_t)(k * 100u + i);
        printf("%u ", (unsigned)pygen_link_tx_put(frame, 100u));
    }
    printf("| dropped %u peak %u |", (unsigned)pygen_link_tx_dropped, (unsigned)pygen_link_tx_peak);
    while ((n = pygen_link_tx_take(out + taken, 7u)) != 0u) taken += n;  /* an interrupt's small bites */
    for (i = 0u; i < taken; ++i) bad += (out[i] != (uint8_t)i) ? 1u : 0u;  /* i < 1000: k*100+i mod 256 */
    printf(" taken %u out_of_order %u |", (unsigned)taken, (unsigned)bad);
    /* wrapped around: 1000 bytes in again across the end of the ring */
    for (k = 0u; k < 10u; ++k) printf(" %u", (unsigned)pygen_link_tx_put(frame, 100u));
    taken = 0u;
    while ((n = pygen_link_tx_take(out + taken, 16u)) != 0u) taken += n;
    printf(" | taken %u dropped %u\n", (unsigned)taken, (unsigned)pygen_link_tx_dropped);
    return 0;
}
"""


def test_transmit_ring_takes_whole_frames_and_gives_them_back_in_order(tmp_path):
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc is not None, "no host C compiler"
    (tmp_path / "ring.c").write_text(_DRIVER_C, encoding="utf-8")
    exe = tmp_path / "ring"
    subprocess.run([cc, *STRICT_WARNINGS, "-O1", f"-I{COMMON}", "-isystem", str(mv.mavlink_c_dir()),
                    str(tmp_path / "ring.c"), str(COMMON / "board_link.c"), "-o", str(exe), "-lm"],
                   check=True, capture_output=True, text=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.strip()
    assert out == ("1 1 1 1 1 1 1 1 1 1 0 | dropped 1 peak 1000 | taken 1000 out_of_order 0 |"
                   " 1 1 1 1 1 1 1 1 1 1 | taken 1000 dropped 1")
