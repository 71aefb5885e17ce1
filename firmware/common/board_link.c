/*
 * board_link.c - the default board layer: the board hooks of board.h
 * spoken in MAVLink 2 (link.h) to the flight controller (PX4 offboard,
 * ArduPilot GUIDED) or a companion computer or a test.  Every hook here is
 * weak: a board source that defines a hook as an ordinary function
 * replaces it (board.h).  The MAVLink C library is mavgen's (generated at
 * build time, included from the -isystem folder pygen passes).
 *
 *   in   LOCAL_POSITION_NED (32)  measured velocity vx, vy, vz
 *        ATTITUDE (30)            measured yaw
 *        SET_POSITION_TARGET_LOCAL_NED (84)  reference vx, vy, vz; the
 *                                 type mask must not ignore them, frame
 *                                 MAV_FRAME_LOCAL_NED
 *        COMMAND_LONG (76)        MAV_CMD_COMPONENT_ARM_DISARM: 1 active,
 *                                 0 standby (level at hover thrust, the
 *                                 controller held at reset); MAV_CMD_USER_1:
 *                                 param1 1 resets the controller, param2
 *                                 0 / 1 switches the reference shaper off /
 *                                 on; answered by COMMAND_ACK
 *   out  every step: DEBUG_VECT "u" (the force, N NED; time_usec: the
 *        time stamp of the velocity sample it answers), one NAMED_VALUE_INT
 *        of the status round ("st", "ovr", "bad", "mis", "lat", "now") or,
 *        on the step that took a new reference, NAMED_VALUE_INT "ref" (its
 *        time_boot_ms), or, every PYGEN_MAV_HEARTBEAT_TICKS steps, HEARTBEAT,
 *        then SET_ATTITUDE_TARGET (quaternion of roll, pitch and the
 *        measured yaw, normalised thrust)
 *        STATUSTEXT on a controller fault, a clock fault (at boot) and a
 *        velocity timeout
 *
 * Inbound frames are accepted only in MAVLink 2, with a good checksum,
 * from the vehicle's system (PYGEN_MAV_SYSTEM_ID) and, when they carry a
 * target, addressed to this board; the rest are counted by class in
 * pygen_link_rejected[] and ignored.  Other known messages (the
 * autopilot's HEARTBEAT, ...) are ignored without counting.
 *
 * Optional test build (firmware in the loop only, never in pygen build):
 *   -DPYGEN_LINK_SLOW_EVERY=N -DPYGEN_LINK_SLOW_TICKS=K makes every N-th
 *   step wait in board_write_force until K more ticks have arrived, i.e.
 *   K deliberate overruns per slow step.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#define MAVLINK_COMM_NUM_BUFFERS 1
#define MAVLINK_NO_SIGN_PACKET
#define MAVLINK_NO_SIGNATURE_CHECK
#include <common/mavlink.h>

#include "board.h"
#include "link.h"
#include "port.h"

#define PYGEN_LINK_RING 256u /* power of two */
#define LINK_STATUS_ROUND 6u
/* UART: a frame left open for this many steps without a byte is truncated.
 * Five 10 ms steps are longer than a USB serial adapter's latency timer
 * (16 ms on FTDI parts), so a frame that is only slow is not cut. */
#ifndef PYGEN_LINK_RX_GAP_STEPS
#define PYGEN_LINK_RX_GAP_STEPS 5u
#endif

/* type mask bits of SET_POSITION_TARGET_LOCAL_NED that ignore vx, vy, vz */
#define LINK_VEL_IGNORED \
    ((uint16_t)(POSITION_TARGET_TYPEMASK_VX_IGNORE | POSITION_TARGET_TYPEMASK_VY_IGNORE | \
                POSITION_TARGET_TYPEMASK_VZ_IGNORE))
/* SET_ATTITUDE_TARGET: body rates ignored, attitude and thrust used */
#define LINK_ATT_MASK \
    ((uint8_t)(ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE | \
               ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE | \
               ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE))

volatile uint32_t pygen_link_bad_frames;
volatile uint32_t pygen_link_rejected[PYGEN_LINK_REJECT_CLASSES];
volatile uint32_t pygen_link_missing_frames;
volatile uint32_t pygen_link_stale_steps;
volatile float pygen_link_attitude[3];
volatile float pygen_link_target[5];

