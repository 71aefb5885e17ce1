"""Hover linearisation of the nonlinear model and reduction to 7 states.

The full 10-state model ``[p, phi_L, theta_L, v, phi_L_dot, theta_L_dot]`` is
linearised at hover (F = -(m_c + m_L) g e_z, everything at rest). Position
does not enter the dynamics, so the three position states are dropped,
leaving ``x = [phi_L, theta_L, vx, vy, vz, phi_L_dot, theta_L_dot]``,
``u = F`` (NED force, deviation from trim) and ``y = [vx, vy, vz]``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pygen.core.errors import DesignError
from pygen.core.model import NQ, PlantParams, hover_force, mass_matrix, state_derivative

__all__ = [
    "LinearPlant",
    "STATE_NAMES",
    "hover_linearisation",
    "numeric_jacobians",
    "reduce_to_velocity_model",
    "velocity_plant",
    "check_minimal",
]

STATE_NAMES = ("phi_L", "theta_L", "vx", "vy", "vz", "phi_L_dot", "theta_L_dot")
# Indices into the 10-state vector [x, y, z, phi, theta, vx, vy, vz, dphi, dtheta].
_KEPT = (3, 4, 5, 6, 7, 8, 9)


@dataclass(frozen=True)
class LinearPlant:
    """Continuous LTI plant ``x' = A x + B u, y = C x + D u`` around a trim force."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    trim_force: np.ndarray


def hover_linearisation(p: PlantParams) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form Jacobians (A10, B10) of the 10-state model at hover.

    At rest every Coriolis term is quadratic in velocity and vanishes, so
    ``M0 nu_dot = -K q - D nu + dF`` with the pendulum's gravity stiffness K.

    Parameters
    ----------
    p : PlantParams

    Returns
    -------
    A10 : ndarray
        10 x 10 state matrix of ``[q, nu]``.
    B10 : ndarray
        10 x 3 input matrix of the NED force.
    """
    M0 = mass_matrix(np.zeros(NQ), p)
    stiffness = np.zeros((NQ, NQ))
    stiffness[3, 3] = stiffness[4, 4] = p.L * p.g * p.m_L
    damping = np.diag([0.0, 0.0, 0.0, p.d, p.d])
    force_map = np.zeros((NQ, 3))
    force_map[:3, :3] = np.eye(3)
    M0_inv = np.linalg.inv(M0)
    A = np.zeros((2 * NQ, 2 * NQ))
    A[:NQ, NQ:] = np.eye(NQ)
    A[NQ:, :NQ] = -M0_inv @ stiffness
    A[NQ:, NQ:] = -M0_inv @ damping
    B = np.zeros((2 * NQ, 3))
    B[NQ:, :] = M0_inv @ force_map
    return A, B


def numeric_jacobians(
    p: PlantParams, step: float = 1e-6, force: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Central finite-difference Jacobians of the nonlinear model at rest.

    Parameters
    ----------
    p : PlantParams
    step : float
        Difference step in every state and input.
    force : ndarray, optional
        The operating force (default: the hover force).

    Returns
    -------
    A10, B10 : ndarray
        As :func:`hover_linearisation`, to check it against.
    """
    x0 = np.zeros(2 * NQ)
    u0 = hover_force(p) if force is None else np.asarray(force, dtype=float)
    A = np.empty((2 * NQ, 2 * NQ))
    B = np.empty((2 * NQ, 3))
    for i in range(2 * NQ):
        dx = np.zeros(2 * NQ)
        dx[i] = step
        A[:, i] = (state_derivative(x0 + dx, u0, p) - state_derivative(x0 - dx, u0, p)) / (2 * step)
    for i in range(3):
        du = np.zeros(3)
        du[i] = step
        B[:, i] = (state_derivative(x0, u0 + du, p) - state_derivative(x0, u0 - du, p)) / (2 * step)
    return A, B


def reduce_to_velocity_model(A10: np.ndarray, B10: np.ndarray, p: PlantParams) -> LinearPlant:
    """Drop the position states: the 7-state model of the paper (eq. 18).

    Parameters
    ----------
    A10, B10 : ndarray
        The 10-state hover linearisation.
    p : PlantParams

    Returns
    -------
    LinearPlant
        Velocities and payload angles and rates, with the hover trim force.
    """
    keep = list(_KEPT)
    A = A10[np.ix_(keep, keep)]
    B = B10[keep, :]
    C = np.zeros((3, 7))
    C[:, 2:5] = np.eye(3)
    return LinearPlant(A=A, B=B, C=C, D=np.zeros((3, 3)), trim_force=hover_force(p))


def velocity_plant(p: PlantParams) -> LinearPlant:
    """The 7-state hover model of ``p``: :func:`reduce_to_velocity_model` of :func:`hover_linearisation`.

    Parameters
    ----------
    p : PlantParams

    Returns
    -------
    LinearPlant
    """
    return reduce_to_velocity_model(*hover_linearisation(p), p)


def check_minimal(plant: LinearPlant, tol: float = 1e-9) -> None:
    """Raise :class:`DesignError` when the plant is not controllable or observable.

    Parameters
    ----------
    plant : LinearPlant
    tol : float
        Relative rank tolerance of the controllability and observability matrices.
    """
    n = plant.A.shape[0]
    ctrb = np.hstack([np.linalg.matrix_power(plant.A, k) @ plant.B for k in range(n)])
    obsv = np.vstack([plant.C @ np.linalg.matrix_power(plant.A, k) for k in range(n)])
    for name, mat in (("controllable", ctrb), ("observable", obsv)):
        sv = np.linalg.svd(mat, compute_uv=False)
        rank = int(np.sum(sv > tol * sv[0]))
        if rank < n:
            raise DesignError(
                f"linearised plant is not {name}: rank {rank} of {n}; check m_L, L and d"
            )
