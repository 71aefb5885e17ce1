/*
 * uart.c - NXP LPC2148 UART0 transport of the board link (link.h):
 * P0.0 TXD0, P0.1 RXD0, PYGEN_LINK_BAUD 8N1 ([mavlink] baud), receive and
 * transmit interrupts (VIC slot 1, channel 6; common/lpc_uart.h).
 * Addresses from UM10139: PCONP 0xE01FC0C4, PINSEL0 0xE002C000, UART0
 * 0xE000C000 (RBR/THR/DLL 0x00, DLM/IER 0x04, IIR/FCR 0x08, LCR 0x0C, LSR
 * 0x14, FDR 0x28), VIC 0xFFFFF000 (IntEnable 0x010, VectAddr 0x030,
 * VectAddr1 0x104, VectCntl1 0x204).
 *
 * PCLK = CCLK = 60 MHz; at 921600 baud DL 3, FDR 5/14 (921052 baud,
 * -0.06 %).  After a clock fault the 12 MHz crystal gives DL 1 (750000
 * baud, -19 %: no host will read it; the board still runs its loop).
 */
#include <stdint.h>

#include "board.h"
#include "link.h"
#include "port.h"

#define LPC_UART_BASE 0xE000C000u
#include "lpc_uart.h"

#define REG32(addr) (*(volatile uint32_t *)(addr))

#define PCONP   REG32(0xE01FC0C4u)
#define PINSEL0 REG32(0xE002C000u)

#define VICIntEnable REG32(0xFFFFF010u)
#define VICVectAddr  REG32(0xFFFFF030u)
#define VICVectAddr1 REG32(0xFFFFF104u)
#define VICVectCntl1 REG32(0xFFFFF204u)

#define PCONP_PCUART0 (1u << 3)
#define VIC_CH_UART0    6u
#define VIC_CNTL_ENABLE (1u << 5)

#define CCLK_HZ    60000000u
#define CRYSTAL_HZ 12000000u

/* Wait up to half a tick period for a late setpoint frame. */
const uint32_t pygen_link_rx_waits = 1u;

void UART0_IRQHandler(void) __attribute__((interrupt("IRQ")));

void pygen_link_hw_init(uint32_t clock_fault)
{
    PCONP |= PCONP_PCUART0;
    PINSEL0 = (PINSEL0 & ~0xFu) | 0x5u;
    lpc_uart_setup((clock_fault != 0u) ? CRYSTAL_HZ : CCLK_HZ);
    VICVectAddr1 = (uint32_t)(uintptr_t)UART0_IRQHandler;
    VICVectCntl1 = VIC_CNTL_ENABLE | VIC_CH_UART0;
    VICIntEnable = 1u << VIC_CH_UART0;
}

void UART0_IRQHandler(void)
{
    lpc_uart_isr();
    VICVectAddr = 0u;
}
