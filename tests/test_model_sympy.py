"""Cross-check pygen.core.model against an independent sympy KanesMethod derivation."""
from __future__ import annotations

import numpy as np
import pytest

from kane_reference import derive
from pygen.core.model import (
    PlantParams,
    accelerations,
    energy,
    gravity_forces,
    mass_matrix,
    state_derivative,
)

PAPER = PlantParams(m_c=2.5, m_L=0.2, L=2.0, g=9.8, d=2.0, xi=0.001)


def _random_params(seed: int) -> PlantParams:
    r = np.random.default_rng(seed)
    return PlantParams(
        m_c=r.uniform(0.5, 5.0),
        m_L=r.uniform(0.05, 2.0),
        L=r.uniform(0.3, 3.0),
        g=r.uniform(1.0, 20.0),
        d=r.uniform(0.1, 5.0),
        xi=r.uniform(1e-4, 0.5),
    )


PARAM_SETS = [pytest.param(PAPER, id="paper"), pytest.param(_random_params(7), id="random")]


def _pvec(p: PlantParams):
    return (p.m_c, p.m_L, p.L, p.g, p.d, p.xi)


@pytest.fixture(scope="module")
def kane():
    return derive()


def _samples(n=20, seed=12345):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = np.concatenate([rng.uniform(-5, 5, 3), rng.uniform(-1.2, 1.2, 2)])
        nu = rng.uniform(-3, 3, 5)
        F = rng.uniform(-30, 30, 3)
        fe = rng.uniform(-5, 5, 3)
        yield q, nu, F, fe


@pytest.mark.parametrize("p", PARAM_SETS)
def test_mass_matrix_and_accelerations_match_kane(kane, p):
    mass, forcing = kane
    for q, nu, F, fe in _samples():
        Mk = mass(q, nu, _pvec(p), F, fe)
        np.testing.assert_allclose(mass_matrix(q, p), Mk, rtol=1e-12, atol=1e-12)
        acc_k = np.linalg.solve(Mk, forcing(q, nu, _pvec(p), F, fe))
        np.testing.assert_allclose(
            accelerations(q, nu, F, p, fe), acc_k, rtol=1e-10, atol=1e-10
        )


@pytest.mark.parametrize("p", PARAM_SETS)
def test_forcing_at_rest_is_minus_gravity(kane, p):
    _, forcing = kane
    zero3, zero5 = np.zeros(3), np.zeros(5)
    for q, _, _, _ in _samples(seed=999):
        np.testing.assert_allclose(
            forcing(q, zero5, _pvec(p), zero3, zero3),
            -gravity_forces(q, p),
            rtol=1e-12,
            atol=1e-12,
        )


@pytest.mark.parametrize("p", PARAM_SETS)
def test_damping_generalised_forces(kane, p):
    """Speed-only-in-swing, linear part of forcing in swing rates is -d * rate."""
    _, forcing = kane
    rng = np.random.default_rng(3)
    zero3 = np.zeros(3)
    q = np.concatenate([rng.uniform(-5, 5, 3), rng.uniform(-1.2, 1.2, 2)])
    nu = np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-3, 3, 2)])
    p0 = _pvec(p)[:4] + (0.0,) + _pvec(p)[5:]
    diff = forcing(q, nu, _pvec(p), zero3, zero3) - forcing(q, nu, p0, zero3, zero3)
    np.testing.assert_allclose(diff, np.r_[0, 0, 0, -p.d * nu[3:]], atol=1e-12)


def _rk4(state, p, h, n, force):
    out = [energy(state, p)]
    for _ in range(n):
        k1 = state_derivative(state, force, p)
        k2 = state_derivative(state + 0.5 * h * k1, force, p)
        k3 = state_derivative(state + 0.5 * h * k2, force, p)
        k4 = state_derivative(state + h * k3, force, p)
        state = state + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(energy(state, p))
    return state, np.array(out)


X0 = np.array([0.3, -0.2, -1.0, 0.5, 0.3, 0.4, -0.3, 0.2, 0.8, -0.6])


def test_energy_conserved_without_damping():
    p = PlantParams(m_c=2.5, m_L=0.2, L=2.0, g=9.8, d=0.0, xi=0.001)
    _, E = _rk4(X0.copy(), p, 1e-3, 10_000, np.zeros(3))
    assert abs(E[-1] - E[0]) / abs(E[0]) < 1e-6
    assert np.max(np.abs(E - E[0])) / abs(E[0]) < 1e-6


def test_energy_strictly_decreases_with_damping():
    _, E = _rk4(X0.copy(), PAPER, 1e-3, 10_000, np.zeros(3))
    # The swing (time constant ~ m_L L^2 / d = 0.4 s) dies out within a few
    # seconds; after that E is constant up to round-off.  Require a strict
    # decrease while the payload still swings, and no increase beyond
    # round-off over the whole run.
    early = E[: 2001 : 50]
    assert np.all(np.diff(early) < 0.0)
    assert np.all(np.diff(E) < 1e-10 * abs(E[0]))
    assert E[0] - E[-1] > 0.1  # a real loss, not round-off
