/*
 * uart.c - ST STM32F407VG USART1 transport of the board link (link.h):
 * PA9 TX, PA10 RX (AF7), PYGEN_LINK_BAUD 8N1 ([mavlink] baud), receive
 * interrupt into the link's receive ring, transmit interrupt (TXE) from its
 * transmit ring: pygen_link_hw_send only queues.  Addresses from RM0090: RCC AHB1ENR
 * 0x40023830, APB2ENR 0x40023844, GPIOA 0x40020000 (MODER 0x00, AFRH
 * 0x24), USART1 0x40011000 (SR 0x00, DR 0x04, BRR 0x08, CR1 0x0C), USART1
 * is IRQ 37 (NVIC ISER1 bit 5).
 *
 * USART1 runs from PCLK2: 84 MHz, or the 16 MHz HSI after a clock fault;
 * BRR = PCLK / baud rounded (oversampling by 16).  At 921600 baud: BRR 91
 * (923076 baud, +0.16 %), after a clock fault BRR 17 (941176, +2.1 %).
 *
 * Transmit: the thread queues a frame, then, with TXEIE clear so the
 * interrupt does not take from the ring at the same time, moves bytes into
 * DR while TXE says there is room (on the part: the data register and the
 * idle shift register, two bytes; it never waits) and sets TXEIE; each TXE
 * interrupt then moves one byte and clears TXEIE when the ring is empty.
 * QEMU's USART model (Debian 12's QEMU 7.2) never raises the TXE interrupt
 * and keeps TXE set, so there the thread's fill sends the whole frame; the
 * interrupt path runs on the part only (docs/offboard.md).
 */
#include <stdint.h>

#include "board.h"
#include "link.h"
#include "port.h"

#define REG32(addr) (*(volatile uint32_t *)(addr))

#define RCC_AHB1ENR REG32(0x40023830u)
#define RCC_APB2ENR REG32(0x40023844u)
#define GPIOA_MODER REG32(0x40020000u)
#define GPIOA_AFRH  REG32(0x40020024u)
#define USART1_SR   REG32(0x40011000u)
#define USART1_DR   REG32(0x40011004u)
#define USART1_BRR  REG32(0x40011008u)
#define USART1_CR1  REG32(0x4001100Cu)
#define NVIC_ISER1  REG32(0xE000E104u)

#define RCC_AHB1ENR_GPIOAEN  (1u << 0)
#define RCC_APB2ENR_USART1EN (1u << 4)
#define USART_SR_ORE  (1u << 3)
#define USART_SR_RXNE (1u << 5)
#define USART_SR_TXE  (1u << 7)
#define USART_CR1_RE     (1u << 2)
#define USART_CR1_TE     (1u << 3)
#define USART_CR1_RXNEIE (1u << 5)
#define USART_CR1_TXEIE  (1u << 7)
#define USART_CR1_UE     (1u << 13)
#define USART1_IRQ_BIT (1u << (37u - 32u))

#define PCLK2_HZ 84000000u
#define HSI_HZ   16000000u

/* Wait up to half a tick period for a late setpoint frame. */
const uint32_t pygen_link_rx_waits = 1u;

void USART1_IRQHandler(void);

void pygen_link_hw_init(uint32_t clock_fault)
{
    uint32_t pclk = (clock_fault != 0u) ? HSI_HZ : PCLK2_HZ;

    RCC_AHB1ENR |= RCC_AHB1ENR_GPIOAEN;
    RCC_APB2ENR |= RCC_APB2ENR_USART1EN;
    /* PA9, PA10: alternate function (MODER 10), AF7 */
    GPIOA_MODER = (GPIOA_MODER & ~(0xFu << 18)) | (0xAu << 18);
    GPIOA_AFRH = (GPIOA_AFRH & ~(0xFFu << 4)) | (0x77u << 4);
    /* oversampling by 16: BRR = PCLK / baud, rounded */
    USART1_BRR = (pclk + PYGEN_LINK_BAUD / 2u) / PYGEN_LINK_BAUD;
    USART1_CR1 = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    NVIC_ISER1 = USART1_IRQ_BIT;
}

void pygen_link_hw_send(const uint8_t *p, uint32_t n)
{
    uint8_t byte;

    if (pygen_link_tx_put(p, n) != 0u) {
        USART1_CR1 &= ~USART_CR1_TXEIE; /* the interrupt leaves the ring alone */
        while (((USART1_SR & USART_SR_TXE) != 0u) && (pygen_link_tx_take(&byte, 1u) != 0u)) {
            USART1_DR = byte;
        }
        USART1_CR1 |= USART_CR1_TXEIE;
    }
}

void pygen_link_hw_flush(void)
{
    uint8_t byte;

    USART1_CR1 &= ~USART_CR1_TXEIE;
    while (pygen_link_tx_take(&byte, 1u) != 0u) {
        while ((USART1_SR & USART_SR_TXE) == 0u) {
        }
        USART1_DR = byte;
    }
}

uint32_t pygen_link_hw_receive(uint8_t *p, uint32_t cap)
{
    return pygen_link_ring_take(p, cap);
}

/* Reading SR then DR clears RXNE and an overrun (ORE); a byte lost to an
 * overrun shows up as a bad frame.  Writing DR clears TXE. */
void USART1_IRQHandler(void)
{
    uint32_t sr = USART1_SR;

    if ((sr & (USART_SR_RXNE | USART_SR_ORE)) != 0u) {
        uint8_t byte = (uint8_t)(USART1_DR & 0xFFu);
        if ((sr & USART_SR_RXNE) != 0u) {
            pygen_link_ring_put(byte);
        }
    }
    if (((sr & USART_SR_TXE) != 0u) && ((USART1_CR1 & USART_CR1_TXEIE) != 0u)) {
        uint8_t out;
        if (pygen_link_tx_take(&out, 1u) != 0u) {
            USART1_DR = out;
        } else {
            USART1_CR1 &= ~USART_CR1_TXEIE; /* ring empty: the next send re-enables */
        }
    }
}
