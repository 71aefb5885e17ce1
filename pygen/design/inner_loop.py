"""Linear model of what stands between the force command and the point-mass plant.

A multirotor cannot apply the velocity controller's force at once: the
horizontal force follows a roll/pitch set-point through the attitude loop, and
every force goes through the motors. Per axis the model is

- x, y: the attitude loop, ``1 / (tau s + 1)`` with ``tau = 1 / bandwidth``
  (``vehicle.attitude_order = 1``) or ``wn^2 / (s^2 + 2 zeta wn s + wn^2)``
  with ``wn = bandwidth`` (order 2), then the motor lag;
- z: the motor lag ``1 / (motor_tau s + 1)`` alone (none when ``motor_tau = 0``).

At hover the horizontal force is ``T0 * tilt``, so to first order the motor lag
reaches it only through the attitude loop, whose torque the motors make; the
lag is kept in series on x and y too, which is the conservative reading. Every
factor has unit DC gain: at steady state the force command is the force.

The measurement delay is not here: the sampled loop takes it exactly (whole
and fractional samples, ``pygen.design.margins``). Only the continuous H-infinity
problem needs a rational model of it, :func:`pade_delay` (used by
``pygen.design.synthesis`` when ``synthesis.delay_pade_order > 0``).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from pygen.core.config import VehicleSpec
from pygen.core.linearise import LinearPlant
from pygen.core.ss import SS, ss_blockdiag, ss_series

__all__ = ["axis_inner_loop", "inner_loop", "pade_delay", "with_inner_loop", "point_mass_input", "with_bandwidth"]

_IDENTITY = SS(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1)))


def _first_order(tau: float) -> SS:
    """``1 / (tau s + 1)``; a pure gain of 1 when ``tau = 0``."""
    if tau <= 0:
        return _IDENTITY
    return SS(np.array([[-1.0 / tau]]), np.array([[1.0 / tau]]), np.array([[1.0]]), np.zeros((1, 1)))


def _second_order(wn: float, zeta: float) -> SS:
    """``wn^2 / (s^2 + 2 zeta wn s + wn^2)``, states (output, its rate)."""
    A = np.array([[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]])
    return SS(A, np.array([[0.0], [wn * wn]]), np.array([[1.0, 0.0]]), np.zeros((1, 1)))


def axis_inner_loop(vehicle: VehicleSpec, axis: int) -> SS:
    """Force command -> force on the point mass for one axis (0 x, 1 y, 2 z), SISO."""
    motor = _first_order(vehicle.motor_tau)
    if axis == 2:
        return motor
    if vehicle.attitude_order == 1:
        attitude = _first_order(1.0 / vehicle.attitude_bandwidth)
    else:
        attitude = _second_order(vehicle.attitude_bandwidth, vehicle.attitude_damping)
    return ss_series(attitude, motor)


def inner_loop(vehicle: VehicleSpec, axes: tuple[int, ...] = (0, 1, 2)) -> SS:
    """Block-diagonal inner loop of ``axes`` (input j and output j are axis ``axes[j]``)."""
    return ss_blockdiag([axis_inner_loop(vehicle, a) for a in axes])


def pade_delay(delay: float, order: int) -> SS:
    """SISO ``[order/order]`` Pade approximation of ``exp(-delay s)``, state space.

    Only for the continuous synthesis plant; every sampled-loop figure uses the
    exact delay. ``order = 0`` or ``delay = 0`` gives a gain of 1.
    """
    if order == 0 or delay <= 0:
        return _IDENTITY
    # coefficients of exp(-sT) ~ N(s)/D(s), highest power first
    k = np.arange(order + 1)
    c = np.array([math.factorial(2 * order - j) * math.factorial(order)
                  / (math.factorial(2 * order) * math.factorial(j) * math.factorial(order - j)) for j in k])
    den = (c * delay ** k)[::-1]
    num = (c * (-delay) ** k)[::-1]
    num, den = num / den[0], den / den[0]
    n = order
    A = np.zeros((n, n))
    A[0, :] = -den[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = (num[1:] - num[0] * den[1:]).reshape(1, n)
    return SS(A, B, C, np.array([[num[0]]]))


def with_inner_loop(plant: LinearPlant, vehicle: VehicleSpec, delay_pade_order: int = 0) -> LinearPlant:
    """The plant driven through the inner loop (and, for ``delay_pade_order > 0``, a Pade model
    of ``vehicle.delay`` on every input): states ``[plant, inner loop]``, same inputs and outputs.

    The inner loop's states are appended after the plant's, so ``C`` still picks
    the velocities and :func:`pygen.design.structure.plant_blocks` still finds one
    block per axis (each inner state touches only its own axis).
    """
    nu = plant.B.shape[1]
    parts = []
    for axis in range(nu):
        lag = axis_inner_loop(vehicle, axis)
        parts.append(ss_series(pade_delay(vehicle.delay, delay_pade_order), lag))
    inner = ss_blockdiag(parts)
    n_p, n_i = plant.A.shape[0], inner.nstates
    A = np.block([[plant.A, plant.B @ inner.C], [np.zeros((n_i, n_p)), inner.A]])
    B = np.vstack([plant.B @ inner.D, inner.B])
    C = np.hstack([plant.C, plant.D @ inner.C])
    return LinearPlant(A=A, B=B, C=C, D=plant.D @ inner.D, trim_force=plant.trim_force)


def point_mass_input(plant: LinearPlant, augmented: LinearPlant) -> np.ndarray:
    """Input matrix, in the states of ``augmented`` (:func:`with_inner_loop` of ``plant``),
    of a force that acts on the point mass itself, behind the inner loop."""
    extra = augmented.A.shape[0] - plant.A.shape[0]
    return np.vstack([plant.B, np.zeros((extra, plant.B.shape[1]))])


def with_bandwidth(vehicle: VehicleSpec, bandwidth: float) -> VehicleSpec:
    """``vehicle`` with another attitude bandwidth (for the bandwidth search)."""
    return dataclasses.replace(vehicle, attitude_bandwidth=bandwidth)
