"""Sampling and balanced reduction without python-control give python-control's numbers, bit for bit.

The design stages call :mod:`pygen.design.sampling` so that ``pygen design`` need not import
python-control (and with it scipy.signal and matplotlib); the golden C depends on these being
the same floats, so each is compared with ``np.array_equal``, not a tolerance.
"""
from __future__ import annotations

import control as ct
import numpy as np
import pytest

from pygen.core.config import load_config
from pygen.core.ss import SS, from_control, to_control
from pygen.design.pipeline import run_design
from pygen.design.sampling import balanced_reduction, sample_system


def _random_system(rng: np.random.Generator, n: int, m: int, p: int, stable: bool) -> SS:
    A = rng.standard_normal((n, n))
    if stable:
        A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)
    return SS(A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m)))


def _same(ours: SS, theirs: SS) -> None:
    for k in "ABCD":
        a, b = getattr(ours, k), getattr(theirs, k)
        assert a.shape == b.shape and np.array_equal(a, b), k


@pytest.fixture(scope="module")
def default_design():
    return run_design(load_config())


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("method, prewarp", [("zoh", None), ("tustin", None), ("tustin", 30.0)])
def test_sampling_a_random_system_is_python_controls_sampling(seed, method, prewarp):
    rng = np.random.default_rng(seed)
    sys = _random_system(rng, n=1 + seed, m=1 + seed % 3, p=1 + seed % 2, stable=seed % 2 == 0)
    kwargs = {} if prewarp is None else {"prewarp_frequency": prewarp}
    _same(sample_system(sys, 0.01, method, prewarp), from_control(ct.sample_system(to_control(sys), 0.01,
                                                                                    method=method, **kwargs)))


@pytest.mark.filterwarnings("ignore::slycot.exceptions.SlycotResultWarning")  # SLICOT keeps every unstable state, as it says
@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("method, stable", [("truncate", True), ("truncate", False), ("matchdc", True)])
def test_reducing_a_random_system_is_python_controls_reduction(seed, method, stable):
    sys = _random_system(np.random.default_rng(100 + seed), n=6 + seed, m=2, p=2, stable=stable)
    _same(balanced_reduction(sys, 3, method), from_control(ct.balanced_reduction(to_control(sys), 3, method=method)))


def test_the_default_designs_controller_samples_and_reduces_as_python_control_does(default_design):
    d = default_design
    spec = load_config().discretisation
    K = d.reduction.controller
    _same(sample_system(K, spec.dt, "tustin"), from_control(ct.sample_system(to_control(K), spec.dt, method="tustin")))
    _same(sample_system(K, spec.dt, "zoh"), from_control(ct.sample_system(to_control(K), spec.dt, method="zoh")))
    full = d.synthesis.controller
    for method in ("matchdc", "truncate"):
        order = K.nstates
        _same(balanced_reduction(full, order, method),
              from_control(ct.balanced_reduction(to_control(full), order, method=method)))


def test_an_unknown_method_is_refused():
    sys = SS(np.eye(1), np.eye(1), np.eye(1), np.zeros((1, 1)))
    with pytest.raises(ValueError, match="method must be one of"):
        sample_system(sys, 0.01, "foh")
    with pytest.raises(ValueError, match="'truncate' or 'matchdc'"):
        balanced_reduction(sys, 1, "hankel")
