/*
 * uart.c - NXP LPC1768 UART0 transport of the board link (link.h):
 * P0.2 TXD0, P0.3 RXD0, PYGEN_LINK_BAUD 8N1 ([mavlink] baud), receive and
 * transmit interrupts (common/lpc_uart.h).  Addresses from UM10360: PCONP
 * 0x400FC0C4, PCLKSEL0 0x400FC1A8, PINSEL0 0x4002C000, UART0 0x4000C000
 * (RBR/THR/DLL 0x00, DLM/IER 0x04, IIR/FCR 0x08, LCR 0x0C, LSR 0x14, FDR
 * 0x28); UART0 is IRQ 5 (NVIC ISER0 bit 5).
 *
 * PCLK_UART0 = CCLK (PCLKSEL0 = 01) = 100 MHz; at 921600 baud DL 5, FDR
 * 5/14 (921052 baud, -0.06 %).  After a clock fault the 4 MHz IRC is too
 * slow for it (DL 1: 250000 baud); the board still runs its loop.
 *
 * No emulator here models this UART (QEMU's mps2-an385 has a CMSDK UART;
 * FIL runs use uart_cmsdk.c): its transmit path is lpc_uart.h, the code
 * the LPC2148 image runs in the FIL's UART0 model.
 */
#include <stdint.h>

#include "board.h"
#include "link.h"
#include "port.h"

#define LPC_UART_BASE 0x4000C000u
#include "lpc_uart.h"

#define REG32(addr) (*(volatile uint32_t *)(addr))

#define PCONP      REG32(0x400FC0C4u)
#define PCLKSEL0   REG32(0x400FC1A8u)
#define PINSEL0    REG32(0x4002C000u)
#define NVIC_ISER0 REG32(0xE000E100u)

#define PCONP_PCUART0 (1u << 3)
#define UART0_IRQ_BIT (1u << 5)

#define CCLK_HZ 100000000u
#define IRC_HZ  4000000u

/* Wait up to half a tick period for a late setpoint frame. */
const uint32_t pygen_link_rx_waits = 1u;

void UART0_IRQHandler(void);

void pygen_link_hw_init(uint32_t clock_fault)
{
    PCONP |= PCONP_PCUART0;
    PCLKSEL0 = (PCLKSEL0 & ~(3u << 6)) | (1u << 6);
    PINSEL0 = (PINSEL0 & ~(0xFu << 4)) | (0x5u << 4);
    lpc_uart_setup((clock_fault != 0u) ? IRC_HZ : CCLK_HZ);
    NVIC_ISER0 = UART0_IRQ_BIT;
}

void UART0_IRQHandler(void)
{
    lpc_uart_isr();
}
