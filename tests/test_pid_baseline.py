"""The per-axis PID baseline behind the vehicle: the sampled PID is the continuous one at the
samples, the stored gains keep their floors and are a local optimum of the tuning, and the docs
quote the comparison the command prints."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pygen.analysis.pid import (DELAY_FLOOR, PHASE_FLOOR_DEG, TUNED, PidGains, axis_figures, comparison,
                                pid_controller, stored_tunings)
from pygen.core.config import load_config
from pygen.design.pipeline import run_design

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def quadrotor():
    return load_config(REPO / "docs" / "quadrotor.toml")


def test_sampled_pid_is_the_continuous_pid_at_the_samples():
    g, dt = PidGains(3.0, 2.0, 0.5, 0.04), 0.01
    K = pid_controller((g, g, g), dt)
    x, u = np.zeros(K.nstates), []
    e = np.array([1.0, 0.0, 0.0])
    for _ in range(300):
        u.append((K.C @ x + K.D @ e)[0])
        x = K.A @ x + K.B @ e
    t = np.arange(300) * dt
    exact = g.kp + g.ki * t + g.kd / g.tf * np.exp(-t / g.tf)  # a unit step of error, held
    np.testing.assert_allclose(u, exact, rtol=1e-10, atol=1e-10)
    assert np.count_nonzero(K.A - np.diag(np.diag(K.A))) == 0  # the axes do not couple


@pytest.mark.parametrize("axis", ["x", "z"])
def test_stored_gains_keep_the_floors_and_no_gain_step_does_better(quadrotor, axis):
    dt = quadrotor.discretisation.dt
    index = "xyz".index(axis)

    def figures(g):
        return axis_figures(quadrotor, pid_controller((g, g, g), dt), dt, index)

    def feasible(f):
        return f[1] >= DELAY_FLOOR[axis] and f[2] >= PHASE_FLOOR_DEG

    base = figures(TUNED[axis])
    assert feasible(base) and base[0] > 0
    for name in ("kp", "ki", "kd"):
        for factor in (0.97, 1.03):
            g = dataclasses.replace(TUNED[axis], **{name: getattr(TUNED[axis], name) * factor})
            f = figures(g)
            assert not (feasible(f) and f[0] > base[0] * 1.001), (name, factor, f, base)


def test_docs_quote_the_comparison_the_command_prints(quadrotor):
    d = run_design(quadrotor)
    text = comparison(quadrotor, d.discrete.sys, d.discrete.dt, stored_tunings(quadrotor))
    doc = (REPO / "docs" / "measured.md").read_text()
    for line in text.splitlines():
        assert line.strip() in doc, line
