/* The flight stack's side of the MuJoCo quadrotor (pg_mujoco.c): attitude and rate
 * control, mixer, cable damping force pair and wind, run once per MuJoCo step between
 * mj_step1 and mj_step2 on the buffers of the model's mjData. */
#ifndef PG_MUJOCO_H
#define PG_MUJOCO_H

/* cdef begin */
#define PG_MJ_NSENS 25
#define PG_MJ_NREC 20
typedef struct {
    /* the mjData buffers (sensordata holds PG_MJ_NSENS values, see pg_mujoco.c) */
    const double *sensordata;
    const double *act;
    double *ctrl;
    double *xfrc;
    int na;
    int vehicle_body;
    int load_body;
    /* gains (body axes x, y, z of FRD) */
    double k_att[3];
    double kp[3];
    double ki[3];
    double kd[3];
    double inertia[3];
    double int_limit[3];
    double max_rate;
    double mixer_inv[16];   /* row-major, rotor i = row i, columns [T, tau_x, tau_y, tau_z] */
    double rotor_max;
    double h;               /* MuJoCo time step [s] */
    double c_load;          /* damping force coefficient [N s/m]; 0: none */
    /* set-point, held over a controller period */
    double thrust;
    double roll;
    double pitch;
    double f_env[3];        /* NED, on the vehicle's centre of mass */
    /* controller state */
    double integ[3];
    double rate_prev[3];
    int started;
    /* records */
    long long step;
    int nsub;
    double *vel_log;        /* 3 per MuJoCo step: vehicle velocity, NED */
    long long log_cap;
    double *rec;            /* PG_MJ_NREC per controller period */
    long long rec_cap;
    int bad;
} pg_mj_t;

void pg_mj_sense(pg_mj_t *c);
void pg_mj_act(pg_mj_t *c);
void pg_mj_substep(pg_mj_t *c);
/* cdef end */

#endif
