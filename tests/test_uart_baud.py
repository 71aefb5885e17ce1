"""The UART bit rate for ``[mavlink] baud``: pygen's mirror of the drivers' divisor search
(pygen.toolchain.uart) against the firmware's own C (``lpc_uart_divisor`` in
firmware/common/lpc_uart.h, compiled for the host), and the refusal of a rate a part
cannot make."""
from __future__ import annotations

import dataclasses
import shutil
import subprocess
from pathlib import Path

import pytest

from pygen.toolchain.targets import load_target
from pygen.toolchain.uart import uart_baud

ROOT = Path(__file__).resolve().parent.parent

_HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <stdint.h>
#define LPC_UART_BASE 0u /* never dereferenced: only the divisor search runs */
#include "lpc_uart.h"
uint32_t pygen_link_tx_put(const uint8_t *p, uint32_t n) { (void)p; (void)n; return 0u; }
uint32_t pygen_link_tx_take(uint8_t *p, uint32_t cap) { (void)p; (void)cap; return 0u; }
void pygen_link_ring_put(uint8_t b) { (void)b; }
uint32_t pygen_link_ring_take(uint8_t *p, uint32_t cap) { (void)p; (void)cap; return 0u; }
int main(int argc, char **argv)
{
    int i;
    for (i = 1; i + 1 < argc; i += 2) {
        uint32_t pclk = (uint32_t)strtoul(argv[i], NULL, 10);
        uint32_t baud = (uint32_t)strtoul(argv[i + 1], NULL, 10);
        uint32_t fdr;
        uint32_t dl = lpc_uart_divisor(pclk, baud, &fdr);
        uint32_t mul = fdr >> 4, add = fdr & 15u;
        printf("%u\n", (unsigned)((pclk * mul) / (16u * dl * (mul + add))));
    }
    return 0;
}
"""

_RATES = (9600, 57600, 115200, 230400, 460800, 500000, 921600, 1000000, 1500000, 2000000, 3000000)


def test_nxp_divisor_mirror_matches_the_firmwares_search(tmp_path):
    gcc = shutil.which("gcc")
    assert gcc, "gcc missing: run scripts/setup"
    (tmp_path / "h.c").write_text(_HARNESS, encoding="utf-8")
    exe = tmp_path / "h"
    subprocess.run([gcc, "-std=c99", "-Wall", "-Wextra", "-Wno-unused-function", "-Werror",
                    "-I", str(ROOT / "firmware" / "common"), str(tmp_path / "h.c"), "-o", str(exe)], check=True)
    # the planned clocks and the clock-fault ones (LPC2148 12 MHz crystal, LPC1768 4 MHz IRC)
    cases = [(pclk, baud) for pclk in (60_000_000, 100_000_000, 12_000_000, 4_000_000) for baud in _RATES]
    out = subprocess.run([str(exe), *(str(v) for case in cases for v in case)], check=True,
                         capture_output=True, text=True).stdout.split()
    for (pclk, baud), c_rate in zip(cases, out, strict=True):
        board = load_target("lpc2148" if pclk in (60_000_000, 12_000_000) else "cortex-m3")
        mirror = uart_baud(dataclasses.replace(board, uart_clock_hz=pclk), baud)
        assert mirror == int(c_rate), (pclk, baud)


def test_default_rate_is_within_a_fraction_of_a_percent_on_every_target():
    # closed forms: LPC DL 3 (60 MHz) / 5 (100 MHz) with MULVAL 14, DIVADDVAL 5; STM32 BRR 91
    assert uart_baud(load_target("lpc2148"), 921600) == 60_000_000 * 14 // (16 * 3 * 19)
    assert uart_baud(load_target("cortex-m3"), 921600) == 100_000_000 * 14 // (16 * 5 * 19)
    assert uart_baud(load_target("cortex-m4f"), 921600) == 84_000_000 // 91


@pytest.mark.parametrize("target, text", [
    ("lpc2148", "mavlink.baud: 3000000 baud on lpc2148 (nxp-16550 from 60 MHz): nearest 3750000 baud (+25.0 %)"),
    ("cortex-m3", "mavlink.baud: 3000000 baud on cortex-m3 (nxp-16550 from 100 MHz): nearest 3125000 baud (+4.2 %)"),
])
def test_build_refuses_a_rate_the_uart_cannot_make(cli, tmp_path, target, text):
    config = tmp_path / "fast.toml"
    config.write_text("[mavlink]\nbaud = 3000000\n", encoding="utf-8")
    out = tmp_path / "build"
    cli("build", "--config", config, "--target", target, "--out", out).assert_one_line_error("build", text)
    assert not out.exists()
