"""Nonlinear UAV + suspended-payload dynamics in Kane form (paper eqs. 8-12).

Generalised coordinates ``q = [x, y, z, phi_L, theta_L]`` in NED (z down) and
velocities ``nu = [vx, vy, vz, phi_L_dot, theta_L_dot]``. The payload hangs at

    p_L = p + L [sin(theta_L), -sin(phi_L) cos(theta_L), cos(phi_L) cos(theta_L)]

The paper's printed matrices carry typos; this module implements them as
corrected in ``shared/reference/NOTES.md``: M(2,2) = m_c + m_L, the squared
cosine in M(4,4), gravity row 4 = L g m_L sin(phi_L) cos(theta_L), and damping
acting *against* the swing. The xi term of eq. 11 is kinetic energy
``xi/2 sin^2(theta_L) phi_L_dot^2`` so that the Coriolis terms follow from one
Lagrangian and energy is conserved without damping.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "PlantParams",
    "mass_matrix",
    "bias_forces",
    "gravity_forces",
    "accelerations",
    "state_derivative",
    "energy",
    "payload_position",
    "hover_force",
    "NQ",
]

NQ = 5  # generalised coordinates: x, y, z, phi_L, theta_L


@dataclass(frozen=True)
class PlantParams:
    """Physical parameters of the vehicle and payload (paper Table I plus d, xi)."""

    m_c: float = 2.5      # UAV mass [kg]
    m_L: float = 0.2      # payload mass [kg]
    L: float = 2.0        # cable length [m]
    g: float = 9.8        # gravity [m/s^2]
    d: float = 2.0        # payload swing damping [N m s/rad] (authors' code)
    xi: float = 0.001     # singularity regularisation of eq. 11 [kg m^2]


def hover_force(p: PlantParams) -> np.ndarray:
    """Force (NED) that holds the whole system still: ``[0, 0, -(m_c+m_L) g]``.

    Parameters
    ----------
    p : PlantParams

    Returns
    -------
    ndarray
        The 3-vector [N].
    """
    return np.array([0.0, 0.0, -(p.m_c + p.m_L) * p.g])


def _cable_jacobian(phi: float, theta: float, L: float) -> np.ndarray:
    """d(p_L - p)/d(phi_L, theta_L), a 3x2 matrix."""
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    return L * np.array([[0.0, ct], [-cp * ct, sp * st], [-sp * ct, -cp * st]])


def payload_position(q: np.ndarray, p: PlantParams) -> np.ndarray:
    """Payload position in NED for coordinates ``q``.

    Parameters
    ----------
    q : ndarray
        Generalised coordinates (vehicle position, cable angles).
    p : PlantParams

    Returns
    -------
    ndarray
        The 3-vector [m].
    """
    phi, theta = q[3], q[4]
    return q[:3] + p.L * np.array(
        [np.sin(theta), -np.sin(phi) * np.cos(theta), np.cos(phi) * np.cos(theta)]
    )


def mass_matrix(q: np.ndarray, p: PlantParams) -> np.ndarray:
    """Mass matrix M*(eta) of Appendix A, corrected (5x5, symmetric).

    Parameters
    ----------
    q : ndarray
        Generalised coordinates.
    p : PlantParams

    Returns
    -------
    ndarray
    """
    phi, theta = q[3], q[4]
    J = _cable_jacobian(phi, theta, p.L)
    M = np.zeros((NQ, NQ))
    M[:3, :3] = (p.m_c + p.m_L) * np.eye(3)
    M[:3, 3:] = p.m_L * J
    M[3:, :3] = p.m_L * J.T
    st, ct = np.sin(theta), np.cos(theta)
    M[3, 3] = p.L**2 * p.m_L * ct**2 + p.xi * st**2
    M[4, 4] = p.L**2 * p.m_L
    return M


def bias_forces(q: np.ndarray, nu: np.ndarray, p: PlantParams) -> np.ndarray:
    """Coriolis and centripetal terms C*(eta, nu) nu (5-vector).

    Parameters
    ----------
    q, nu : ndarray
        Generalised coordinates and velocities.
    p : PlantParams

    Returns
    -------
    ndarray
    """
    phi, theta = q[3], q[4]
    dphi, dtheta = nu[3], nu[4]
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    L, mL = p.L, p.m_L
    # Jdot @ [dphi, dtheta]: the cable's centripetal acceleration.
    jdot_qd = L * np.array(
        [
            -st * dtheta**2,
            sp * ct * dphi**2 + 2 * cp * st * dphi * dtheta + sp * ct * dtheta**2,
            -cp * ct * dphi**2 + 2 * sp * st * dphi * dtheta - cp * ct * dtheta**2,
        ]
    )
    s2t = np.sin(2 * theta)
    k = p.xi - L**2 * mL  # d/dtheta of M(4,4) is k * sin(2 theta)
    c = np.empty(NQ)
    c[:3] = mL * jdot_qd
    c[3] = k * s2t * dphi * dtheta
    c[4] = -0.5 * k * s2t * dphi**2
    return c


def gravity_forces(q: np.ndarray, p: PlantParams) -> np.ndarray:
    """Gravity vector G(eta), corrected eq. 10.

    Parameters
    ----------
    q : ndarray
        Generalised coordinates.
    p : PlantParams

    Returns
    -------
    ndarray
        The 5-vector of generalised gravity forces.
    """
    phi, theta = q[3], q[4]
    lgm = p.L * p.g * p.m_L
    return np.array(
        [
            0.0,
            0.0,
            -p.g * (p.m_L + p.m_c),
            lgm * np.sin(phi) * np.cos(theta),
            lgm * np.cos(phi) * np.sin(theta),
        ]
    )


def accelerations(
    q: np.ndarray,
    nu: np.ndarray,
    force: np.ndarray,
    p: PlantParams,
    f_env: np.ndarray | None = None,
) -> np.ndarray:
    """nu_dot = M^-1 (-C nu - G - D nu + tau + tau_a) for force ``force`` (NED, N).

    Parameters
    ----------
    q, nu : ndarray
        Generalised coordinates and velocities.
    force : ndarray
        The commanded force on the vehicle [N], NED.
    p : PlantParams
    f_env : ndarray, optional
        An external force [N], NED, added to the translational equations (wind).

    Returns
    -------
    ndarray
        The generalised accelerations.
    """
    rhs = -bias_forces(q, nu, p) - gravity_forces(q, p)
    rhs[3:] -= p.d * nu[3:]
    rhs[:3] += force
    if f_env is not None:
        rhs[:3] += f_env
    return np.linalg.solve(mass_matrix(q, p), rhs)


def state_derivative(
    state: np.ndarray,
    force: np.ndarray,
    p: PlantParams,
    f_env: np.ndarray | None = None,
) -> np.ndarray:
    """Time derivative of the 10-state vector ``[q, nu]``.

    Parameters
    ----------
    state : ndarray
        ``[q, nu]``.
    force : ndarray
        The force on the vehicle [N], NED.
    p : PlantParams
    f_env : ndarray, optional
        An external force [N], NED, added to the translational equations (wind).

    Returns
    -------
    ndarray
    """
    q, nu = state[:NQ], state[NQ:]
    return np.concatenate([nu, accelerations(q, nu, force, p, f_env)])


def energy(state: np.ndarray, p: PlantParams) -> float:
    """Total mechanical energy (kinetic + gravitational potential, NED).

    Parameters
    ----------
    state : ndarray
        ``[q, nu]``.
    p : PlantParams

    Returns
    -------
    float
        [J]; conserved by the unforced, undamped model (a test of the equations).
    """
    q, nu = state[:NQ], state[NQ:]
    kinetic = 0.5 * nu @ mass_matrix(q, p) @ nu
    z_payload = payload_position(q, p)[2]
    potential = -p.g * (p.m_c * q[2] + p.m_L * z_payload)
    return float(kinetic + potential)
