"""Decoupled blocks of the plant, and controllers assembled from per-block parts.

At hover the vertical axis of the 7-state model is exactly independent of the
horizontal ones (vz is driven only by Fz and feeds nothing else), and the
weights are diagonal, so the mixed-sensitivity problem splits into a 2-axis
(x, y) and a 1-axis (z) problem. Working per block keeps every structural zero
of the controller exactly zero, which the generated code then skips.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pygen.core.graph import connected_components
from pygen.core.linearise import LinearPlant
from pygen.core.ss import SS

__all__ = ["Block", "plant_blocks", "sub_plant", "assemble_controller", "block_orders"]


@dataclass(frozen=True)
class Block:
    """States, inputs and outputs of one decoupled part (indices into the plant)."""

    states: tuple[int, ...]
    axes: tuple[int, ...]  # input j and output j are the same axis (force j, velocity j)


def plant_blocks(plant: LinearPlant) -> tuple[Block, ...]:
    """Connected components of the plant's sparsity graph (states, axes).

    Axis ``j`` joins input ``j`` and output ``j`` (the weights and the error
    ``e_j = r_j - y_j`` pair them). A plant with ``ny != nu`` is one block.

    Parameters
    ----------
    plant : LinearPlant

    Returns
    -------
    tuple of Block
        Sorted by their first axis.
    """
    A, B, C = plant.A, plant.B, plant.C
    n, nu = B.shape
    ny = C.shape[0]
    if ny != nu:
        return (Block(tuple(range(n)), tuple(range(nu))),)
    # nodes: states 0..n-1, axes n..n+nu-1
    edges = [(int(i), int(j)) for i, j in zip(*np.nonzero(A))]
    edges += [(int(i), n + int(j)) for i, j in zip(*np.nonzero(B))]
    edges += [(n + int(k), int(i)) for k, i in zip(*np.nonzero(C))]
    edges += [(n + int(k), n + int(j)) for k, j in zip(*np.nonzero(plant.D))]
    groups = [([v for v in c if v < n], [v - n for v in c if v >= n]) for c in connected_components(n + nu, edges)]
    blocks = [Block(tuple(s), tuple(a)) for s, a in groups]
    if any(not b.axes for b in blocks):  # a state group no axis touches: keep it whole
        return (Block(tuple(range(n)), tuple(range(nu))),)
    return tuple(sorted(blocks, key=lambda b: b.axes[0]))


def sub_plant(plant: LinearPlant, block: Block) -> LinearPlant:
    """The part of ``plant`` that ``block`` holds: its states, inputs and outputs.

    Parameters
    ----------
    plant : LinearPlant
    block : Block

    Returns
    -------
    LinearPlant
    """
    s, a = list(block.states), list(block.axes)
    return LinearPlant(
        A=plant.A[np.ix_(s, s)], B=plant.B[np.ix_(s, a)], C=plant.C[np.ix_(a, s)],
        D=plant.D[np.ix_(a, a)], trim_force=plant.trim_force[a],
    )


def assemble_controller(blocks: tuple[Block, ...], parts: list[SS], n_axes: int) -> SS:
    """Block-diagonal controller e -> u from per-block controllers e_b -> u_b.

    Parameters
    ----------
    blocks : tuple of Block
    parts : list of SS
        One controller per block, from its axes' errors to its axes' forces.
    n_axes : int

    Returns
    -------
    SS
    """
    n = sum(p.nstates for p in parts)
    A = np.zeros((n, n))
    B = np.zeros((n, n_axes))
    C = np.zeros((n_axes, n))
    D = np.zeros((n_axes, n_axes))
    i = 0
    for block, K in zip(blocks, parts):
        a = list(block.axes)
        k = K.nstates
        A[i : i + k, i : i + k] = K.A
        B[np.ix_(range(i, i + k), a)] = K.B
        C[np.ix_(a, range(i, i + k))] = K.C
        D[np.ix_(a, a)] = K.D
        i += k
    return SS(A, B, C, D)


def block_orders(hsv_per_block: list[np.ndarray], total: int) -> list[int]:
    """Split ``total`` states over the blocks by the largest Hankel singular values
    overall (each block keeps at least one): exactly the states that balanced
    reduction of the assembled block-diagonal controller would keep.

    Equal values (the x and y axes of a symmetric vehicle give identical pairs)
    are taken in block order when the cut falls between them, as any balanced
    truncation of the 3x3 controller would. For the paper's design at order 7
    that gives x three states and y two. Keeping the pair together instead
    would hand the seventh state to the vertical axis's next mode, whose pole
    after reduction sits at -5e5 rad/s, far above any sample rate; order 8
    keeps both axes symmetric.

    Parameters
    ----------
    hsv_per_block : list of ndarray
        Hankel singular values of each block's controller.
    total : int
        States of the whole reduced controller.

    Returns
    -------
    list of int
        States per block.
    """
    ranked = sorted(
        ((float(v), b) for b, hsv in enumerate(hsv_per_block) for v in hsv), key=lambda t: (-t[0], t[1])
    )
    orders = [0] * len(hsv_per_block)
    for _, b in ranked[:total]:
        orders[b] += 1
    for b, o in enumerate(orders):  # never drop a block entirely
        if o == 0:
            donor = int(np.argmax(orders))
            orders[donor] -= 1
            orders[b] = 1
    return orders
