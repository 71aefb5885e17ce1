"""What every bench row measures the same way: float32 errors and the host C's outputs.

Shared by the float32 rows (:mod:`~pygen.analysis.bench.measure`) and the q31
rows (:mod:`~pygen.analysis.bench.q31`).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from host_sim.cffi_build import build_host_module
from host_sim.reference import Float64Reference
from pygen.core.errors import PygenError

__all__ = ["BenchError", "dc_gain_error", "host_outputs", "rms_error", "write_sources", "target_entry"]


class BenchError(PygenError, RuntimeError):
    """A measurement could not be made (or the emulated target disagreed with the host)."""


def dc_gain_error(code: Any) -> float:
    """Relative DC-gain error of the float32-rounded realisation against the float64 design.

    ``||G32 - G64||_2 / ||G64||_2`` with ``G64 = D + C (I - A)^-1 B`` of the
    design and ``G32`` the same for the realised coefficients rounded to
    float32 (``D - C F^-1 B`` in increment form), evaluated in float64.

    Parameters
    ----------
    code : GeneratedCode
        A float32 build (:func:`pygen.codegen.render.generate`).

    Returns
    -------
    float
        The relative error (spectral norm).
    """
    A, B, C, D = code.manifest.controller.arrays()
    n = len(A)
    g64 = D + C @ np.linalg.solve(np.eye(n) - A, B)
    r = code.realisation
    F, B32, C32, D32 = (np.asarray(m, dtype=np.float64).astype(np.float32).astype(np.float64) for m in (r.F, r.B, r.C, r.D))
    minus_f = -F if r.incremental else np.eye(n) - F
    g32 = D32 + C32 @ np.linalg.solve(minus_f, B32)
    return float(np.linalg.norm(g32 - g64, 2) / np.linalg.norm(g64, 2))


def host_outputs(code: Any, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The host C build stepped over ``e``.

    Parameters
    ----------
    code : GeneratedCode
        The generated C.
    e : ndarray, shape (n, NE)
        Controller inputs, one row per step.

    Returns
    -------
    u : ndarray of float32, shape (n, NU)
        Forces.
    status : ndarray of int32, shape (n,)
        The step's status per step.
    """
    name, dims = code.manifest.name, code.manifest.dims
    host = build_host_module(code.files, name, dims.nx, dims.ne, dims.nu)
    e = np.ascontiguousarray(e, dtype=np.float32)
    n = len(e)
    u = np.empty((n, dims.nu), dtype=np.float32)
    st = np.empty(n, dtype=np.intc)
    ffi = host.ffi
    getattr(host.lib, f"{name}_run_batch")(
        host.new_state(), ffi.from_buffer("float[]", e), ffi.from_buffer("float[]", u),
        ffi.from_buffer("int[]", st), n,
    )
    return u, st.astype(np.int32)


def rms_error(code: Any, e: np.ndarray, u32: np.ndarray) -> float:
    """Output RMS error of ``u32`` (the float32 C on ``e``) against the float64 design.

    The reference is :class:`host_sim.reference.Float64Reference` with the
    same safety logic; the error is relative to the RMS of the float64 output
    minus the hover trim.
    """
    ref = Float64Reference.from_generated(code)
    e64 = np.asarray(e, dtype=np.float64)
    u64 = np.array([ref.step(row) for row in e64])
    trim = np.asarray(code.manifest.trim.float64, dtype=float)
    scale = math.sqrt(float(np.mean((u64 - trim) ** 2)))
    return math.sqrt(float(np.mean((np.asarray(u32, float) - u64) ** 2))) / scale


def write_sources(code: Any, work: Path) -> None:
    """Write the generated files into ``work`` (created when missing)."""
    work.mkdir(parents=True, exist_ok=True)
    for fname, text in code.files.items():
        (work / fname).write_text(text, encoding="utf-8")


def target_entry(image: Any, runner: Any, times: Any, steps: int) -> dict[str, Any]:
    """One target's cell of a table row: per-step timing, sizes and where the cycles go."""
    return {
        **times.summary(),
        "flash": image.sizes.flash,
        "step_text": image.sizes.step_text,
        "helper_flash": image.helper_flash,
        "ram": image.ram,
        "state_bytes": image.state_bytes,
        "stack": image.step_stack,
        "stack_measured": runner.stack_used(),
        "approx": times.approx,
        "functions": {k: {"instructions": i / steps, "cycles": c / steps} for k, (i, c) in times.functions.items()},
    }