static float link_v[3];
static float link_r[3];
static float link_yaw;
static uint32_t link_v_ms;        /* time stamp of the velocity in use */
static uint32_t link_r_ms;        /* time stamp of the reference in use */
static uint32_t link_r_new;       /* a new reference: report its stamp */
static uint32_t link_hb_due;      /* a HEARTBEAT deferred by a reference report */
static float link_hover_n;        /* hover thrust, N (board_set_hover_thrust) */
static uint32_t link_standby;     /* disarmed: level at hover thrust */
static uint32_t link_mode;        /* PYGEN_MODE_* for board_read_mode */
static uint32_t link_timed_out;   /* the timeout text was sent */
static int32_t link_last_fault;   /* status of the last STATUSTEXT */
static uint32_t link_round;       /* next item of the status round */
static uint32_t link_quiet_steps; /* steps in a row without a received byte */

static mavlink_message_t link_rx_msg;
static mavlink_status_t link_rx_status;
static mavlink_status_t link_tx_status;
static mavlink_message_t link_tx_msg;
static uint8_t link_tx_buf[MAVLINK_MAX_PACKET_LEN];

static volatile uint8_t link_ring[PYGEN_LINK_RING];
static volatile uint32_t link_ring_head; /* written by the interrupt */
static volatile uint32_t link_ring_tail; /* written by the thread */

volatile uint32_t pygen_link_tx_dropped;
volatile uint32_t pygen_link_tx_peak;
static volatile uint8_t link_tx_ring[PYGEN_LINK_TX_RING];
static volatile uint32_t link_tx_head; /* written by the thread */
static volatile uint32_t link_tx_tail; /* written by the transmit interrupt */

/* Up to cap bytes out of a ring of size mask + 1 (a power of two) into p, oldest first: the one
 * consumer side of both rings. The producer's head is read again after every byte. */
static uint32_t ring_take(const volatile uint8_t *ring, uint32_t mask, const volatile uint32_t *head,
                          volatile uint32_t *tail_io, uint8_t *p, uint32_t cap)
{
    uint32_t n = 0u;
    uint32_t tail = *tail_io;

    while ((n < cap) && (tail != *head)) {
        p[n] = ring[tail];
        ++n;
        tail = (tail + 1u) & mask;
    }
    *tail_io = tail;
    return n;
}

uint32_t pygen_link_tx_put(const uint8_t *p, uint32_t n)
{
    uint32_t head = link_tx_head;
    uint32_t used = (head - link_tx_tail) & (PYGEN_LINK_TX_RING - 1u);
    uint32_t i;

    if ((n > ((PYGEN_LINK_TX_RING - 1u) - used)) || (p == NULL)) {
        pygen_link_tx_dropped = pygen_link_tx_dropped + 1u; /* the whole frame, never a part */
        return 0u;
    }
    for (i = 0u; i < n; ++i) {
        link_tx_ring[head] = p[i];
        head = (head + 1u) & (PYGEN_LINK_TX_RING - 1u);
    }
    link_tx_head = head; /* publish after the bytes */
    if ((used + n) > pygen_link_tx_peak) {
        pygen_link_tx_peak = used + n;
    }
    return 1u;
}

uint32_t pygen_link_tx_take(uint8_t *p, uint32_t cap)
{
    return ring_take(link_tx_ring, PYGEN_LINK_TX_RING - 1u, &link_tx_head, &link_tx_tail, p, cap);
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
    return ring_take(link_ring, PYGEN_LINK_RING - 1u, &link_ring_head, &link_ring_tail, p, cap);
}

static void reject(uint32_t why)
{
    pygen_link_rejected[why] = pygen_link_rejected[why] + 1u;
    pygen_link_bad_frames = pygen_link_bad_frames + 1u;
}

static uint32_t finite3(float a, float b, float c)
{
    return ((isfinite(a) != 0) && (isfinite(b) != 0) && (isfinite(c) != 0)) ? 1u : 0u;
}

/* The board's clock: ms of the tick being served. */
static uint32_t link_time_ms(void)
{
    uint32_t t = pygen_served_tick; /* 32-bit parts: no 64-bit divide helper */

    return ((t / 1000u) * PYGEN_MAV_PERIOD_US) + (((t % 1000u) * PYGEN_MAV_PERIOD_US) / 1000u);
}

