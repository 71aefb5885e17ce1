/* The quadrotor between the controller's force and the airframe.
 *
 * The force F (NED, world frame, trim included) becomes a collective thrust
 * T = |F| along the body's -z axis and a roll/pitch set-point that points that
 * axis along -F (yaw held at its set-point psi, so the yaw loop is idle). An
 * attitude loop tilts the body towards the set-point, either as a first-order
 * lag (d phi = omega (phi_sp - phi)) or as a second-order one
 * (d^2 phi = omega^2 (phi_sp - phi) - 2 zeta omega d phi); the motors lag the
 * thrust by motor_tau (first order; 0: at once). The force on the airframe is
 * -T R(psi, theta, phi) e_z with the vehicle's actual roll, pitch and thrust.
 *
 * Euler angles Z-Y-X (yaw, pitch, roll): the body z axis in the yaw frame is
 * [cos(phi) sin(theta), -sin(phi), cos(phi) cos(theta)].
 */
#include <math.h>
#include "pg_plant.h"

#define PG_NS 10
#define PG_NV 5

/* sp = [roll, pitch, thrust] set-point for the force F. */
void pg_vehicle_setpoint(const pg_vehicle_t *q, const double *force, double *sp)
{
    const double cy = cos(q->yaw), sy = sin(q->yaw);
    const double fx = cy * force[0] + sy * force[1];   /* in the yaw frame */
    const double fy = -sy * force[0] + cy * force[1];
    const double t = sqrt(force[0] * force[0] + force[1] * force[1] + force[2] * force[2]);
    if (t > 0.0) {
        double s = fy / t;
        s = s > 1.0 ? 1.0 : (s < -1.0 ? -1.0 : s);
        sp[0] = asin(s);
        sp[1] = atan2(-fx, -force[2]);
    } else {
        sp[0] = 0.0;
        sp[1] = 0.0;
    }
    sp[2] = t;
}

/* Force on the airframe from the vehicle state v = [roll pitch roll_rate pitch_rate thrust]. */
void pg_vehicle_force(const pg_vehicle_t *q, const double *v, double *force)
{
    const double cr = cos(v[0]), sr = sin(v[0]), cp = cos(v[1]), sp = sin(v[1]);
    const double cy = cos(q->yaw), sy = sin(q->yaw);
    const double bx = cr * sp, by = -sr;
    force[0] = -v[4] * (cy * bx - sy * by);
    force[1] = -v[4] * (sy * bx + cy * by);
    force[2] = -v[4] * (cr * cp);
}

static void vehicle_derivative(const pg_vehicle_t *q, const double *v, const double *sp, double *dv)
{
    int i;
    for (i = 0; i < 2; ++i) {
        if (q->order == 1) {
            dv[i] = q->omega * (sp[i] - v[i]);
            dv[2 + i] = 0.0;
        } else {
            dv[i] = v[2 + i];
            dv[2 + i] = q->omega * q->omega * (sp[i] - v[i]) - 2.0 * q->zeta * q->omega * v[2 + i];
        }
    }
    dv[4] = q->motor_tau > 0.0 ? (sp[2] - v[4]) / q->motor_tau : 0.0;
}

static void derivative(const pg_plant_t *p, const double *s, const double *v, const double *sp,
                       const double *f_env, double *ds, double *dv)
{
    double force[3];
    pg_vehicle_force(&p->vehicle, v, force);
    pg_derivative(p, s, force, f_env, ds);
    vehicle_derivative(&p->vehicle, v, sp, dv);
}

/* One classical RK4 step of size h of plant and vehicle together, set-point and f_env held. */
void pg_vehicle_rk4(const pg_plant_t *p, double *s, double *v, const double *sp,
                    const double *f_env, double h)
{
    double ks[4][PG_NS], kv[4][PG_NV], ts[PG_NS], tv[PG_NV];
    static const double frac[3] = {0.5, 0.5, 1.0};
    int stage, i;
    derivative(p, s, v, sp, f_env, ks[0], kv[0]);
    for (stage = 1; stage < 4; ++stage) {
        for (i = 0; i < PG_NS; ++i) ts[i] = s[i] + frac[stage - 1] * h * ks[stage - 1][i];
        for (i = 0; i < PG_NV; ++i) tv[i] = v[i] + frac[stage - 1] * h * kv[stage - 1][i];
        derivative(p, ts, tv, sp, f_env, ks[stage], kv[stage]);
    }
    for (i = 0; i < PG_NS; ++i) {
        s[i] += (h / 6.0) * (ks[0][i] + 2.0 * ks[1][i] + 2.0 * ks[2][i] + ks[3][i]);
    }
    for (i = 0; i < PG_NV; ++i) {
        v[i] += (h / 6.0) * (kv[0][i] + 2.0 * kv[1][i] + 2.0 * kv[2][i] + kv[3][i]);
    }
}
