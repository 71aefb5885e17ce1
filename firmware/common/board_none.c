/*
 * board_none.c - board hooks that do nothing: an image with no board link
 * (velocity and reference 0, outputs dropped).  pygen links it in place of
 * board_link.c only to measure what the MAVLink board link costs
 * (python -m pygen.toolchain.link_size); it is also the smallest start for
 * a board source of your own.  The UART driver's interrupt still calls the
 * ring functions, so they are here too (receive drops every byte, transmit
 * has nothing to send).
 */
#include <stdint.h>

#include "board.h"
#include "link.h"

void pygen_link_ring_put(uint8_t byte)
{
    (void)byte;
}

uint32_t pygen_link_ring_take(uint8_t *p, uint32_t cap)
{
    (void)p;
    (void)cap;
    return 0u;
}

uint32_t pygen_link_tx_take(uint8_t *p, uint32_t cap)
{
    (void)p;
    (void)cap;
    return 0u;
}

void board_init(void)
{
}

void board_read_velocity(float v[3])
{
    v[0] = 0.0f;
    v[1] = 0.0f;
    v[2] = 0.0f;
}

void board_read_reference(float r[3])
{
    r[0] = 0.0f;
    r[1] = 0.0f;
    r[2] = 0.0f;
}

uint32_t board_read_mode(void)
{
    return 0u;
}

void board_set_hover_thrust(float thrust)
{
    (void)thrust;
}

void board_write_force(const float f[3])
{
    (void)f;
}

float board_read_yaw(void)
{
    return 0.0f;
}

void board_write_attitude(float thrust, float roll, float pitch)
{
    (void)thrust;
    (void)roll;
    (void)pitch;
}

void board_on_fault(int status)
{
    (void)status;
}