static void link_heartbeat(void)
{
    uint8_t state = (link_standby != 0u) ? (uint8_t)MAV_STATE_STANDBY : (uint8_t)MAV_STATE_ACTIVE;

    (void)mavlink_msg_heartbeat_pack_status((uint8_t)PYGEN_MAV_SYSTEM_ID, (uint8_t)PYGEN_MAV_COMPONENT_ID,
                                            &link_tx_status, &link_tx_msg, (uint8_t)MAV_TYPE_ONBOARD_CONTROLLER,
                                            (uint8_t)MAV_AUTOPILOT_INVALID, 0u, 0u, state);
}

static void link_send(void)
{
    uint16_t n = mavlink_msg_to_send_buffer(link_tx_buf, &link_tx_msg);

    pygen_link_hw_send(link_tx_buf, n);
}

/* mavgen's packers copy a char field's whole length (10 for names, 50 for a
 * STATUSTEXT), so every string they get is an array of that length. */
typedef char link_name_t[MAVLINK_MSG_NAMED_VALUE_INT_FIELD_NAME_LEN];
typedef char link_text_t[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN];

static const link_text_t link_text_clock = "pygen: clock fault, internal oscillator: land";
static const link_text_t link_text_timeout = "pygen: no velocity, level at hover thrust";
static const link_text_t link_text_fault = "pygen: controller fault, safe output";
static const link_text_t link_text_fatal = "pygen: firmware fault, stopped";
static const link_name_t link_force_name = "u";
static const link_name_t link_ref_name = "ref";
static const link_name_t link_round_names[LINK_STATUS_ROUND] = {"st", "ovr", "bad", "mis", "lat", "now"};

static void link_text(uint8_t severity, const char *text)
{
    (void)mavlink_msg_statustext_pack_status((uint8_t)PYGEN_MAV_SYSTEM_ID, (uint8_t)PYGEN_MAV_COMPONENT_ID,
                                             &link_tx_status, &link_tx_msg, severity, text, 0u, 0u);
    link_send();
}

static void link_ack(uint16_t command, uint8_t result, uint8_t to_system, uint8_t to_component)
{
    (void)mavlink_msg_command_ack_pack_status((uint8_t)PYGEN_MAV_SYSTEM_ID, (uint8_t)PYGEN_MAV_COMPONENT_ID,
                                              &link_tx_status, &link_tx_msg, command, result, 0u, 0,
                                              to_system, to_component);
    link_send();
}

static uint32_t addressed_here(uint8_t system, uint8_t component)
{
    return ((system == (uint8_t)PYGEN_MAV_SYSTEM_ID) &&
            ((component == (uint8_t)PYGEN_MAV_COMPONENT_ID) || (component == 0u))) ? 1u : 0u;
}

static void on_command(const mavlink_message_t *m)
{
    mavlink_command_long_t c;
    uint8_t result = (uint8_t)MAV_RESULT_ACCEPTED;

    mavlink_msg_command_long_decode(m, &c);
    if (addressed_here(c.target_system, c.target_component) == 0u) {
        reject(PYGEN_LINK_REJECT_FOREIGN);
        return;
    }
    if ((c.command == (uint16_t)MAV_CMD_COMPONENT_ARM_DISARM) && ((c.param1 == 0.0f) || (c.param1 == 1.0f))) {
        uint32_t standby = (c.param1 == 0.0f) ? 1u : 0u;
        if (standby != link_standby) {
            link_mode |= PYGEN_MODE_RESET; /* either way the controller starts from reset */
        }
        link_standby = standby;
    } else if ((c.command == (uint16_t)MAV_CMD_USER_1) && ((c.param1 == 0.0f) || (c.param1 == 1.0f)) &&
               ((c.param2 == 0.0f) || (c.param2 == 1.0f))) {
        if (c.param1 == 1.0f) {
            link_mode |= PYGEN_MODE_RESET;
        }
        if (c.param2 == 0.0f) {
            link_mode |= PYGEN_MODE_NO_SHAPER;
        } else {
            link_mode &= ~PYGEN_MODE_NO_SHAPER;
        }
    } else {
        reject(PYGEN_LINK_REJECT_FIELDS);
        result = (uint8_t)MAV_RESULT_DENIED;
    }
    link_ack(c.command, result, m->sysid, m->compid);
}

