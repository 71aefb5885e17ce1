/*
 * main.c - the pygen controller main loop, shared by every target.
 *
 * Build-time configuration (the pygen.firmware module passes all of these):
 *   -DPYGEN_NAME=hinf             controller name (C identifier)
 *   -DPYGEN_NAME_UPPER=HINF       the same name upper-cased (macro prefix)
 *   -DPYGEN_HEADER="hinf.h"       optional; default is "<PYGEN_NAME>.h"
 *   -DPYGEN_TIMER_CLOCK_HZ=...    input clock of the target's tick timer
 *   -DPYGEN_TIMER_COUNTS=...      optional; timer cycles per controller
 *                                 tick.  Default: the timer clock times
 *                                 the controller's sample time NAME_DT.
 *
 * Timing model.  The target's timer interrupt calls pygen_on_tick() once
 * per controller period; it only counts.  The thread-mode loop below waits
 * for a new tick, then runs one controller tick: read the velocity and the
 * reference, form e = r - v, call NAME_step once, write the force.  When
 * the controller was generated with its reference shaper (the header defines
 * PYGEN_CONTROLLER_HAS_TRACK), the loop calls NAME_track(r, v) instead: the
 * shaper filters the reference and adds its feed-forward force.  Then,
 * when the controller has NAME_force_to_setpoint (a float32 force
 * controller; the q31 build has none), read the yaw and write the thrust
 * and roll/pitch set-points for the attitude loop.
 *
 * Overruns.  A tick is an overrun when it arrives while the previous tick
 * has not been fully served: the step or a board hook is still running, or
 * the thread has not yet picked the previous tick up.  The interrupt
 * handler detects this and increments pygen_overrun_count, so every late
 * or skipped tick is counted exactly once.  After an overrun the loop runs
 * one step for the newest tick; skipped ticks are not replayed.
 */
#include <stdint.h>

#include "board.h"
#include "link.h"
#include "port.h"

#ifndef PYGEN_NAME
#error "define PYGEN_NAME, the controller name, e.g. -DPYGEN_NAME=hinf"
#endif
#ifndef PYGEN_NAME_UPPER
#error "define PYGEN_NAME_UPPER, the upper-cased name, e.g. -DPYGEN_NAME_UPPER=HINF"
#endif

#define PYGEN_CAT_(a, b) a##b
#define PYGEN_CAT(a, b) PYGEN_CAT_(a, b)
#define PYGEN_STR_(x) #x
#define PYGEN_STR(x) PYGEN_STR_(x)
/* PYGEN_FN(_step) -> hinf_step, PYGEN_MACRO(_NE) -> HINF_NE */
#define PYGEN_FN(suffix) PYGEN_CAT(PYGEN_NAME, suffix)
#define PYGEN_MACRO(suffix) PYGEN_CAT(PYGEN_NAME_UPPER, suffix)

#ifdef PYGEN_HEADER
#include PYGEN_HEADER
#else
#include PYGEN_STR(PYGEN_NAME.h)
#endif

#define PYGEN_NE PYGEN_MACRO(_NE)
#define PYGEN_NU PYGEN_MACRO(_NU)
#define PYGEN_OK PYGEN_MACRO(_OK)
/* 1 when the header declares NAME_force_to_setpoint (an undefined macro is 0 in #if). */
#define PYGEN_HAS_SETPOINT PYGEN_MACRO(_HAS_FORCE_TO_SETPOINT)

typedef PYGEN_FN(_state_t) pygen_ctrl_state_t;
typedef PYGEN_FN(_status_t) pygen_ctrl_status_t;

/* The board hooks move 3-vectors, so the controller must be 3-in/3-out.
 * (C99 has no _Static_assert; a negative array size stops the build.) */
typedef char pygen_check_ne_is_3[(PYGEN_NE == 3) ? 1 : -1];
typedef char pygen_check_nu_is_3[(PYGEN_NU == 3) ? 1 : -1];

#ifndef PYGEN_TIMER_COUNTS
#ifndef PYGEN_TIMER_CLOCK_HZ
#error "define PYGEN_TIMER_CLOCK_HZ (tick timer input clock) or PYGEN_TIMER_COUNTS"
#endif
#define PYGEN_TIMER_COUNTS \
    ((uint32_t)((float)(PYGEN_TIMER_CLOCK_HZ) * PYGEN_MACRO(_DT) + 0.5f))
#endif

const uint32_t pygen_tick_period_counts = PYGEN_TIMER_COUNTS;
volatile uint32_t pygen_tick_count;
volatile uint32_t pygen_step_count;
volatile uint32_t pygen_overrun_count;
volatile uint32_t pygen_fault_count;
volatile int32_t pygen_last_status;
volatile uint32_t pygen_clock_fault;

/* Tick number most recently taken by the thread (board.h), and "a tick is
 * being served" flag.  Written only by the thread; read by the interrupt. */
volatile uint32_t pygen_served_tick;
static volatile uint32_t pygen_busy;

