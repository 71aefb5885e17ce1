/* The flight stack's side of the MuJoCo quadrotor.
 *
 * MuJoCo's world is x north, y west, z up (NWU) and the body x forward, y left,
 * z up (FLU), so that its viewer shows the vehicle upright; pygen's controller
 * works in NED and the attitude controller, as flight stacks do, in FRD. Both
 * pairs differ by a half turn about x: (a, b, c) -> (a, -b, -c), and a
 * quaternion (w, x, y, z) -> (w, x, -y, -z).
 *
 * sensordata (the model's <sensor> block, in NWU / FLU):
 *   0-2 vehicle position, 3-6 vehicle quaternion, 7-9 vehicle velocity,
 *   10-12 body rates (gyro), 13-15 hook position, 16-18 hook velocity,
 *   19-21 load position, 22-24 load velocity.
 *
 * Per MuJoCo step: pg_mj_sense logs the vehicle velocity (NED) for the delayed
 * sensor and, at a controller period's first step, the period's record;
 * pg_mj_act (which ends the step) runs the attitude controller (quaternion error -> rate set-point,
 * P; rates -> torque, PI with D on the measured rate), mixes the collective
 * thrust and torques into four rotor thrusts (torque kept, collective shifted,
 * rotors within [0, rotor_max]) and sets the external forces: wind on the
 * vehicle, and the cable damping as a force on the load with its reaction at the
 * hook (c_load > 0). */
#include <math.h>
#include <string.h>
#include "pg_mujoco.h"

static void flip(const double *in, double *out)
{
    out[0] = in[0];
    out[1] = -in[1];
    out[2] = -in[2];
}

static double clamp(double v, double lo, double hi)
{
    return v < lo ? lo : (v > hi ? hi : v);
}

/* a * b (Hamilton, w first) */
static void qmul(const double *a, const double *b, double *o)
{
    o[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    o[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    o[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    o[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
}

void pg_mj_sense(pg_mj_t *c)
{
    const double *s = c->sensordata;
    int i;
    for (i = 0; i < PG_MJ_NSENS; ++i) {
        if (!isfinite(s[i])) c->bad = 1;
    }
    if (c->step < c->log_cap) flip(s + 7, c->vel_log + 3 * c->step);
    if (c->step % c->nsub == 0 && c->step / c->nsub < c->rec_cap) {
        double *r = c->rec + PG_MJ_NREC * (c->step / c->nsub);
        double rel[3], thrust = 0.0;
        flip(s + 0, r + 0);
        flip(s + 7, r + 3);
        r[6] = s[3];
        r[7] = s[4];
        r[8] = -s[5];
        r[9] = -s[6];
        flip(s + 10, r + 10);
        for (i = 0; i < 3; ++i) rel[i] = s[19 + i] - s[13 + i];
        flip(rel, r + 13);
        for (i = 0; i < 3; ++i) rel[i] = s[22 + i] - s[16 + i];
        flip(rel, r + 16);
        for (i = 0; i < 4; ++i) thrust += c->na == 4 ? c->act[i] : c->ctrl[i];
        r[19] = thrust;
    }
}

static void forces(pg_mj_t *c)
{
    const double *s = c->sensordata;
    double *fv = c->xfrc + 6 * c->vehicle_body, *fl = c->xfrc + 6 * c->load_body;
    double wind[3], f[3], r[3];
    int i;
    flip(c->f_env, wind);
    for (i = 0; i < 3; ++i) {
        f[i] = c->c_load > 0.0 ? -c->c_load * (s[22 + i] - s[16 + i]) : 0.0;
        fl[i] = f[i];
        fl[3 + i] = 0.0;
        fv[i] = wind[i] - f[i];
        r[i] = s[13 + i] - s[i];
    }
    /* the reaction -f acts at the hook: torque r x (-f) about the vehicle's centre of mass */
    fv[3] = -(r[1] * f[2] - r[2] * f[1]);
    fv[4] = -(r[2] * f[0] - r[0] * f[2]);
    fv[5] = -(r[0] * f[1] - r[1] * f[0]);
}

void pg_mj_act(pg_mj_t *c)
{
    const double *s = c->sensordata;
    const double hr = 0.5 * c->roll, hp = 0.5 * c->pitch;
    double q[4], qc[4], qsp[4], qe[4], w[3], tau[3], cmd[4], f[4], sign, hi, lo;
    int i, j;
    /* set-point: yaw 0, then pitch, then roll (ZYX), NED / FRD */
    qsp[0] = cos(hr) * cos(hp);
    qsp[1] = sin(hr) * cos(hp);
    qsp[2] = cos(hr) * sin(hp);
    qsp[3] = -sin(hr) * sin(hp);
    q[0] = s[3];
    q[1] = s[4];
    q[2] = -s[5];
    q[3] = -s[6];
    qc[0] = q[0];
    qc[1] = -q[1];
    qc[2] = -q[2];
    qc[3] = -q[3];
    qmul(qc, qsp, qe);
    sign = qe[0] < 0.0 ? -1.0 : 1.0;
    flip(s + 10, w);
    for (i = 0; i < 3; ++i) {
        const double rate_sp = clamp(c->k_att[i] * 2.0 * sign * qe[1 + i], -c->max_rate, c->max_rate);
        const double err = rate_sp - w[i];
        const double dw = c->started ? (w[i] - c->rate_prev[i]) / c->h : 0.0;
        const double lim = c->ki[i] > 0.0 ? c->int_limit[i] / c->ki[i] : 0.0;
        c->integ[i] = clamp(c->integ[i] + err * c->h, -lim, lim);
        tau[i] = c->inertia[i] * (c->kp[i] * err + c->ki[i] * c->integ[i] - c->kd[i] * dw);
        c->rate_prev[i] = w[i];
    }
    c->started = 1;
    /* mixer: the torque part first; when it spans more than the rotors can, scale it down */
    hi = -1e300;
    lo = 1e300;
    for (i = 0; i < 4; ++i) {
        const double *row = c->mixer_inv + 4 * i;
        cmd[i] = 0.0;
        for (j = 0; j < 3; ++j) cmd[i] += row[1 + j] * tau[j];
        hi = cmd[i] > hi ? cmd[i] : hi;
        lo = cmd[i] < lo ? cmd[i] : lo;
    }
    if (hi - lo > c->rotor_max) {
        const double k = c->rotor_max / (hi - lo);
        for (i = 0; i < 4; ++i) cmd[i] *= k;
        hi *= k;
        lo *= k;
    }
    {
        /* then the collective (the X layout shares it equally), shifted so that every
         * rotor stays within [0, rotor_max] */
        double base = c->mixer_inv[0] * c->thrust;
        if (base + hi > c->rotor_max) base = c->rotor_max - hi;
        if (base + lo < 0.0) base = -lo;
        for (i = 0; i < 4; ++i) {
            f[i] = clamp(base + cmd[i], 0.0, c->rotor_max);
            c->ctrl[i] = f[i];
        }
    }
    forces(c);
    c->step += 1;
}

void pg_mj_substep(pg_mj_t *c)
{
    pg_mj_sense(c);
    pg_mj_act(c);
}
