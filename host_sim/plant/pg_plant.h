/* Host plant of the pygen simulator: the cable-suspended-load model, RK4, the sampled loop.
 *
 * Hand-written C for the host only (compiled with the strict flags of
 * host_sim.cffi_build); host_sim/plant_fast.py builds it with cffi and hands the
 * declarations between the cdef markers to cffi as they stand, so the Python side
 * and the C cannot drift.
 *
 * State s (PG_NS = 10): [x y z phi_L theta_L vx vy vz dphi_L dtheta_L], NED, SI units.
 */
#ifndef PG_PLANT_H
#define PG_PLANT_H

/* cdef begin */
typedef struct {
    int kind;          /* 0: nonlinear Kane model, 1: linear A, B around trim */
    double m_c, m_L, L, g, d, xi;
    double A[100];     /* linear: 10 x 10, row-major */
    double B[30];      /* linear: 10 x 3, row-major */
    double trim[3];    /* linear: force [N] the model was linearised at */
} pg_plant_t;

/* Controller called once per period: e = r - v_meas (3), y = the measured plant
 * state (10, as delayed as v_meas, without the noise), u = total force (3, out).
 * Returns its status (>= 0, recorded) or a negative code that stops the run. */
typedef int (*pg_ctrl_fn)(void *ctx, const double *e, const double *y, double *u);

/* Full-state feedback u = trim + K_v e - K_p y_p, clamped to [u_min, u_max] when clamp. */
typedef struct {
    double K[21];      /* 3 x 7 on [phi_L theta_L vx vy vz dphi_L dtheta_L], row-major */
    double trim[3];
    double u_min[3];
    double u_max[3];
    int clamp;
} pg_sf_ctx_t;

void pg_derivative(const pg_plant_t *p, const double *s, const double *force,
                   const double *f_env, double *ds);
void pg_rk4(const pg_plant_t *p, double *s, const double *force, const double *f_env,
            double h, int nsub);
int pg_advance(const pg_plant_t *p, double *s, const double *force, const double *f_env,
               double h, int nsub);
void pg_measure(const double *s, double *line, int delay, double *y);
int pg_run(const pg_plant_t *p, pg_ctrl_fn ctrl, void *ctx, double *s, double *line,
           int delay, int n, int nsub, double dt, const double *r, const double *f_env,
           const double *noise, double *xs, double *es, double *us, int *st, int *status);
int pg_sf_ctrl(void *ctx, const double *e, const double *y, double *u);
/* cdef end */

#endif
