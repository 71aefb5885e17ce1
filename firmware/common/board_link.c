/*
 * board_link.c - the default board layer: the board hooks of board.h
 * spoken over a framed binary link (link.h) to a companion computer or a
 * test.  Every hook here is weak: a board source that defines a hook as an
 * ordinary function replaces it (board.h).
 *
 *   board_init           transport up, then one BOOT frame
 *   board_read_velocity  takes the newest valid SETPOINT frame received
 *                        since the last step; if there is none it waits
 *                        (UART transports) until half a tick period after
 *                        the tick, then holds the last values and counts
 *                        pygen_link_missing_frames
 *   board_read_reference the reference of the same frame
 *   board_write_force    one FORCE frame: force, status, tick numbers,
 *                        latency, counters
 *   board_read_yaw       0 (no attitude sensor on the link)
 *   board_write_attitude keeps the set-point in pygen_link_attitude
 * Frames with a bad checksum, length or type are ignored and counted in
 * pygen_link_bad_frames; they never reach the controller.
 *
 * Optional test build (firmware in the loop only, never in pygen build):
 *   -DPYGEN_LINK_SLOW_EVERY=N -DPYGEN_LINK_SLOW_TICKS=K makes every N-th
 *   step wait in board_write_force until K more ticks have arrived, i.e.
 *   K deliberate overruns per slow step.
 */
#include <stdint.h>

#include "board.h"
#include "link.h"
#include "port.h"

#define PYGEN_LINK_RING 128u /* power of two */

volatile uint32_t pygen_link_bad_frames;
volatile uint32_t pygen_link_missing_frames;

static float link_v[3];
static float link_r[3];
static uint32_t link_in_seq;   /* seq of the setpoint in use */
static uint32_t link_out_seq;  /* seq of the next force frame */
static uint32_t link_held;     /* this step found no new setpoint */

static uint8_t link_rx[PYGEN_LINK_MAX_FRAME]; /* frame being parsed */
static uint32_t link_rx_len;

static volatile uint8_t link_ring[PYGEN_LINK_RING];
static volatile uint32_t link_ring_head; /* written by the interrupt */
static volatile uint32_t link_ring_tail; /* written by the thread */

typedef union {
    uint32_t w;
    float f;
} link_word_t;

uint16_t pygen_link_crc16(const uint8_t *p, uint32_t n)
{
    uint32_t crc = 0xFFFFu;
    uint32_t i;
    unsigned bit;

    for (i = 0u; i < n; ++i) {
        crc ^= (uint32_t)p[i] << 8;
        for (bit = 0u; bit < 8u; ++bit) {
            crc = ((crc & 0x8000u) != 0u) ? ((crc << 1) ^ 0x1021u) : (crc << 1);
        }
    }
    return (uint16_t)(crc & 0xFFFFu);
}

void pygen_link_ring_put(uint8_t byte)
{
    uint32_t head = link_ring_head;
    uint32_t next = (head + 1u) & (PYGEN_LINK_RING - 1u);

    if (next != link_ring_tail) { /* full: the byte is lost, a CRC catches it */
        link_ring[head] = byte;
        link_ring_head = next;
    }
}

uint32_t pygen_link_ring_take(uint8_t *p, uint32_t cap)
{
    uint32_t n = 0u;
    uint32_t tail = link_ring_tail;

    while ((n < cap) && (tail != link_ring_head)) {
        p[n] = link_ring[tail];
        ++n;
        tail = (tail + 1u) & (PYGEN_LINK_RING - 1u);
    }
    link_ring_tail = tail;
    return n;
}

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

static void put_u32(uint8_t *p, uint32_t w)
{
    p[0] = (uint8_t)(w & 0xFFu);
    p[1] = (uint8_t)((w >> 8) & 0xFFu);
    p[2] = (uint8_t)((w >> 16) & 0xFFu);
    p[3] = (uint8_t)((w >> 24) & 0xFFu);
}

static void put_f32(uint8_t *p, float f)
{
    link_word_t c;

    c.f = f;
    put_u32(p, c.w);
}

static float get_f32(const uint8_t *p)
{
    link_word_t c;

    c.w = get_u32(p);
    return c.f;
}

/* Frame the payload in p[4 .. 4 + n) and send it. */
static void link_send(uint8_t *p, uint32_t type, uint32_t n)
{
    uint16_t crc;

    p[0] = (uint8_t)PYGEN_LINK_SYNC0;
    p[1] = (uint8_t)PYGEN_LINK_SYNC1;
    p[2] = (uint8_t)type;
    p[3] = (uint8_t)n;
    crc = pygen_link_crc16(p + 2, n + 2u);
    p[4u + n] = (uint8_t)(crc & 0xFFu);
    p[5u + n] = (uint8_t)(crc >> 8);
    pygen_link_hw_send(p, n + PYGEN_LINK_OVERHEAD);
}

/* A complete frame is in link_rx: latch it if it is a valid setpoint. */
static uint32_t link_accept(uint32_t n)
{
    const uint8_t *pay = link_rx + 4;
    uint32_t crc = (uint32_t)link_rx[4u + n] | ((uint32_t)link_rx[5u + n] << 8);
    unsigned i;

    if (crc != pygen_link_crc16(link_rx + 2, n + 2u)) {
        pygen_link_bad_frames = pygen_link_bad_frames + 1u;
        return 0u;
    }
    link_in_seq = get_u32(pay) & 0xFFFFu;
    for (i = 0u; i < 3u; ++i) {
        link_v[i] = get_f32(pay + 4u + 4u * i);
        link_r[i] = get_f32(pay + 16u + 4u * i);
    }
    return 1u;
}

