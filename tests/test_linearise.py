"""Hover linearisation: closed forms, finite differences, minimality."""
import dataclasses

import numpy as np
import pytest

from pygen.core.errors import DesignError
from pygen.core.linearise import (
    check_minimal,
    hover_linearisation,
    numeric_jacobians,
    reduce_to_velocity_model,
)
from pygen.core.model import PlantParams, hover_force, state_derivative


@pytest.fixture(scope="module")
def plant():
    p = PlantParams()
    return reduce_to_velocity_model(*hover_linearisation(p), p)


def test_hover_is_an_equilibrium():
    p = PlantParams()
    assert np.allclose(state_derivative(np.zeros(10), hover_force(p), p), 0.0, atol=1e-12)
    assert hover_force(p)[2] == pytest.approx(-26.46)


@pytest.mark.parametrize("params", [PlantParams(), PlantParams(m_c=1.7, m_L=0.45, L=1.3, d=0.7, xi=0.01)])
def test_analytic_jacobians_match_central_differences(params):
    A, B = hover_linearisation(params)
    An, Bn = numeric_jacobians(params)
    np.testing.assert_allclose(A, An, atol=1e-8)
    np.testing.assert_allclose(B, Bn, atol=1e-8)


def test_closed_form_entries(plant):
    A, B = plant.A, plant.B
    m_c, m_L, L, g, d = 2.5, 0.2, 2.0, 9.8, 2.0
    # x = [phi, theta, vx, vy, vz, dphi, dtheta]
    assert A[2, 1] == pytest.approx(m_L * g / m_c)  # 0.784
    assert A[3, 0] == pytest.approx(-m_L * g / m_c)
    assert A[5, 0] == pytest.approx(-(m_c + m_L) * g / (m_c * L))  # -5.292
    assert A[6, 1] == pytest.approx(-(m_c + m_L) * g / (m_c * L))
    assert A[5, 5] == pytest.approx(-d * (m_c + m_L) / (m_c * m_L * L**2))  # -2.7
    assert A[2, 6] == pytest.approx(d / (m_c * L))  # 0.4
    assert B[2, 0] == pytest.approx(1 / m_c)  # 0.4
    assert B[4, 2] == pytest.approx(1 / (m_c + m_L))  # 0.3704
    assert B[5, 1] == pytest.approx(1 / (m_c * L))  # 0.2
    assert B[6, 0] == pytest.approx(-1 / (m_c * L))
    assert np.array_equal(plant.C[:, 2:5], np.eye(3))


def test_poles(plant):
    poles = np.linalg.eigvals(plant.A)
    assert np.sum(np.abs(poles) < 1e-12) == 3  # velocity integrators
    swing = poles[np.abs(poles) > 1e-6]
    np.testing.assert_allclose(np.sort_complex(swing)[[0, 1]], [-1.35 - 1.8627j] * 2, atol=1e-3)


def test_minimality_check(plant):
    check_minimal(plant)
    broken = dataclasses.replace(plant, B=np.zeros_like(plant.B))
    with pytest.raises(DesignError, match="not controllable"):
        check_minimal(broken)
    blind = dataclasses.replace(plant, C=np.zeros_like(plant.C))
    with pytest.raises(DesignError, match="not observable"):
        check_minimal(blind)
