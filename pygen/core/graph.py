"""Connected components of a small undirected graph (union-find).

The design splits the plant into decoupled blocks and the realisation splits the
controller into decoupled state groups; both are the components of a sparsity graph.
"""
from __future__ import annotations

from collections.abc import Iterable

__all__ = ["connected_components"]


def connected_components(n: int, edges: Iterable[tuple[int, int]]) -> list[list[int]]:
    """The components of the graph on nodes ``0 .. n-1`` with ``edges``.

    Parameters
    ----------
    n : int
        Number of nodes.
    edges : iterable of (int, int)
        Node pairs (numpy integers are fine); a pair ``(i, i)`` is allowed.

    Returns
    -------
    list of list of int
        Each component's nodes in increasing order; the components ordered by
        their smallest node.

    Examples
    --------
    >>> connected_components(5, [(0, 3), (4, 1)])
    [[0, 3], [1, 4], [2]]
    """
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]  # path halving
            i = parent[i]
        return i

    for i, j in edges:
        parent[find(int(i))] = find(int(j))
    groups: dict[int, list[int]] = {}
    for node in range(n):
        groups.setdefault(find(node), []).append(node)
    return list(groups.values())