/* A frame with a good checksum: act on it.  Returns 1 for a new velocity. */
static uint32_t on_message(const mavlink_message_t *m)
{
    uint32_t fresh = 0u;

    if (m->magic != (uint8_t)MAVLINK_STX) {
        reject(PYGEN_LINK_REJECT_MAVLINK1);
        return 0u;
    }
    if (m->sysid != (uint8_t)PYGEN_MAV_SYSTEM_ID) {
        reject(PYGEN_LINK_REJECT_FOREIGN);
        return 0u;
    }
    switch (m->msgid) {
    case MAVLINK_MSG_ID_LOCAL_POSITION_NED: {
        mavlink_local_position_ned_t p;
        mavlink_msg_local_position_ned_decode(m, &p);
        if (finite3(p.vx, p.vy, p.vz) == 0u) {
            reject(PYGEN_LINK_REJECT_FIELDS);
        } else {
            link_v[0] = p.vx;
            link_v[1] = p.vy;
            link_v[2] = p.vz;
            link_v_ms = p.time_boot_ms;
            fresh = 1u;
        }
        break;
    }
    case MAVLINK_MSG_ID_ATTITUDE: {
        mavlink_attitude_t a;
        mavlink_msg_attitude_decode(m, &a);
        if (isfinite(a.yaw) != 0) {
            link_yaw = a.yaw;
        } else {
            reject(PYGEN_LINK_REJECT_FIELDS);
        }
        break;
    }
    case MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: {
        mavlink_set_position_target_local_ned_t t;
        mavlink_msg_set_position_target_local_ned_decode(m, &t);
        if (addressed_here(t.target_system, t.target_component) == 0u) {
            reject(PYGEN_LINK_REJECT_FOREIGN);
        } else if (((t.type_mask & LINK_VEL_IGNORED) != 0u) ||
                   (t.coordinate_frame != (uint8_t)MAV_FRAME_LOCAL_NED) || (finite3(t.vx, t.vy, t.vz) == 0u)) {
            reject(PYGEN_LINK_REJECT_FIELDS);
        } else {
            link_r[0] = t.vx;
            link_r[1] = t.vy;
            link_r[2] = t.vz;
            link_r_ms = t.time_boot_ms;
            link_r_new = 1u;
        }
        break;
    }
    case MAVLINK_MSG_ID_COMMAND_LONG:
        on_command(m);
        break;
    default:
        break; /* a message of the dialect this board does not use */
    }
    return fresh;
}

uint32_t pygen_link_feed(const uint8_t *p, uint32_t n, uint32_t end_of_input)
{
    uint32_t fresh = 0u;
    uint32_t i;

    for (i = 0u; i < n; ++i) {
        uint8_t got = mavlink_frame_char_buffer(&link_rx_msg, &link_rx_status, p[i], NULL, NULL);
        if (got == (uint8_t)MAVLINK_FRAMING_OK) {
            fresh |= on_message(&link_rx_msg);
        } else if (got == (uint8_t)MAVLINK_FRAMING_BAD_CRC) {
            /* mavgen's parser reports an id it has no CRC seed for as a bad CRC */
            reject((mavlink_get_msg_entry(link_rx_msg.msgid) == NULL) ? PYGEN_LINK_REJECT_UNKNOWN
                                                                      : PYGEN_LINK_REJECT_CRC);
        } else if (got != (uint8_t)MAVLINK_FRAMING_INCOMPLETE) {
            reject(PYGEN_LINK_REJECT_CRC); /* a bad signature: this board signs nothing */
        } else {
            /* byte taken, frame not complete */
        }
    }
    if ((end_of_input != 0u) && (link_rx_status.parse_state != MAVLINK_PARSE_STATE_IDLE) &&
        (link_rx_status.parse_state != MAVLINK_PARSE_STATE_UNINIT)) {
        reject(PYGEN_LINK_REJECT_TRUNCATED);
        link_rx_status.parse_state = MAVLINK_PARSE_STATE_IDLE;
    }
    return fresh;
}

