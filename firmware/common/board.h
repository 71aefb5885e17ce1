/*
 * board.h - board hooks called by the pygen firmware main loop.
 *
 * firmware/common/main.c calls these functions.  firmware/common/
 * board_link.c defines each one as a weak symbol that speaks MAVLink 2
 * on the UART (link.h; velocity and reference in, attitude target and status
 * out; firmware/README.md), so an image runs with a companion computer
 * and no board code.  To connect your own sensors and actuators, link a
 * board source file that defines the hooks you need as ordinary (strong)
 * functions with exactly these prototypes.  The linker then uses your
 * definitions in place of the weak ones (define board_init too if the
 * UART must stay unused).
 *
 * Call order:
 *   board_init()                        once, before the controller is
 *                                       initialised and before the tick
 *                                       timer starts (interrupts are off)
 *   board_set_hover_thrust(t)           once after it, float32 builds with
 *                                       NAME_force_to_setpoint: the hover
 *                                       thrust, N (its safe set-point)
 *   per controller tick, in thread mode (not in the interrupt):
 *     board_read_velocity(v)            measured velocity, m/s, NED
 *     board_read_reference(r)           reference velocity, m/s, NED
 *     board_read_mode()                 PYGEN_MODE_* bits (link.h): RESET
 *                                       re-initialises the controller
 *                                       before this step, NO_SHAPER runs
 *                                       NAME_step without the reference
 *                                       shaper (shaper builds only)
 *     NAME_step(e = r - v) -> u
 *     board_on_fault(status)            only if NAME_step did not return
 *                                       NAME_OK; called BEFORE the force
 *                                       is written so the board can latch
 *                                       a failsafe
 *     board_write_force(u)              total force command, N, NED
 *                                       (hover trim included)
 *   and, when the controller has NAME_force_to_setpoint (float32 builds):
 *     board_read_yaw()                  current yaw, rad (heading of the
 *                                       body x axis from north)
 *     NAME_force_to_setpoint(u, yaw)    -> thrust, roll, pitch
 *     board_write_attitude(thrust, roll, pitch)
 *                                       collective thrust, N, and the
 *                                       roll/pitch set-points, rad (ZYX
 *                                       Euler, body z down; see NAME.h)
 *                                       for the attitude loop
 *
 * board_on_fault() also receives the negative PYGEN_FAULT_* codes below.
 * After a negative code the firmware stops: it never returns to the loop.
 *
 * Every hook runs inside the controller's time budget.  Time spent in the
 * hooks counts toward overruns (see pygen_overrun_count in main.c).
 */
#ifndef PYGEN_BOARD_H
#define PYGEN_BOARD_H

#include <stdint.h>

/* Fault codes that are not controller status values.  The controller's
 * status values are non-negative enum constants, so the two sets never
 * overlap. */
#define PYGEN_FAULT_TICK_CONFIG (-1) /* timer cannot produce the tick rate */
#define PYGEN_FAULT_EXCEPTION   (-2) /* CPU fault / unexpected exception  */

/* Clock faults, bits of pygen_clock_fault.  The startup code sets them
 * when a bounded wait on a ready bit timed out and the part fell back to
 * its internal oscillator (see firmware/README.md for the tick period
 * that results). */
#define PYGEN_CLOCK_FAULT_OSC    (1u << 0) /* crystal oscillator did not start */
#define PYGEN_CLOCK_FAULT_PLL    (1u << 1) /* PLL did not lock */
#define PYGEN_CLOCK_FAULT_SWITCH (1u << 2) /* switch to the PLL not confirmed */

void board_init(void);
void board_read_velocity(float v[3]);
void board_read_reference(float r[3]);
uint32_t board_read_mode(void);
void board_set_hover_thrust(float thrust);
void board_write_force(const float f[3]);
float board_read_yaw(void);
void board_write_attitude(float thrust, float roll, float pitch);
void board_on_fault(int status);

/* Counters kept by main.c, readable by a debugger or by board code.
 *   pygen_tick_count    timer ticks since the tick timer started
 *   pygen_served_tick   tick number the thread took last (the one being
 *                       or last served)
 *   pygen_step_count    controller steps executed
 *   pygen_overrun_count ticks that arrived while the previous tick was
 *                       still unserved (step or hooks still running, or
 *                       not yet started); each late or skipped tick
 *                       counts exactly once
 *   pygen_fault_count   steps that returned a status other than NAME_OK
 *   pygen_last_status   status returned by the most recent step
 *   pygen_clock_fault   PYGEN_CLOCK_FAULT_* bits set by the startup code
 *                       (0: the clock tree came up as planned)
 */
extern const uint32_t pygen_tick_period_counts; /* timer counts per tick */
extern volatile uint32_t pygen_tick_count;
extern volatile uint32_t pygen_served_tick;
extern volatile uint32_t pygen_step_count;
extern volatile uint32_t pygen_overrun_count;
extern volatile uint32_t pygen_fault_count;
extern volatile int32_t pygen_last_status;
extern volatile uint32_t pygen_clock_fault;

#endif /* PYGEN_BOARD_H */
