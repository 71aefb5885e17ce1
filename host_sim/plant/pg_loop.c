/* The sampled closed loop (the one loop every host simulation runs) and the
 * full-state-feedback controller the LQR baseline runs in it. */
#include <math.h>
#include <string.h>
#include "pg_plant.h"

#define PG_NS 10

/* One period of plant: RK4 over the period with force and f_env held.
 * Returns 0, or -1 when the state stops being finite. */
int pg_advance(const pg_plant_t *p, double *s, const double *force, const double *f_env,
               double h, int nsub)
{
    int i;
    pg_rk4(p, s, force, f_env, h, nsub);
    for (i = 0; i < PG_NS; ++i) {
        if (!isfinite(s[i])) {
            return -1;
        }
    }
    return 0;
}

/* What the sensors report of state s: y = s as it was `delay` periods ago.
 * line holds the last `delay` true states, oldest first (in/out). */
void pg_measure(const double *s, double *line, int delay, double *y)
{
    if (delay > 0) {
        memcpy(y, line, sizeof(double) * PG_NS);
        memmove(line, line + PG_NS, sizeof(double) * PG_NS * (size_t)(delay - 1));
        memcpy(line + PG_NS * (delay - 1), s, sizeof(double) * PG_NS);
    } else {
        memcpy(y, s, sizeof(double) * PG_NS);
    }
}

/* n controller periods. Row k of xs/es/us/st: plant state at k dt (before the
 * period), the error fed to the controller, its force (held until (k+1) dt)
 * and its status (>= 0, recorded: saturation and the like are information).
 * Returns the number of periods completed. *status is 0, or -1 when the plant
 * state stops being finite, or the controller's negative return (a failed
 * callback), which stops the run. */
int pg_run(const pg_plant_t *p, pg_ctrl_fn ctrl, void *ctx, double *s, double *line,
           int delay, int n, int nsub, double dt, const double *r, const double *f_env,
           const double *noise, double *xs, double *es, double *us, int *st, int *status)
{
    const double h = dt / (double)nsub;
    int k, i;
    *status = 0;
    for (k = 0; k < n; ++k) {
        double y[PG_NS], e[3], u[3];
        int code;
        pg_measure(s, line, delay, y);
        for (i = 0; i < 3; ++i) {
            e[i] = r[3 * k + i] - (y[5 + i] + noise[3 * k + i]);
            es[3 * k + i] = e[i];
        }
        for (i = 0; i < PG_NS; ++i) xs[PG_NS * k + i] = s[i];
        code = ctrl(ctx, e, y, u);
        if (code < 0) {
            *status = code;
            return k;
        }
        st[k] = code;
        for (i = 0; i < 3; ++i) us[3 * k + i] = u[i];
        if (pg_advance(p, s, u, f_env + 3 * k, h, nsub) != 0) {
            *status = -1;
            return k + 1;
        }
    }
    return n;
}

/* u = trim + K_v e - K_p y_p with K_v = K[:, vx vy vz] and y_p = the measured
 * [phi_L theta_L dphi_L dtheta_L]; each sum left to right, as the Python twin
 * host_sim.controllers.StateFeedbackController.step. Status 1: clamped. */
int pg_sf_ctrl(void *ctx, const double *e, const double *y, double *u)
{
    static const int vel[3] = {2, 3, 4};
    static const int pend[4] = {0, 1, 5, 6};
    static const int pend_state[4] = {3, 4, 8, 9};
    const pg_sf_ctx_t *c = (const pg_sf_ctx_t *)ctx;
    int i, j, clamped = 0;
    for (i = 0; i < 3; ++i) {
        const double *row = c->K + 7 * i;
        double kv = row[vel[0]] * e[0];
        double kp = row[pend[0]] * y[pend_state[0]];
        double v;
        for (j = 1; j < 3; ++j) kv += row[vel[j]] * e[j];
        for (j = 1; j < 4; ++j) kp += row[pend[j]] * y[pend_state[j]];
        v = (c->trim[i] + kv) - kp;
        if (c->clamp) {
            double w = v < c->u_min[i] ? c->u_min[i] : v;
            w = w > c->u_max[i] ? c->u_max[i] : w;
            if (w != v) clamped = 1;
            v = w;
        }
        u[i] = v;
    }
    return clamped;
}
