/*
 * uart_cmsdk.c - board link transport on the ARM CMSDK APB UART0 of the
 * MPS2 AN385 FPGA image (0x40004000: DATA 0x00, STATE 0x04, CTRL 0x08,
 * BAUDDIV 0x10), for firmware-in-the-loop runs of the cortex-m3 objects
 * in QEMU's mps2-an385 only: that machine has no LPC1768 UART.  Receive is
 * polled; QEMU's model holds further bytes back while one is unread, so
 * none are lost.  BAUDDIV = 25 MHz / PYGEN_LINK_BAUD (27 at 921600).
 * Transmit stays polled here: the AN385's UART0 transmit interrupt is
 * IRQ 1, a slot the LPC1768 vector table (startup.c) gives its Timer0,
 * and QEMU writes each byte to the host at once, so the poll never waits.
 * The shipped LPC1768 driver (uart.c) sends from the transmit ring.
 */
#include <stdint.h>

#include "link.h"

#define REG32(addr) (*(volatile uint32_t *)(addr))

#define UART_DATA    REG32(0x40004000u)
#define UART_STATE   REG32(0x40004004u)
#define UART_CTRL    REG32(0x40004008u)
#define UART_BAUDDIV REG32(0x40004010u)

#define STATE_TX_FULL (1u << 0)
#define STATE_RX_FULL (1u << 1)
#define CTRL_TX_EN    (1u << 0)
#define CTRL_RX_EN    (1u << 1)

const uint32_t pygen_link_rx_waits = 1u;

void pygen_link_hw_init(uint32_t clock_fault)
{
    (void)clock_fault;
    UART_BAUDDIV = 25000000u / PYGEN_LINK_BAUD;
    UART_CTRL = CTRL_TX_EN | CTRL_RX_EN;
}

void pygen_link_hw_send(const uint8_t *p, uint32_t n)
{
    uint32_t i;

    for (i = 0u; i < n; ++i) {
        while ((UART_STATE & STATE_TX_FULL) != 0u) {
        }
        UART_DATA = p[i];
    }
}

void pygen_link_hw_flush(void)
{
}

uint32_t pygen_link_hw_receive(uint8_t *p, uint32_t cap)
{
    uint32_t n = 0u;

    while ((n < cap) && ((UART_STATE & STATE_RX_FULL) != 0u)) {
        p[n] = (uint8_t)(UART_DATA & 0xFFu);
        ++n;
    }
    return n;
}