#ifdef PYGEN_CONTROLLER_HAS_TRACK
static PYGEN_FN(_track_t) pygen_track_state;
#else
static pygen_ctrl_state_t pygen_ctrl_state;
#endif

int pygen_service_tick(void);
void pygen_start(void);

/* The controller in its initial state (at boot and on a PYGEN_MODE_RESET). */
static void pygen_controller_init(void)
{
#ifdef PYGEN_CONTROLLER_HAS_TRACK
    PYGEN_FN(_track_init)(&pygen_track_state);
#else
    PYGEN_FN(_init)(&pygen_ctrl_state);
#endif
}

/* ---- tick interrupt side ---------------------------------------------- */

void pygen_on_tick(void)
{
    uint32_t t = pygen_tick_count + 1u;

    pygen_tick_count = t;
    /* (t - served) > 1: the previous tick was never picked up. */
    if ((pygen_busy != 0u) || ((t - pygen_served_tick) > 1u)) {
        pygen_overrun_count = pygen_overrun_count + 1u;
    }
}

/* ---- thread side ------------------------------------------------------ */

/* Run one controller tick if a tick is pending.  Returns 1 if a step ran,
 * 0 if no tick was pending. */
int pygen_service_tick(void)
{
    float v[3];
    float r[3];
    float e[PYGEN_NE];
    unsigned i;
    float u[PYGEN_NU];
    uint32_t mode;
    pygen_ctrl_status_t status;

    /* Check and claim the pending tick with interrupts masked, so that an
     * interrupt between the two never sees a stale "idle". */
    pygen_port_irq_disable();
    if (pygen_tick_count == pygen_served_tick) {
        pygen_port_irq_enable();
        return 0;
    }
    pygen_busy = 1u;
    pygen_served_tick = pygen_tick_count;
    pygen_port_irq_enable();

    board_read_velocity(v);
    board_read_reference(r);
    mode = board_read_mode();
    if ((mode & PYGEN_MODE_RESET) != 0u) {
        pygen_controller_init();
    }
#ifdef PYGEN_CONTROLLER_HAS_TRACK
    if ((mode & PYGEN_MODE_NO_SHAPER) != 0u) {
        for (i = 0u; i < 3u; ++i) {
            e[i] = r[i] - v[i];
        }
        status = PYGEN_FN(_step)(&pygen_track_state.ctl, e, u); /* the feedback controller alone */
    } else {
        status = PYGEN_FN(_track)(&pygen_track_state, r, v, u);
    }
#else
    for (i = 0u; i < 3u; ++i) {
        e[i] = r[i] - v[i];
    }
    status = PYGEN_FN(_step)(&pygen_ctrl_state, e, u);
#endif
    pygen_step_count = pygen_step_count + 1u;
    pygen_last_status = (int32_t)status;
    if (status != PYGEN_OK) {
        pygen_fault_count = pygen_fault_count + 1u;
        board_on_fault((int)status);
    }
    board_write_force(u);
#if PYGEN_HAS_SETPOINT
    {
        float thrust;
        float roll;
        float pitch;
        /* its status is the set-point's own (SATURATED: tilt or thrust limited);
         * the outputs are valid set-points whatever it is */
        (void)PYGEN_FN(_force_to_setpoint)(u, board_read_yaw(), &thrust, &roll, &pitch);
        board_write_attitude(thrust, roll, pitch);
    }
#endif

    pygen_busy = 0u;
    return 1;
}

/* Unrecoverable: tell the board, then stop with interrupts masked. */
void pygen_fatal(int code)
{
    pygen_port_irq_disable();
    board_on_fault(code);
    for (;;) {
    }
}

/* Everything before the loop: board, controller, tick timer, interrupts on.
 * (A host test harness calls it and then drives pygen_on_tick() and
 * pygen_service_tick() itself.) */
void pygen_start(void)
{
    board_init();
    pygen_controller_init();
#if PYGEN_HAS_SETPOINT
    {
        float hover;
        float roll;
        float pitch;
        const float nan_force[3] = {__builtin_nanf(""), 0.0f, 0.0f};
        /* a NaN force gives the safe set-point: level at the hover thrust (NAME.h) */
        (void)PYGEN_FN(_force_to_setpoint)(nan_force, 0.0f, &hover, &roll, &pitch);
        board_set_hover_thrust(hover);
    }
#endif
    if (pygen_port_start_tick(PYGEN_TIMER_COUNTS) != 0) {
        pygen_fatal(PYGEN_FAULT_TICK_CONFIG);
    }
    pygen_port_irq_enable();
}

int main(void)
{
    pygen_start();
    for (;;) {
        /* Sleep until a new tick.  Interrupts are masked around the test
         * so a tick cannot slip in between the test and the wait; the
         * port's wait returns on a pending interrupt even when masked. */
        pygen_port_irq_disable();
        while (pygen_tick_count == pygen_served_tick) {
            pygen_port_wait();
            pygen_port_irq_enable();
            pygen_port_irq_disable();
        }
        pygen_port_irq_enable();
        (void)pygen_service_tick();
    }
}
