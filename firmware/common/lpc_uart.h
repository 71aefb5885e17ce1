/*
 * lpc_uart.h - the NXP 16550-style UART of the LPC2148 and the LPC1768
 * (UM10139 ch. 10, UM10360 ch. 14: same registers, other addresses) as the
 * board link's transport (link.h): bit rate from the fractional divider,
 * receive interrupt into the link's receive ring, transmit interrupt (THRE)
 * from its transmit ring, so pygen_link_hw_send only queues.
 *
 * Included once by a target's uart.c after it defines LPC_UART_BASE; the
 * target powers the UART, routes its pins, routes its interrupt to a
 * handler that calls lpc_uart_isr() and calls lpc_uart_setup().
 *
 * Transmit: the thread queues a frame; if the transmitter is idle it fills
 * the 16-byte FIFO itself (the THRE interrupt fires only when the FIFO
 * empties, UM10139 10.4.5), with THRE interrupts masked in IER so the
 * interrupt cannot refill at the same time; each THRE interrupt refills up
 * to 16 bytes and, finding the ring empty, marks the transmitter idle.
 */
#ifndef PYGEN_LPC_UART_H
#define PYGEN_LPC_UART_H

#include <stdint.h>

#include "link.h"

#define LPC_UART_REG(off) (*(volatile uint32_t *)(LPC_UART_BASE + (off)))
#define LPC_RBR LPC_UART_REG(0x00u)
#define LPC_THR LPC_UART_REG(0x00u)
#define LPC_DLL LPC_UART_REG(0x00u)
#define LPC_DLM LPC_UART_REG(0x04u)
#define LPC_IER LPC_UART_REG(0x04u)
#define LPC_IIR LPC_UART_REG(0x08u)
#define LPC_FCR LPC_UART_REG(0x08u)
#define LPC_LCR LPC_UART_REG(0x0Cu)
#define LPC_LSR LPC_UART_REG(0x14u)
#define LPC_FDR LPC_UART_REG(0x28u)

#define LPC_LCR_8N1  0x03u
#define LPC_LCR_DLAB 0x80u
#define LPC_LSR_RDR  (1u << 0)
#define LPC_LSR_THRE (1u << 5)
#define LPC_IER_RBR  (1u << 0)
#define LPC_IER_THRE (1u << 1)
#define LPC_FCR_ENABLE_RESET 0x07u /* FIFOs on and cleared, RX trigger 1 byte */
#define LPC_TX_FIFO 16u
#define LPC_IIR_THRE 1u /* IIR[3:1] */
#define LPC_IIR_RLS  3u

static volatile uint32_t lpc_tx_running; /* the THRE interrupt will refill */

/* Divisor latch and FDR (MULVAL << 4 | DIVADDVAL) nearest to baud:
 * baud = pclk / (16 * DL * (1 + DIVADDVAL / MULVAL)); DL >= 3 when
 * DIVADDVAL > 0 (UM10360 14.4.12).  32-bit arithmetic for pclk up to
 * 100 MHz and baud up to 3 Mbaud. */
static uint32_t lpc_uart_divisor(uint32_t pclk, uint32_t baud, uint32_t *fdr)
{
    uint32_t best_dl = 1u;
    uint32_t best_err = 0xFFFFFFFFu;
    uint32_t mul;
    uint32_t add;

    *fdr = 0x10u;
    for (mul = 1u; mul <= 15u; ++mul) {
        for (add = 0u; add < mul; ++add) {
            uint32_t den = 16u * baud * (mul + add);
            uint32_t dl = ((pclk * mul) + (den / 2u)) / den;
            uint32_t rate;
            uint32_t err;
            if ((dl == 0u) || (dl > 0xFFFFu) || ((add != 0u) && (dl < 3u))) {
                continue;
            }
            rate = (pclk * mul) / (16u * dl * (mul + add));
            err = (rate > baud) ? (rate - baud) : (baud - rate);
            if (err < best_err) {
                best_err = err;
                best_dl = dl;
                *fdr = (mul << 4) | add;
            }
        }
    }
    return best_dl;
}

static void lpc_uart_setup(uint32_t pclk)
{
    uint32_t fdr;
    uint32_t dl = lpc_uart_divisor(pclk, PYGEN_LINK_BAUD, &fdr);

    LPC_LCR = LPC_LCR_8N1 | LPC_LCR_DLAB;
    LPC_DLL = dl & 0xFFu;
    LPC_DLM = (dl >> 8) & 0xFFu;
    LPC_LCR = LPC_LCR_8N1;
    LPC_FDR = fdr;
    LPC_FCR = LPC_FCR_ENABLE_RESET;
    lpc_tx_running = 0u;
    LPC_IER = LPC_IER_RBR | LPC_IER_THRE;
}

/* Up to a FIFO's worth from the ring; an empty ring leaves it idle. */
static void lpc_uart_fill(void)
{
    uint8_t chunk[LPC_TX_FIFO];
    uint32_t n = pygen_link_tx_take(chunk, LPC_TX_FIFO);
    uint32_t i;

    for (i = 0u; i < n; ++i) {
        LPC_THR = chunk[i];
    }
    lpc_tx_running = (n != 0u) ? 1u : 0u;
}

void pygen_link_hw_send(const uint8_t *p, uint32_t n)
{
    if (pygen_link_tx_put(p, n) != 0u) {
        LPC_IER = LPC_IER_RBR; /* no THRE interrupt while the thread fills */
        if (lpc_tx_running == 0u) {
            lpc_uart_fill();
        }
        LPC_IER = LPC_IER_RBR | LPC_IER_THRE;
    }
}

void pygen_link_hw_flush(void)
{
    uint8_t byte;

    LPC_IER = LPC_IER_RBR;
    while (pygen_link_tx_take(&byte, 1u) != 0u) {
        while ((LPC_LSR & LPC_LSR_THRE) == 0u) {
        }
        LPC_THR = byte;
    }
    lpc_tx_running = 0u;
}

/* The receive interrupt and this reader share the ring without masking:
 * one writer, one reader. */
uint32_t pygen_link_hw_receive(uint8_t *p, uint32_t cap)
{
    return pygen_link_ring_take(p, cap);
}

/* Every pending source, highest first, until IIR reports none; reading
 * IIR clears a THRE interrupt, reading LSR a line status one. */
static void lpc_uart_isr(void)
{
    uint32_t iir;

    for (iir = LPC_IIR; (iir & 1u) == 0u; iir = LPC_IIR) {
        uint32_t id = (iir >> 1) & 7u;
        if (id == LPC_IIR_THRE) {
            lpc_uart_fill();
        } else if (id == LPC_IIR_RLS) {
            (void)LPC_LSR;
        } else {
            while ((LPC_LSR & LPC_LSR_RDR) != 0u) {
                pygen_link_ring_put((uint8_t)(LPC_RBR & 0xFFu));
            }
        }
    }
}

#endif /* PYGEN_LPC_UART_H */
