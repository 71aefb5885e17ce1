/*
 * link.h - the board link: MAVLink 2 over a byte transport (UART or, in
 * firmware-in-the-loop builds, semihosting).  board_link.c speaks the
 * protocol with the MAVLink C library that pymavlink's mavgen generates at
 * build time (pygen/toolchain/mavlink.py, the "common" dialect);
 * firmware/README.md lists the messages.
 *
 * Build-time settings (pygen passes them from the config's [mavlink]; the
 * defaults below are that section's defaults at a 10 ms period):
 *   PYGEN_MAV_SYSTEM_ID      system id of the board and of the vehicle
 *                            (a companion shares the vehicle's system id)
 *   PYGEN_MAV_COMPONENT_ID   the board's own component id
 *   PYGEN_MAV_AUTOPILOT_ID   component id of the autopilot (targets of
 *                            SET_ATTITUDE_TARGET, accepted senders)
 *   PYGEN_MAV_HOVER_THRUST   normalised thrust (0..1) at which the vehicle
 *                            hovers, e.g. PX4 MPC_THR_HOVER
 *   PYGEN_MAV_TIMEOUT_TICKS  steps without a velocity message after which
 *                            the board commands level at hover thrust
 *   PYGEN_MAV_HEARTBEAT_TICKS steps between HEARTBEATs (1 s)
 *   PYGEN_MAV_PERIOD_US      controller period, us (message time stamps)
 */
#ifndef PYGEN_LINK_H
#define PYGEN_LINK_H

#include <stdint.h>

#ifndef PYGEN_MAV_SYSTEM_ID
#define PYGEN_MAV_SYSTEM_ID 1u
#endif
#ifndef PYGEN_MAV_COMPONENT_ID
#define PYGEN_MAV_COMPONENT_ID 191u
#endif
#ifndef PYGEN_MAV_AUTOPILOT_ID
#define PYGEN_MAV_AUTOPILOT_ID 1u
#endif
#ifndef PYGEN_MAV_HOVER_THRUST
#define PYGEN_MAV_HOVER_THRUST 0.5f
#endif
#ifndef PYGEN_MAV_TIMEOUT_TICKS
#define PYGEN_MAV_TIMEOUT_TICKS 50u
#endif
#ifndef PYGEN_MAV_HEARTBEAT_TICKS
#define PYGEN_MAV_HEARTBEAT_TICKS 100u
#endif
#ifndef PYGEN_MAV_PERIOD_US
#define PYGEN_MAV_PERIOD_US 10000u
#endif

/* UART bit rate, 8N1 ([mavlink] baud; pygen build checks that the
 * per-step stream fits its budget at this rate, docs/offboard.md). */
#ifndef PYGEN_MAV_BAUD
#define PYGEN_MAV_BAUD 921600u
#endif
#define PYGEN_LINK_BAUD PYGEN_MAV_BAUD

/* Transmit ring (board_link.c) drained by a UART transmit interrupt:
 * bytes, a power of two: eight steps of the per-step stream (123 B at
 * most, docs/offboard.md "Serial budget"); at a baud pygen build
 * accepts the UART sends at least twice a step's stream per period, so a
 * STATUSTEXT and a few acknowledgements on top of a step fit. */
#define PYGEN_LINK_TX_RING 1024u

/* Rejected frames, by class (pygen_link_rejected[]); their sum is
 * pygen_link_bad_frames.  None of them reaches the controller. */
#define PYGEN_LINK_REJECT_CRC       0u /* checksum wrong */
#define PYGEN_LINK_REJECT_TRUNCATED 1u /* frame stopped before its end */
#define PYGEN_LINK_REJECT_UNKNOWN   2u /* message id not in the dialect */
#define PYGEN_LINK_REJECT_MAVLINK1  3u /* a MAVLink 1 frame (0xFE) */
#define PYGEN_LINK_REJECT_FOREIGN   4u /* from or for another system */
#define PYGEN_LINK_REJECT_FIELDS    5u /* velocity ignored by the type mask,
                                          another frame, a bad command */
#define PYGEN_LINK_REJECT_CLASSES   6u

/* Board modes of board_read_mode() (board.h). */
#define PYGEN_MODE_RESET     (1u << 0) /* re-initialise the controller now */
#define PYGEN_MODE_NO_SHAPER (1u << 1) /* bypass the reference shaper */

extern volatile uint32_t pygen_link_bad_frames;
extern volatile uint32_t pygen_link_rejected[PYGEN_LINK_REJECT_CLASSES];
/* Controller steps that found no new velocity message (the last one was
 * held); steps since the last velocity message (0: fresh this step). */
extern volatile uint32_t pygen_link_missing_frames;
extern volatile uint32_t pygen_link_stale_steps;
/* Last set-point of board_write_attitude: thrust [N], roll, pitch [rad],
 * and the SET_ATTITUDE_TARGET sent for it: q (w, x, y, z), thrust 0..1. */
extern volatile float pygen_link_attitude[3];
extern volatile float pygen_link_target[5];

/* ---- transport: what uart.c / link_semihost.c provide ------------------ */

/* Set the transport up.  clock_fault is pygen_clock_fault, so a UART can
 * compute its divisor from the clock the part really runs on. */
void pygen_link_hw_init(uint32_t clock_fault);

/* Send one whole frame of n bytes without waiting for the wire: a UART
 * queues it in the transmit ring (all of it or, when the ring lacks room,
 * none: pygen_link_tx_dropped counts it) and its transmit interrupt sends
 * it; semihosting writes it at once. */
void pygen_link_hw_send(const uint8_t *p, uint32_t n);

/* Send what is queued by polling, with interrupts masked (pygen_fatal):
 * returns when the ring is empty. */
void pygen_link_hw_flush(void);

/* Move up to cap received bytes into p without waiting for more (the
 * semihosting transport waits for the host's one chunk per call).
 * Returns the number of bytes moved. */
uint32_t pygen_link_hw_receive(uint8_t *p, uint32_t cap);

/* 1: board_read_velocity may wait for a velocity message until half a
 * tick period after the tick; 0: it takes what pygen_link_hw_receive
 * gives (one whole answer per call). */
extern const uint32_t pygen_link_rx_waits;

/* Receive ring filled by a UART receive interrupt (board_link.c). */
void pygen_link_ring_put(uint8_t byte);
uint32_t pygen_link_ring_take(uint8_t *p, uint32_t cap);

/* Transmit ring (board_link.c): the thread puts whole frames, the
 * transmit interrupt (or pygen_link_hw_flush) takes bytes.  put returns 1
 * if all n bytes were queued, 0 (nothing queued, the frame counted in
 * pygen_link_tx_dropped) if the ring lacks room.  take moves up to cap
 * bytes and returns their number. */
uint32_t pygen_link_tx_put(const uint8_t *p, uint32_t n);
uint32_t pygen_link_tx_take(uint8_t *p, uint32_t cap);
/* Frames dropped because the transmit ring was full; most bytes the
 * transmit ring has held at once. */
extern volatile uint32_t pygen_link_tx_dropped;
extern volatile uint32_t pygen_link_tx_peak;

/* Feed received bytes to the MAVLink parser (what board_read_velocity
 * does with each transport chunk).  Returns 1 if a new velocity message
 * was accepted.  end_of_input: the transport has nothing more for this
 * step, so a frame still incomplete is dropped as truncated. */
uint32_t pygen_link_feed(const uint8_t *p, uint32_t n, uint32_t end_of_input);

#endif /* PYGEN_LINK_H */
