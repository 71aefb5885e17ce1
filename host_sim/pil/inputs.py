"""Recorded controller inputs and the bitwise comparison of two output sequences."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from host_sim.plant_fast import nonlinear_plant
from host_sim.scenarios import get_scenario
from host_sim.simulate import CController, simulate

__all__ = ["RecordedInputs", "paper_inputs", "first_difference"]


@dataclass(frozen=True)
class RecordedInputs:
    """Controller inputs of one closed-loop run, exactly as fed (float32), and the
    host C controller's outputs and statuses in that run."""

    e: np.ndarray
    u: np.ndarray
    status: np.ndarray | None
    source: str


def paper_inputs(design: Any, code: Any, scenario: str = "paper") -> RecordedInputs:
    """Run ``scenario`` in closed loop (:func:`host_sim.simulate.simulate`, nonlinear
    plant, host C build of ``code``) and record what the controller was fed."""

    res = simulate(CController.from_code(code), nonlinear_plant(design.config.plant), get_scenario(scenario))
    status = None if res.status is None else np.asarray(res.status, dtype=np.int32)
    return RecordedInputs(np.asarray(res.e, dtype=np.float32), res.force.astype(np.float32), status,
                          f"host_sim.simulate: nonlinear plant, '{scenario}' scenario, host C controller")


def first_difference(e: np.ndarray, a: np.ndarray, b: np.ndarray, labels=("a", "b")) -> str | None:
    """``None`` if ``a`` and ``b`` are bitwise equal (uint32 view), else a message naming
    the first differing step, its input and both outputs (values and hex)."""
    a32 = np.ascontiguousarray(a, dtype=np.float32)
    b32 = np.ascontiguousarray(b, dtype=np.float32)
    if a32.shape != b32.shape:
        return f"shape {a32.shape} != {b32.shape}"
    diff = np.flatnonzero((a32.view(np.uint32) != b32.view(np.uint32)).reshape(len(a32), -1).any(axis=1))
    if not len(diff):
        return None
    k = int(diff[0])

    def fmt(v) -> str:
        v = np.atleast_1d(np.asarray(v, dtype=np.float32))
        return "[" + ", ".join(f"{x:.9g} ({x.view(np.uint32):08x})" for x in v) + "]"

    return (f"first differing step {k} of {len(a32)}: e = {fmt(e[k])}; "
            f"{labels[0]} = {fmt(a32[k])}; {labels[1]} = {fmt(b32[k])}")
