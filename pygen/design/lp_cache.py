"""The reference shaper's linear program, solved once per content and remembered.

The shaper LP (:mod:`pygen.design.shaper`) is the slowest stage of a default design (a few
seconds to tens of seconds, against well under a second for the synthesis), and a user runs the
same design many times: ``pygen design``, then ``pygen build``, ``pygen sim``. Like the compile
cache (:mod:`pygen.toolchain.cache`) the result is kept under a key made of everything the
solver is given: the SHA-256 of the LP's arrays (cost, constraint matrix, bounds) byte for byte
and of the SciPy version. A cached answer is therefore exactly what the solver returned for the
identical problem; any change upstream (a weight, the vehicle, the BLAS kernel's last bit in the
controller) changes the arrays and the key. Only solved problems are kept; a file that cannot
be read is ignored and solved again; the cache is written atomically (``os.replace``) and a
cache folder that cannot be written costs only the saving. ``$PYGEN_CACHE/shaper`` (default
``~/.cache/pygen/shaper``).
"""
from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from collections.abc import Callable

import numpy as np
import scipy
from scipy import sparse

from pygen.core.resources import cache_root

__all__ = ["lp_key", "solved_once"]


def lp_key(cost: np.ndarray, A_ub: sparse.csr_matrix, b_ub: np.ndarray, A_eq: np.ndarray, b_eq: np.ndarray,
           bounds: list[tuple[float | None, float | None]]) -> str:
    """Hex SHA-256 of the LP's arrays, their shapes and the SciPy version."""
    h = hashlib.sha256(f"scipy {scipy.__version__}\0{A_ub.shape}\0{A_eq.shape}\0".encode())
    A_ub = A_ub.tocsr()
    A_ub.sort_indices()
    for a in (cost, A_ub.data, A_ub.indices, A_ub.indptr, b_ub, A_eq, b_eq):
        h.update(np.ascontiguousarray(a).tobytes())
        h.update(b"\0")
    h.update(repr(bounds).encode())
    return h.hexdigest()


def solved_once(key: str, solve: Callable[[], np.ndarray | None]) -> np.ndarray | None:
    """The remembered solution of the LP ``key``, else ``solve()`` (``None``: not solved), kept when solved."""
    path = cache_root("shaper") / f"{key}.npy"
    with contextlib.suppress(OSError, ValueError, EOFError):
        x = np.load(path, allow_pickle=False)
        if x.ndim == 1 and x.dtype == np.float64 and np.all(np.isfinite(x)):
            return x
    x = solve()
    if x is not None:
        _save(path, x)
    return x


def _save(path, x: np.ndarray) -> None:
    with contextlib.suppress(OSError):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".lp-", suffix=".npy")
        try:
            with os.fdopen(fd, "wb") as f:
                np.save(f, np.asarray(x, dtype=np.float64), allow_pickle=False)
            os.replace(tmp, path)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
