/* pygen.core.model.state_derivative in closed form, a linear 10-state model, and RK4.
 *
 * The closed form uses the block structure of the mass matrix. With m = m_c + m_L and
 * the cable Jacobian J (3x2), the Schur complement of the translational block m I is
 * S = Mpp - (m_L^2 / m) J^T J; because J^T J = L^2 diag(cos^2 theta, 1), S is diagonal:
 * S = diag(L^2 m_L (m_c/m) cos^2 theta + xi sin^2 theta, L^2 m_L m_c / m). Then
 * a_p = S^-1 (rhs_p - (m_L/m) J^T rhs_t) and a_t = (rhs_t - m_L J a_p) / m.
 */
#include <math.h>
#include "pg_plant.h"

/* s = [x y z phi theta vx vy vz dphi dtheta]. */
static void nonlinear(const pg_plant_t *p, const double *s, const double *force,
                      const double *f_env, double *ds)
{
    const double phi = s[3], th = s[4], dphi = s[8], dth = s[9];
    const double sp = sin(phi), cp = cos(phi), st = sin(th), ct = cos(th);
    const double L = p->L, mL = p->m_L, m = p->m_c + p->m_L;
    const double k = p->xi - L * L * mL;
    const double s2t = sin(2.0 * th);
    const double lgm = L * p->g * mL;
    double rt[3], rp[2], ap[2], jtr[2], ja[3];
    int i;

    /* rhs = -C nu - G - D nu + tau + tau_a */
    rt[0] = -(mL * L * (-st * dth * dth));
    rt[1] = -(mL * L * (sp * ct * dphi * dphi + 2.0 * cp * st * dphi * dth + sp * ct * dth * dth));
    rt[2] = -(mL * L * (-cp * ct * dphi * dphi + 2.0 * sp * st * dphi * dth - cp * ct * dth * dth))
            + p->g * m;
    rp[0] = -(k * s2t * dphi * dth) - lgm * sp * ct - p->d * dphi;
    rp[1] = -(-0.5 * k * s2t * dphi * dphi) - lgm * cp * st - p->d * dth;
    for (i = 0; i < 3; ++i) {
        rt[i] += force[i] + f_env[i];
    }
    /* Schur complement of m I: S = Mpp - (mL^2/m) J^T J, diagonal since J^T J = L^2 diag(ct^2, 1) */
    jtr[0] = L * (-cp * ct * rt[1] - sp * ct * rt[2]);
    jtr[1] = L * (ct * rt[0] + sp * st * rt[1] - cp * st * rt[2]);
    ap[0] = (rp[0] - (mL / m) * jtr[0]) / (L * L * mL * (p->m_c / m) * ct * ct + p->xi * st * st);
    ap[1] = (rp[1] - (mL / m) * jtr[1]) / (L * L * mL * (p->m_c / m));
    ja[0] = L * (ct * ap[1]);
    ja[1] = L * (-cp * ct * ap[0] + sp * st * ap[1]);
    ja[2] = L * (-sp * ct * ap[0] - cp * st * ap[1]);
    for (i = 0; i < 5; ++i) {
        ds[i] = s[5 + i];
    }
    for (i = 0; i < 3; ++i) {
        ds[5 + i] = (rt[i] - mL * ja[i]) / m;
    }
    ds[8] = ap[0];
    ds[9] = ap[1];
}

/* ds = A s + B (F - trim + f_e). */
static void linear(const pg_plant_t *p, const double *s, const double *force,
                   const double *f_env, double *ds)
{
    double du[3];
    int i, j;
    for (j = 0; j < 3; ++j) {
        du[j] = force[j] - p->trim[j] + f_env[j];
    }
    for (i = 0; i < 10; ++i) {
        double acc = 0.0;
        for (j = 0; j < 10; ++j) {
            acc += p->A[10 * i + j] * s[j];
        }
        for (j = 0; j < 3; ++j) {
            acc += p->B[3 * i + j] * du[j];
        }
        ds[i] = acc;
    }
}

void pg_derivative(const pg_plant_t *p, const double *s, const double *force,
                   const double *f_env, double *ds)
{
    if (p->kind == 0) {
        nonlinear(p, s, force, f_env, ds);
    } else {
        linear(p, s, force, f_env, ds);
    }
}

/* nsub classical RK4 steps of size h with force and f_env held. */
void pg_rk4(const pg_plant_t *p, double *s, const double *force, const double *f_env,
            double h, int nsub)
{
    double k1[10], k2[10], k3[10], k4[10], tmp[10];
    int n, i;
    for (n = 0; n < nsub; ++n) {
        pg_derivative(p, s, force, f_env, k1);
        for (i = 0; i < 10; ++i) tmp[i] = s[i] + 0.5 * h * k1[i];
        pg_derivative(p, tmp, force, f_env, k2);
        for (i = 0; i < 10; ++i) tmp[i] = s[i] + 0.5 * h * k2[i];
        pg_derivative(p, tmp, force, f_env, k3);
        for (i = 0; i < 10; ++i) tmp[i] = s[i] + h * k3[i];
        pg_derivative(p, tmp, force, f_env, k4);
        for (i = 0; i < 10; ++i) {
            s[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
}
