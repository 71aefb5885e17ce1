/*
 * libFuzzer target for the MAVLink receive path of the firmware's board link (built by
 * tests/test_mavlink_link.py with -fsanitize=fuzzer,address,undefined): the real main.c
 * (main renamed), board_link.c, mavgen's C library and the generated controller, with a
 * fake port and a fake transport.  The input is a sequence of chunks (a length byte, then
 * that many bytes); each chunk is what the transport holds at one controller tick, and
 * the tick is served by pygen_service_tick() as the firmware loop does.  When the first
 * byte is odd, every chunk that starts with the MAVLink 2 magic gets its length clamped
 * to the chunk and a correct checksum (the dialect's CRC seed for its id), so the
 * mutations reach the message handlers and not only the CRC check.
 *
 * After every tick: the SET_ATTITUDE_TARGET the board built must be a finite unit
 * quaternion, within the tilt limit (PYGEN_COS_TILT), thrust in [0, PYGEN_THRUST_NORM_MAX]
 * (the controller's maximum thrust normalised, at most 1); else abort.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAVLINK_COMM_NUM_BUFFERS 1
#define MAVLINK_NO_SIGN_PACKET
#define MAVLINK_NO_SIGNATURE_CHECK
#include <common/mavlink.h>

#include "board.h"
#include "link.h"
#include "port.h"

int pygen_service_tick(void);
void pygen_start(void);

static unsigned long long inputs, ticks, sent_bytes, fixed;

static void report(void)
{
    printf("pygen-fuzz-mavlink inputs %llu ticks %llu fresh %llu rejected %llu fixed %llu sent %llu\n", inputs, ticks,
           ticks - (unsigned long long)pygen_link_missing_frames, (unsigned long long)pygen_link_bad_frames, fixed,
           sent_bytes);
}

/* ---- fake port and transport ------------------------------------------- */
static uint32_t elapsed;
int pygen_port_start_tick(uint32_t counts) { (void)counts; return 0; }
uint32_t pygen_port_tick_elapsed(void) { return elapsed += 7u; }
void pygen_port_irq_disable(void) {}
void pygen_port_irq_enable(void) {}
void pygen_port_wait(void) {}

const uint32_t pygen_link_rx_waits = 0u;
static const uint8_t *chunk;
static uint32_t chunk_len;
void pygen_link_hw_init(uint32_t clock_fault) { (void)clock_fault; }
void pygen_link_hw_send(const uint8_t *p, uint32_t n)
{
    if (n == 0u || n > MAVLINK_MAX_PACKET_LEN || p[0] != MAVLINK_STX) {
        fprintf(stderr, "pygen-fuzz-mavlink: the board sent a frame of %u bytes, magic %02x\n", n, p[0]);
        abort();
    }
    sent_bytes += n;
}
void pygen_link_hw_flush(void)
{
}
uint32_t pygen_link_hw_receive(uint8_t *p, uint32_t cap)
{
    uint32_t n = (chunk_len < cap) ? chunk_len : 0u;
    memcpy(p, chunk, n);
    chunk_len = 0u;
    return n;
}

static void check(int ok, const char *what)
{
    if (!ok) {
        fprintf(stderr, "pygen-fuzz-mavlink: %s: q (%g, %g, %g, %g) thrust %g\n", what, (double)pygen_link_target[0],
                (double)pygen_link_target[1], (double)pygen_link_target[2], (double)pygen_link_target[3],
                (double)pygen_link_target[4]);
        abort();
    }
}

/* Clamp a MAVLink 2 frame's length to the chunk and give it a correct checksum. */
static void fix_frame(uint8_t *f, uint32_t n)
{
    uint32_t len;
    uint32_t id;
    uint16_t crc;
    const mavlink_msg_entry_t *e;
    if (n < MAVLINK_NUM_NON_PAYLOAD_BYTES || f[0] != MAVLINK_STX) {
        return;
    }
    len = n - MAVLINK_NUM_NON_PAYLOAD_BYTES;
    if (f[1] < len) {
        len = f[1];
    }
    f[1] = (uint8_t)len;
    f[2] &= (uint8_t)~MAVLINK_IFLAG_SIGNED;
    id = (uint32_t)f[7] | ((uint32_t)f[8] << 8) | ((uint32_t)f[9] << 16);
    crc = crc_calculate(f + 1, (uint16_t)(MAVLINK_CORE_HEADER_LEN + len));
    e = mavlink_get_msg_entry(id);
    crc_accumulate(e ? e->crc_extra : 0u, &crc);
    f[MAVLINK_NUM_HEADER_BYTES + len] = (uint8_t)(crc & 0xFFu);
    f[MAVLINK_NUM_HEADER_BYTES + len + 1u] = (uint8_t)(crc >> 8);
    ++fixed;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static int booted;
    static uint8_t buf[256];
    size_t off = 1;
    if (!booted) {
        booted = 1;
        atexit(report);
        pygen_start();
    }
    ++inputs;
    while (off < size) {
        uint32_t n = data[off++];
        float q0, q1, q2, q3, t, norm;
        if (n > size - off) {
            n = (uint32_t)(size - off);
        }
        memcpy(buf, data + off, n);
        off += n;
        if (size > 0 && (data[0] & 1u)) {
            fix_frame(buf, n);
        }
        chunk = buf;
        chunk_len = n;
        pygen_on_tick();
        if (pygen_service_tick() != 1) {
            fprintf(stderr, "pygen-fuzz-mavlink: a pending tick was not served\n");
            abort();
        }
        ++ticks;
        q0 = pygen_link_target[0];
        q1 = pygen_link_target[1];
        q2 = pygen_link_target[2];
        q3 = pygen_link_target[3];
        t = pygen_link_target[4];
        check(isfinite(q0) && isfinite(q1) && isfinite(q2) && isfinite(q3) && isfinite(t), "non-finite target");
        norm = q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3;
        check(fabsf(norm - 1.0f) < 1e-5f, "not a unit quaternion");
        /* the body z axis's tilt: cos = 1 - 2 (x^2 + y^2) of the normalised quaternion */
        check(1.0f - 2.0f * (q1 * q1 + q2 * q2) / norm >= PYGEN_COS_TILT, "tilt beyond the limit");
        check(t >= 0.0f && t <= PYGEN_THRUST_NORM_MAX, "thrust out of range");
    }
    return 0;
}
