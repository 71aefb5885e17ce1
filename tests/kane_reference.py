"""Independent Kane's-method derivation of the UAV + suspended-payload plant.

Built with ``sympy.physics.mechanics.KanesMethod`` from first principles
(particles, a rigid body, loads), sharing no code with ``pygen.core.model``.
Used only as a reference by ``tests/test_model_sympy.py``.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import sympy as sm
import sympy.physics.mechanics as me


@lru_cache(maxsize=1)
def derive():
    """Return ``(mass_fn, forcing_fn)``, numeric callables of
    ``(q[5], u[5], params[6], F[3], fe[3])`` with params = (m_c, m_L, L, g, d, xi).
    """
    x, y, z, ph, th = me.dynamicsymbols("x y z phi_L theta_L")
    vx, vy, vz, wph, wth = me.dynamicsymbols("v_x v_y v_z w_phi w_theta")
    q = [x, y, z, ph, th]
    u = [vx, vy, vz, wph, wth]
    m_c, m_L, L, g, d, xi = sm.symbols("m_c m_L L g d xi", real=True)
    Fx, Fy, Fz, ex, ey, ez = sm.symbols("F_x F_y F_z e_x e_y e_z", real=True)

    N = me.ReferenceFrame("N")  # NED: N.z points down
    A = N.orientnew("A", "Axis", (ph, N.x))
    B = A.orientnew("B", "Axis", (th, A.y))
    A.set_ang_vel(N, wph * N.x)
    B.set_ang_vel(A, wth * A.y)

    O = me.Point("O")
    O.set_vel(N, 0)
    P = O.locatenew("P", x * N.x + y * N.y + z * N.z)  # UAV
    P.set_vel(N, vx * N.x + vy * N.y + vz * N.z)
    PL = P.locatenew("P_L", L * B.z)  # payload along the cable
    PL.v2pt_theory(P, N, B)

    uav = me.Particle("uav", P, m_c)
    payload = me.RigidBody("payload", PL, B, m_L, (xi * me.outer(B.z, B.z), PL))

    loads = [
        (P, m_c * g * N.z + (Fx + ex) * N.x + (Fy + ey) * N.y + (Fz + ez) * N.z),
        (PL, m_L * g * N.z),
        (B, -d * wph * N.x - d * wth * A.y),  # swing damping torque
    ]
    kd = [qi.diff(me.dynamicsymbols._t) - ui for qi, ui in zip(q, u)]
    kane = me.KanesMethod(N, q_ind=q, u_ind=u, kd_eqs=kd)
    kane.kanes_equations([uav, payload], loads)
    Mk, fk = kane.mass_matrix, kane.forcing

    qs = sm.symbols("q0:5", real=True)
    us = sm.symbols("u0:5", real=True)
    sub = dict(zip(q + u, list(qs) + list(us)))
    Mk, fk = Mk.xreplace(sub), fk.xreplace(sub)
    assert not me.find_dynamicsymbols(Mk) and not me.find_dynamicsymbols(fk)
    assert me.dynamicsymbols._t not in (Mk.free_symbols | fk.free_symbols)
    args = (qs, us, (m_c, m_L, L, g, d, xi), (Fx, Fy, Fz), (ex, ey, ez))
    mass_fn = sm.lambdify(args, Mk, modules="numpy", cse=True)
    forcing_fn = sm.lambdify(args, fk, modules="numpy", cse=True)

    def mass(qv, uv, pv, F, fe):
        return np.asarray(mass_fn(qv, uv, pv, F, fe), dtype=float)

    def forcing(qv, uv, pv, F, fe):
        return np.asarray(forcing_fn(qv, uv, pv, F, fe), dtype=float).reshape(-1)

    return mass, forcing
