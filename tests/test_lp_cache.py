"""The shaper LP's memo: a remembered answer is the solver's own for the byte-identical problem."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import sparse

from pygen.design.lp_cache import lp_key, solved_once


def _lp(scale=1.0):
    cost = np.array([1.0, 2.0])
    A_ub = sparse.csr_matrix(np.array([[-1.0, -scale], [1.0, 0.0]]))
    return cost, A_ub, np.array([-1.0, 3.0]), np.zeros((1, 2)), np.zeros(1), [(0.0, None), (0.0, None)]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PYGEN_CACHE", str(tmp_path))
    return tmp_path / "shaper"


def test_the_key_follows_every_array_of_the_problem():
    base = lp_key(*_lp())
    assert lp_key(*_lp()) == base
    assert lp_key(*_lp(scale=1.0 + 2.0 ** -52)) != base  # one bit of one coefficient
    cost, A, b, Ae, be, bounds = _lp()
    assert lp_key(cost, A, b, Ae, be, [(0.0, 1.0), (0.0, None)]) != base
    assert lp_key(cost, A, b + np.array([0.0, 1e-300]), Ae, be, bounds) == base  # 3 + 1e-300 is 3
    assert lp_key(cost, A, np.array([-1.0, 3.0000000000000004]), Ae, be, bounds) != base


def test_a_solved_problem_is_solved_once_and_an_unsolved_one_every_time(cache):
    calls = []

    def solve():
        calls.append(1)
        return np.array([0.25, 0.5])

    key = lp_key(*_lp())
    first = solved_once(key, solve)
    again = solved_once(key, solve)
    assert len(calls) == 1 and first.tobytes() == again.tobytes()
    assert [p.name for p in cache.iterdir()] == [f"{key}.npy"]  # no temporary file left behind
    failed = []
    assert solved_once("0" * 64, lambda: failed.append(1)) is None
    assert solved_once("0" * 64, lambda: failed.append(1)) is None
    assert len(failed) == 2 and not (cache / ("0" * 64 + ".npy")).exists()


@pytest.mark.parametrize("content", [b"", b"not numpy", np.array([np.nan]).tobytes()])
def test_an_unreadable_or_non_finite_entry_is_solved_again(cache, content):
    key = lp_key(*_lp())
    cache.mkdir(parents=True)
    (cache / f"{key}.npy").write_bytes(content)
    assert solved_once(key, lambda: np.array([1.0, 2.0])).tolist() == [1.0, 2.0]
    assert np.load(cache / f"{key}.npy").tolist() == [1.0, 2.0]


def test_a_cache_that_cannot_be_written_costs_only_the_saving(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache folder would go")
    monkeypatch.setenv("PYGEN_CACHE", str(blocker))
    assert solved_once(lp_key(*_lp()), lambda: np.array([3.0])).tolist() == [3.0]
