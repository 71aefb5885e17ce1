/*
 * link.h - the framed binary protocol of the board link (board_link.c)
 * and the byte transport it runs on (a target's uart.c, or
 * link_semihost.c in firmware-in-the-loop builds).
 *
 * Frame (all multi-byte fields little-endian, floats IEEE-754 binary32):
 *   0      0xA5              sync
 *   1      0x5A              sync
 *   2      type              PYGEN_LINK_*
 *   3      n                 payload length in bytes
 *   4      payload[n]
 *   4+n    crc16             CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF,
 *                            no reflection, no final xor) over bytes 2..3+n
 * firmware/README.md lists the payload of each frame type.
 */
#ifndef PYGEN_LINK_H
#define PYGEN_LINK_H

#include <stdint.h>

#define PYGEN_LINK_SYNC0 0xA5u
#define PYGEN_LINK_SYNC1 0x5Au
#define PYGEN_LINK_VERSION 1u

#define PYGEN_LINK_SETPOINT 0x01u /* host -> board: velocity, reference */
#define PYGEN_LINK_BOOT     0x80u /* board -> host: once, after board_init */
#define PYGEN_LINK_FORCE    0x81u /* board -> host: every controller step */

#define PYGEN_LINK_SETPOINT_BYTES 28u
#define PYGEN_LINK_BOOT_BYTES     8u
#define PYGEN_LINK_FORCE_BYTES    48u
#define PYGEN_LINK_OVERHEAD       6u /* sync, sync, type, n, crc16 */
#define PYGEN_LINK_MAX_FRAME (PYGEN_LINK_OVERHEAD + PYGEN_LINK_FORCE_BYTES)

/* Force frame flags. */
#define PYGEN_LINK_FLAG_HELD (1u << 0) /* no new setpoint: last one held */
#define PYGEN_LINK_CLOCK_FAULT_SHIFT 8u /* pygen_clock_fault in bits 15:8 */

#define PYGEN_LINK_BAUD 115200u

/* Frames with a bad checksum, length or type (ignored), and controller
 * steps that found no new setpoint frame (the last one was held). */
extern volatile uint32_t pygen_link_bad_frames;
extern volatile uint32_t pygen_link_missing_frames;
/* Last set-point of board_write_attitude: thrust [N], roll, pitch [rad]. */
extern volatile float pygen_link_attitude[3];

/* CRC-16/CCITT-FALSE of n bytes. */
uint16_t pygen_link_crc16(const uint8_t *p, uint32_t n);

/* ---- transport: what uart.c / link_semihost.c provide ------------------ */

/* Set the transport up.  clock_fault is pygen_clock_fault, so a UART can
 * compute its divisor from the clock the part really runs on. */
void pygen_link_hw_init(uint32_t clock_fault);

/* Send n bytes; returns when they are handed to the hardware. */
void pygen_link_hw_send(const uint8_t *p, uint32_t n);

/* Move up to cap received bytes into p without waiting for more (the
 * semihosting transport waits for the host's one chunk per call).
 * Returns the number of bytes moved. */
uint32_t pygen_link_hw_receive(uint8_t *p, uint32_t cap);

/* 1: board_read_velocity may wait for a setpoint frame until half a tick
 * period after the tick; 0: it takes what pygen_link_hw_receive gives. */
extern const uint32_t pygen_link_rx_waits;

/* Receive ring filled by a UART receive interrupt (board_link.c). */
void pygen_link_ring_put(uint8_t byte);
uint32_t pygen_link_ring_take(uint8_t *p, uint32_t cap);

#endif /* PYGEN_LINK_H */
