/*
 * link_semihost.c - semihosting transport of the board link (link.h), for
 * firmware-in-the-loop runs in an emulator only (pygen fil --transport
 * semihosting): it replaces the target's uart.c and nothing else.  A
 * semihosting call stops the emulated CPU until the host has answered,
 * so emulated time does not run while the host computes, and a run is
 * deterministic.
 *
 * The firmware opens "fil_rx" (read) and "fil_tx" (write) in the
 * emulator's working directory.  Frames go out unchanged; each
 * pygen_link_hw_receive() call reads one chunk from the host: a length
 * byte (0..255) and that many bytes (a frame, a damaged frame, or nothing
 * for a dropped frame).  There is no receive window
 * (pygen_link_rx_waits = 0): the chunk is the host's whole answer for the
 * step.
 *
 * Calls: Cortex-M "bkpt 0xab", ARM state "svc 0x123456" (ARM semihosting).
 */
#include <stdint.h>

#include "link.h"

#define SYS_OPEN  0x01u
#define SYS_WRITE 0x05u
#define SYS_READ  0x06u
#define MODE_RB   1u
#define MODE_WB   5u

const uint32_t pygen_link_rx_waits = 0u;

static uint32_t link_rx_handle;
static uint32_t link_tx_handle;

static uint32_t semihost(uint32_t op, const uint32_t *args)
{
    register uint32_t r0 __asm__("r0") = op;
    register const uint32_t *r1 __asm__("r1") = args;

#if defined(__thumb__)
    __asm__ __volatile__("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
#else
    __asm__ __volatile__("svc 0x123456" : "+r"(r0) : "r"(r1) : "memory");
#endif
    return r0;
}

static uint32_t open_file(const char *name, uint32_t length, uint32_t mode)
{
    uint32_t args[3];

    args[0] = (uint32_t)(uintptr_t)name;
    args[1] = mode;
    args[2] = length;
    return semihost(SYS_OPEN, args);
}

/* Read exactly n bytes (SYS_READ returns the count NOT read). */
static void read_all(uint8_t *p, uint32_t n)
{
    uint32_t args[3];
    uint32_t left = n;

    while (left != 0u) {
        args[0] = link_rx_handle;
        args[1] = (uint32_t)(uintptr_t)(p + (n - left));
        args[2] = left;
        left = semihost(SYS_READ, args);
    }
}

void pygen_link_hw_init(uint32_t clock_fault)
{
    (void)clock_fault;
    link_rx_handle = open_file("fil_rx", 6u, MODE_RB);
    link_tx_handle = open_file("fil_tx", 6u, MODE_WB);
}

void pygen_link_hw_send(const uint8_t *p, uint32_t n)
{
    uint32_t args[3];

    args[0] = link_tx_handle;
    args[1] = (uint32_t)(uintptr_t)p;
    args[2] = n;
    (void)semihost(SYS_WRITE, args);
}

/* Writes are synchronous: nothing is ever queued. */
void pygen_link_hw_flush(void)
{
}

uint32_t pygen_link_hw_receive(uint8_t *p, uint32_t cap)
{
    uint8_t n = 0u;

    read_all(&n, 1u);
    if ((uint32_t)n >= cap) {
        return 0u; /* protocol violation by the host: nothing taken */
    }
    read_all(p, n);
    return n;
}
