/* The sampled closed loop (the one loop every host simulation runs), its sensor, and
 * the full-state-feedback controller the LQR baseline runs in it. */
#include <math.h>
#include <string.h>
#include "pg_plant.h"

#define PG_NS 10
#define PG_NV 5

/* The sensor at plant step sim->step: at a sample instant (every hold_steps) the
 * state taken delay_steps ago becomes the held measurement, plus the sample's
 * sensor noise on the velocity; at a take instant (delay_steps before a sample
 * instant) the true state joins the line. A sample is taken before a state is
 * added, so with no delay the sample is the state now. */
void pg_sample(pg_sim_t *sim, const double *sensor_noise)
{
    const long long m = sim->step, hold = sim->hold_steps;
    int i;
    if (m % hold == 0) {
        if (sim->delay_steps > 0 && sim->line_len > 0) {
            memcpy(sim->held, sim->line, sizeof(double) * PG_NS);
            memmove(sim->line, sim->line + PG_NS, sizeof(double) * PG_NS * (size_t)(sim->line_len - 1));
            sim->line_len -= 1;
        } else if (sim->delay_steps == 0) {
            memcpy(sim->held, sim->s, sizeof(double) * PG_NS);
        }
        if (sensor_noise != NULL) {
            for (i = 0; i < 3; ++i) sim->held[5 + i] += sensor_noise[3 * (m / hold) + i];
        }
    }
    if (sim->delay_steps > 0 && (m + sim->delay_steps) % hold == 0 && sim->line_len < sim->line_cap) {
        memcpy(sim->line + PG_NS * sim->line_len, sim->s, sizeof(double) * PG_NS);
        sim->line_len += 1;
    }
}

/* One controller period of plant (and vehicle) under the held force, the sensor
 * run at every plant step inside it (the caller runs it at the period's start).
 * Returns 0, or -1 when the state stops being finite. */
int pg_period(const pg_plant_t *p, pg_sim_t *sim, const double *force, const double *f_env,
              const double *sensor_noise, double dt, int nsub)
{
    const double h = dt / (double)nsub;
    double sp[3];
    int i;
    if (p->vehicle.kind != 0) {
        pg_vehicle_setpoint(&p->vehicle, force, sp);
        if (!(p->vehicle.motor_tau > 0.0)) {
            sim->v[4] = sp[2];
        }
    }
    for (i = 0; i < nsub; ++i) {
        if (p->vehicle.kind == 0) {
            pg_rk4(p, sim->s, force, f_env, h, 1);
        } else {
            pg_vehicle_rk4(p, sim->s, sim->v, sp, f_env, h);
        }
        sim->step += 1;
        if (i < nsub - 1) {
            pg_sample(sim, sensor_noise);
        }
    }
    for (i = 0; i < PG_NS; ++i) {
        if (!isfinite(sim->s[i])) return -1;
    }
    for (i = 0; i < PG_NV; ++i) {
        if (!isfinite(sim->v[i])) return -1;
    }
    return 0;
}

/* n controller periods. Row k of the records: plant and vehicle state at k dt
 * (before the period), the error fed to the controller, its force (held until
 * (k+1) dt) and its status (>= 0, recorded: saturation and the like are
 * information). Returns the number of periods completed. *status is 0, or -1
 * when the state stops being finite, or the controller's negative return (a
 * failed callback), which stops the run. */
int pg_run(const pg_plant_t *p, pg_ctrl_fn ctrl, void *ctx, pg_sim_t *sim, const pg_io_t *io,
           int n, int nsub, double dt, int *status)
{
    int k, i;
    *status = 0;
    for (k = 0; k < n; ++k) {
        double e[3], u[3];
        int code;
        pg_sample(sim, io->sensor_noise);
        for (i = 0; i < 3; ++i) {
            e[i] = io->r[3 * k + i] - (sim->held[5 + i] + io->noise[3 * k + i]);
            io->es[3 * k + i] = e[i];
        }
        for (i = 0; i < PG_NS; ++i) io->xs[PG_NS * k + i] = sim->s[i];
        for (i = 0; i < PG_NV; ++i) io->vs[PG_NV * k + i] = sim->v[i];
        code = ctrl(ctx, e, sim->held, u);
        if (code < 0) {
            *status = code;
            return k;
        }
        io->st[k] = code;
        for (i = 0; i < 3; ++i) io->us[3 * k + i] = u[i];
        if (pg_period(p, sim, u, io->f_env + 3 * k, io->sensor_noise, dt, nsub) != 0) {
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
