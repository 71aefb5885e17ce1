/* pg_ctrl_fn for a generated controller: e double -> float32, NAME_step, u float32 -> double.
 *
 * "pg_controller.h" is written per controller by host_sim/plant_fast.py: it includes
 * the generated NAME.h and names its types and sizes pg_state_t, pg_status_t, PG_NE
 * and PG_NU, so this file stays the same for every controller. */
#include <stdint.h>
#include "pg_controller.h"
#include "pg_adapter.h"

typedef pg_status_t (*pg_step_fn)(pg_state_t *s, const float *e, float *u);

int pg_f32_ctrl(void *ctx, const double *e, const double *y, double *u)
{
    const pg_f32_ctx_t *c = (const pg_f32_ctx_t *)ctx;
    pg_step_fn step = (pg_step_fn)c->step;
    float ef[PG_NE], uf[PG_NU];
    int i, status;
    (void)y; /* output feedback: only the error */
    for (i = 0; i < PG_NE; ++i) ef[i] = (float)e[i];
    status = (int)step((pg_state_t *)c->state, ef, uf);
    for (i = 0; i < PG_NU; ++i) u[i] = (double)uf[i];
    return status;
}