/* Parse everything the transport has.  *got: bytes moved. */
static uint32_t link_poll(uint32_t *got)
{
    uint8_t buf[256];
    uint32_t fresh = 0u;
    uint32_t n;

    *got = 0u;
    do {
        n = pygen_link_hw_receive(buf, (uint32_t)sizeof buf);
        *got += n;
        fresh |= pygen_link_feed(buf, n, (pygen_link_rx_waits == 0u) ? 1u : 0u);
    } while (n == (uint32_t)sizeof buf);
    return fresh;
}

__attribute__((weak)) void board_init(void)
{
    pygen_link_hw_init(pygen_clock_fault);
    link_last_fault = 0;
    if (pygen_clock_fault != 0u) {
        link_text((uint8_t)MAV_SEVERITY_CRITICAL, link_text_clock);
    }
    link_heartbeat(); /* announces the board before its first step */
    link_send();
}

__attribute__((weak)) void board_read_velocity(float v[3])
{
    uint32_t window = (pygen_link_rx_waits != 0u) ? (pygen_tick_period_counts / 2u) : 0u;
    uint32_t got;
    uint32_t fresh = link_poll(&got);
    uint32_t total = got;
    unsigned i;

    while ((fresh == 0u) && (pygen_port_tick_elapsed() < window)) {
        fresh = link_poll(&got);
        total += got;
    }
    link_quiet_steps = (total == 0u) ? (link_quiet_steps + 1u) : 0u;
    if ((link_quiet_steps == PYGEN_LINK_RX_GAP_STEPS) && (pygen_link_rx_waits != 0u)) {
        /* PYGEN_LINK_RX_GAP_STEPS steps without a byte: a frame still open was cut short */
        (void)pygen_link_feed(NULL, 0u, 1u);
    }
    if (fresh == 0u) {
        pygen_link_missing_frames = pygen_link_missing_frames + 1u;
        pygen_link_stale_steps = pygen_link_stale_steps + 1u;
    } else {
        pygen_link_stale_steps = 0u;
        link_timed_out = 0u;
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

__attribute__((weak)) uint32_t board_read_mode(void)
{
    uint32_t mode = link_mode;

    link_mode &= ~PYGEN_MODE_RESET;
    if (link_standby != 0u) {
        mode |= PYGEN_MODE_RESET; /* standby: held at reset */
    }
    return mode;
}

static int32_t status_word(void)
{
    uint32_t w = ((uint32_t)pygen_last_status & 0xFFu) | ((pygen_link_stale_steps != 0u) ? (1u << 8) : 0u) |
                 ((pygen_clock_fault & 0xFFu) << 16) | (link_standby << 24) | (link_timed_out << 25);
    return (int32_t)w;
}

__attribute__((weak)) void board_write_force(const float f[3])
{
    uint32_t age;
    int32_t value;

#if defined(PYGEN_LINK_SLOW_EVERY) && defined(PYGEN_LINK_SLOW_TICKS)
    uint32_t tick = pygen_served_tick;
    if ((pygen_step_count % (uint32_t)(PYGEN_LINK_SLOW_EVERY)) == 0u) {
        while ((pygen_tick_count - tick) < (uint32_t)(PYGEN_LINK_SLOW_TICKS)) {
        }
    }
#endif
    age = pygen_port_tick_elapsed();
    (void)mavlink_msg_debug_vect_pack_status((uint8_t)PYGEN_MAV_SYSTEM_ID, (uint8_t)PYGEN_MAV_COMPONENT_ID,
                                             &link_tx_status, &link_tx_msg, link_force_name, (uint64_t)link_v_ms * 1000u,
                                             f[0], f[1], f[2]);
    link_send();
    if (pygen_last_status == 0) {
        link_last_fault = 0; /* a later fault is news again */
    }
    if ((pygen_step_count % PYGEN_MAV_HEARTBEAT_TICKS) == 0u) {
        link_hb_due = 1u; /* steps N, 2N, ... (and at boot) */
    }
    if (link_r_new != 0u) { /* the step that took a new reference names it */
        link_r_new = 0u;
        (void)mavlink_msg_named_value_int_pack_status((uint8_t)PYGEN_MAV_SYSTEM_ID, (uint8_t)PYGEN_MAV_COMPONENT_ID,
                                                      &link_tx_status, &link_tx_msg, link_time_ms(), link_ref_name,
                                                      (int32_t)link_r_ms);
    } else if (link_hb_due != 0u) {
        link_hb_due = 0u;
        link_heartbeat();
    } else {
        switch (link_round) {
        case 0u: value = status_word(); break;
        case 1u: value = (int32_t)pygen_overrun_count; break;
        case 2u: value = (int32_t)pygen_link_bad_frames; break;
        case 3u: value = (int32_t)pygen_link_missing_frames; break;
        case 4u: value = (int32_t)age; break;
        default: value = (int32_t)pygen_tick_count; break;
        }
        (void)mavlink_msg_named_value_int_pack_status((uint8_t)PYGEN_MAV_SYSTEM_ID, (uint8_t)PYGEN_MAV_COMPONENT_ID,
                                                      &link_tx_status, &link_tx_msg, link_time_ms(),
                                                      link_round_names[link_round], value);
        link_round = (link_round + 1u) % LINK_STATUS_ROUND;
    }
    link_send();
    if ((pygen_link_stale_steps >= PYGEN_MAV_TIMEOUT_TICKS) && (link_timed_out == 0u)) {
        link_timed_out = 1u;
        link_text((uint8_t)MAV_SEVERITY_CRITICAL, link_text_timeout);
    }
}

__attribute__((weak)) float board_read_yaw(void)
{
    return link_yaw;
}

__attribute__((weak)) void board_set_hover_thrust(float thrust)
{
    link_hover_n = thrust;
}

__attribute__((weak)) void board_write_attitude(float thrust, float roll, float pitch)
{
    float q[4];
    float t;
    float yaw = link_yaw;
    float cr;
    float sr;
    float cp;
    float sp;
    float cy;
    float sy;

    pygen_link_attitude[0] = thrust;
    pygen_link_attitude[1] = roll;
    pygen_link_attitude[2] = pitch;
    if ((link_standby != 0u) || (pygen_link_stale_steps >= PYGEN_MAV_TIMEOUT_TICKS)) {
        roll = 0.0f; /* no velocity or standby: level at hover thrust */
        pitch = 0.0f;
        t = PYGEN_MAV_HOVER_THRUST;
    } else if (link_hover_n > 0.0f) {
        t = (thrust / link_hover_n) * PYGEN_MAV_HOVER_THRUST;
    } else {
        t = PYGEN_MAV_HOVER_THRUST;
    }
    t = (t > 1.0f) ? 1.0f : ((t > 0.0f) ? t : 0.0f); /* a NaN ends at 0 */
    /* ZYX Euler (the set-point's convention, NAME.h) -> unit quaternion */
    cr = cosf(0.5f * roll);
    sr = sinf(0.5f * roll);
    cp = cosf(0.5f * pitch);
    sp = sinf(0.5f * pitch);
    cy = cosf(0.5f * yaw);
    sy = sinf(0.5f * yaw);
    q[0] = cr * cp * cy + sr * sp * sy;
    q[1] = sr * cp * cy - cr * sp * sy;
    q[2] = cr * sp * cy + sr * cp * sy;
    q[3] = cr * cp * sy - sr * sp * cy;
    pygen_link_target[0] = q[0];
    pygen_link_target[1] = q[1];
    pygen_link_target[2] = q[2];
    pygen_link_target[3] = q[3];
    pygen_link_target[4] = t;
    (void)mavlink_msg_set_attitude_target_pack_status((uint8_t)PYGEN_MAV_SYSTEM_ID, (uint8_t)PYGEN_MAV_COMPONENT_ID,
                                                      &link_tx_status, &link_tx_msg, link_time_ms(),
                                                      (uint8_t)PYGEN_MAV_SYSTEM_ID, (uint8_t)PYGEN_MAV_AUTOPILOT_ID,
                                                      LINK_ATT_MASK, q, 0.0f, 0.0f, 0.0f, t);
    link_send();
}

__attribute__((weak)) void board_on_fault(int status)
{
    /* a status the step reports when it has given up or reset (FAULT 3,
     * STATE_RESET 4; docs/safety.md) or a firmware fault (negative) */
    if (((status >= 3) || (status < 0)) && (status != link_last_fault)) {
        link_text((uint8_t)MAV_SEVERITY_CRITICAL,
                  (status < 0) ? link_text_fatal : link_text_fault);
    }
    if (status < 0) {
        pygen_link_hw_flush(); /* pygen_fatal: interrupts are masked from here on */
    }
    link_last_fault = status;
}