/* Feed one received byte to the parser.  Returns 1 when it completed a
 * valid setpoint frame. */
static uint32_t link_feed(uint8_t byte)
{
    uint32_t n;

    if (link_rx_len == 0u) {
        if (byte == PYGEN_LINK_SYNC0) {
            link_rx[0] = byte;
            link_rx_len = 1u;
        }
        return 0u;
    }
    if (link_rx_len == 1u) {
        if (byte == PYGEN_LINK_SYNC1) {
            link_rx[1] = byte;
            link_rx_len = 2u;
        } else if (byte != PYGEN_LINK_SYNC0) {
            link_rx_len = 0u;
        }
        return 0u;
    }
    link_rx[link_rx_len] = byte;
    link_rx_len = link_rx_len + 1u;
    if (link_rx_len == 4u) {
        if ((link_rx[2] != PYGEN_LINK_SETPOINT) || (link_rx[3] != PYGEN_LINK_SETPOINT_BYTES)) {
            pygen_link_bad_frames = pygen_link_bad_frames + 1u;
            link_rx_len = 0u;
        }
        return 0u;
    }
    n = PYGEN_LINK_SETPOINT_BYTES;
    if (link_rx_len < n + PYGEN_LINK_OVERHEAD) {
        return 0u;
    }
    link_rx_len = 0u;
    return link_accept(n);
}

/* Parse everything the transport has.  Returns 1 if a valid setpoint
 * frame arrived (the newest one is latched). */
static uint32_t link_poll(void)
{
    uint8_t buf[64];
    uint32_t fresh = 0u;
    uint32_t n;
    uint32_t i;

    do {
        n = pygen_link_hw_receive(buf, (uint32_t)sizeof buf);
        for (i = 0u; i < n; ++i) {
            fresh |= link_feed(buf[i]);
        }
    } while (n == (uint32_t)sizeof buf);
    return fresh;
}

__attribute__((weak)) void board_init(void)
{
    uint8_t frame[PYGEN_LINK_OVERHEAD + PYGEN_LINK_BOOT_BYTES];

    pygen_link_hw_init(pygen_clock_fault);
    put_u32(frame + 4, PYGEN_LINK_VERSION);
    put_u32(frame + 8, pygen_clock_fault);
    link_send(frame, PYGEN_LINK_BOOT, PYGEN_LINK_BOOT_BYTES);
}

__attribute__((weak)) void board_read_velocity(float v[3])
{
    uint32_t window = (pygen_link_rx_waits != 0u) ? (pygen_tick_period_counts / 2u) : 0u;
    uint32_t fresh = link_poll();
    unsigned i;

    while ((fresh == 0u) && (pygen_port_tick_elapsed() < window)) {
        fresh = link_poll();
    }
    link_held = (fresh == 0u) ? 1u : 0u;
    if (fresh == 0u) {
        pygen_link_missing_frames = pygen_link_missing_frames + 1u;
    }
    for (i = 0u; i < 3u; ++i) {
        v[i] = link_v[i];
    }
}

__attribute__((weak)) void board_read_reference(float r[3])
{
    unsigned i;

    for (i = 0u; i < 3u; ++i) {
        r[i] = link_r[i];
    }
}

__attribute__((weak)) void board_write_force(const float f[3])
{
    uint8_t frame[PYGEN_LINK_OVERHEAD + PYGEN_LINK_FORCE_BYTES];
    uint8_t *pay = frame + 4;
    uint32_t tick = pygen_served_tick;
    uint32_t flags = link_held | (pygen_clock_fault << PYGEN_LINK_CLOCK_FAULT_SHIFT);
    uint32_t age;
    unsigned i;

#if defined(PYGEN_LINK_SLOW_EVERY) && defined(PYGEN_LINK_SLOW_TICKS)
    if ((pygen_step_count % (uint32_t)(PYGEN_LINK_SLOW_EVERY)) == 0u) {
        while ((pygen_tick_count - tick) < (uint32_t)(PYGEN_LINK_SLOW_TICKS)) {
        }
    }
#endif
    age = pygen_port_tick_elapsed();
    put_u32(pay, (link_out_seq & 0xFFFFu) | (link_in_seq << 16));
    put_u32(pay + 4, tick);
    put_u32(pay + 8, pygen_tick_count);
    put_u32(pay + 12, age);
    put_u32(pay + 16, (uint32_t)pygen_last_status);
    put_u32(pay + 20, flags);
    for (i = 0u; i < 3u; ++i) {
        put_f32(pay + 24u + 4u * i, f[i]);
    }
    put_u32(pay + 36, pygen_overrun_count);
    put_u32(pay + 40, pygen_link_bad_frames);
    put_u32(pay + 44, pygen_link_missing_frames);
    link_out_seq = link_out_seq + 1u;
    link_send(frame, PYGEN_LINK_FORCE, PYGEN_LINK_FORCE_BYTES);
}

/* The link carries velocity in and force out; the attitude set-point is
 * kept here for a debugger or board code (link.h has no frame for it).
 * The default yaw is 0: the vehicle's x axis points north. */
volatile float pygen_link_attitude[3];

__attribute__((weak)) float board_read_yaw(void)
{
    return 0.0f;
}

__attribute__((weak)) void board_write_attitude(float thrust, float roll, float pitch)
{
    pygen_link_attitude[0] = thrust;
    pygen_link_attitude[1] = roll;
    pygen_link_attitude[2] = pitch;
}

__attribute__((weak)) void board_on_fault(int status)
{
    (void)status;
}
