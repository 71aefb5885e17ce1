"""Recorded controller inputs and the bitwise comparison of two output sequences."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from host_sim.plant_fast import nonlinear_plant
from host_sim.scenarios import get_scenario
from host_sim.controllers import CController
from host_sim.simulate import simulate
from pygen.codegen.render import GeneratedCode
from pygen.design.pipeline import Design

__all__ = ["RecordedInputs", "paper_inputs", "first_difference"]


@dataclass(frozen=True)
class RecordedInputs:
    """Controller inputs of one closed-loop run, exactly as fed, and the host C controller's answers.

    Attributes
    ----------
    e : numpy.ndarray
        Inputs, (n, NE) float32.
    u : numpy.ndarray
        The host C controller's outputs, (n, NU) float32.
    status : numpy.ndarray or None
        Its statuses, (n,) int32 (``None`` if the run did not record them).
    source : str
        Where the inputs come from, for reports.
    """

    e: np.ndarray
    u: np.ndarray
    status: np.ndarray | None
    source: str


def paper_inputs(design: Design, code: GeneratedCode, scenario: str = "paper") -> RecordedInputs:
    """Run a scenario in closed loop and record what the controller was fed.

    Parameters
    ----------
    design : Design
        The design (its config's plant is simulated, nonlinear).
    code : GeneratedCode
        The generated C, built for the host.
    scenario : str, optional
        Scenario name (:func:`host_sim.scenarios.get_scenario`).

    Returns
    -------
    RecordedInputs
    """

    res = simulate(CController.from_code(code), nonlinear_plant(design.config.plant), get_scenario(scenario))
    status = None if res.status is None else np.asarray(res.status, dtype=np.int32)
    return RecordedInputs(np.asarray(res.e, dtype=np.float32), res.force.astype(np.float32), status,
                          f"host_sim.simulate: nonlinear plant, '{scenario}' scenario, host C controller")


def first_difference(e: np.ndarray, a: np.ndarray, b: np.ndarray, labels: Sequence[str] = ("a", "b")) -> str | None:
    """Compare two output sequences bit for bit.

    Parameters
    ----------
    e : numpy.ndarray
        The inputs, (n, NE), for the message.
    a, b : numpy.ndarray
        Outputs, (n, NU), compared as float32 bit patterns.
    labels : sequence of str, optional
        Names of `a` and `b` in the message.

    Returns
    -------
    str or None
        ``None`` if `a` and `b` are bitwise equal, else a message naming the first
        differing step, its input and both outputs (values and hex).

    Examples
    --------
    >>> import numpy as np
    >>> first_difference(np.zeros((2, 1)), np.array([[1.0], [2.0]]), np.array([[1.0], [2.0]])) is None
    True
    """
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
