/* Host plant of the pygen simulator: the cable-suspended-load model, RK4, the sampled loop.
 *
 * Hand-written C for the host only (compiled with the strict flags of
 * host_sim.cffi_build); host_sim/plant_fast.py builds it with cffi and hands the
 * declarations between the cdef markers to cffi as they stand, so the Python side
 * and the C cannot drift.
 *
 * State s (PG_NS = 10): [x y z phi_L theta_L vx vy vz dphi_L dtheta_L], NED, SI units.
 * Vehicle state v (PG_NV = 5, quadrotor only): [roll pitch roll_rate pitch_rate thrust].
 */
#ifndef PG_PLANT_H
#define PG_PLANT_H

/* cdef begin */
/* What turns the controller's force into the force on the airframe. */
typedef struct {
    int kind;          /* 0: ideal (the force acts at once), 1: quadrotor */
    int order;         /* attitude loop: 1 (first-order lag) or 2 (second order) */
    double omega;      /* attitude bandwidth [rad/s] */
    double zeta;       /* attitude damping (order 2) */
    double motor_tau;  /* thrust lag [s]; 0: none */
    double yaw;        /* yaw, held at its set-point [rad] */
} pg_vehicle_t;

typedef struct {
    int kind;          /* 0: nonlinear Kane model, 1: linear A, B around trim */
    double m_c, m_L, L, g, d, xi;
    double A[100];     /* linear: 10 x 10, row-major */
    double B[30];      /* linear: 10 x 3, row-major */
    double trim[3];    /* linear: force [N] the model was linearised at */
    pg_vehicle_t vehicle;
} pg_plant_t;

/* Where a run is. The sensor samples the true state every hold_steps plant steps
 * (plant step h = dt / nsub), delay_steps old; the controller reads the latest
 * sample. line holds the states taken but not yet due, oldest first: line_len
 * of them (PG_NS each), at most line_cap = ceil(delay_steps / hold_steps). */
typedef struct {
    double s[10];      /* plant state */
    double v[5];       /* vehicle state */
    double held[10];   /* the latest sample (its velocity with the sensor noise) */
    double *line;
    int line_len;
    int line_cap;
    int delay_steps;
    int hold_steps;
    long long step;    /* plant steps since the start of the scenario */
} pg_sim_t;

/* Per-period signals (n x 3, row k = period k of this call) and the records. */
typedef struct {
    const double *r;             /* velocity reference */
    const double *f_env;         /* environmental force, held over the period */
    const double *noise;         /* added to the measured velocity at the controller */
    const double *sensor_noise;  /* per sample j = step / hold_steps of the scenario; NULL: none */
    double *xs;                  /* n x 10 plant state at the start of each period */
    double *es;                  /* n x 3 error fed to the controller */
    double *us;                  /* n x 3 its force */
    double *vs;                  /* n x 5 vehicle state at the start of each period */
    int *st;                     /* n statuses */
} pg_io_t;

/* Controller called once per period: e = r - v_meas (3), y = the measured plant
 * state (10: the held sample, as delayed as v_meas, without the scenario's noise),
 * u = total force (3, out).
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
void pg_vehicle_setpoint(const pg_vehicle_t *q, const double *force, double *sp);
void pg_vehicle_force(const pg_vehicle_t *q, const double *v, double *force);
void pg_vehicle_rk4(const pg_plant_t *p, double *s, double *v, const double *sp,
                    const double *f_env, double h);
void pg_sample(pg_sim_t *sim, const double *sensor_noise);
int pg_period(const pg_plant_t *p, pg_sim_t *sim, const double *force, const double *f_env,
              const double *sensor_noise, double dt, int nsub);
int pg_run(const pg_plant_t *p, pg_ctrl_fn ctrl, void *ctx, pg_sim_t *sim, const pg_io_t *io,
           int n, int nsub, double dt, int *status);
int pg_sf_ctrl(void *ctx, const double *e, const double *y, double *u);
/* cdef end */

#endif
