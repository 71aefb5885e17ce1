"""pygen.core.graph.connected_components against scipy's, on random graphs."""
import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components as scipy_components

from pygen.core.graph import connected_components


@pytest.mark.parametrize("seed", range(30))
def test_components_match_scipy(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 25))
    m = int(rng.integers(0, 2 * n))
    edges = [(int(a), int(b)) for a, b in rng.integers(0, n, size=(m, 2))]
    got = connected_components(n, edges)
    rows = [a for a, _ in edges] or [0]
    cols = [b for _, b in edges] or [0]
    graph = coo_matrix((np.ones(len(rows)) if edges else [0.0], (rows, cols)), shape=(n, n))
    _, labels = scipy_components(graph, directed=False)
    want = {}
    for node, label in enumerate(labels):
        want.setdefault(label, []).append(node)
    assert sorted(got) == sorted(want.values())
    assert [c[0] for c in got] == sorted(c[0] for c in got)  # ordered by smallest node
    assert all(c == sorted(c) for c in got)
    assert sorted(v for c in got for v in c) == list(range(n))


def test_no_edges_and_self_loops():
    assert connected_components(3, []) == [[0], [1], [2]]
    assert connected_components(3, [(1, 1), (np.int64(2), np.int64(0))]) == [[0, 2], [1]]
    assert connected_components(0, []) == []
