"""The bench's q31 rows: the default realisation in Q31 arithmetic, emulated and checked.

Kept apart from the float32 rows (:mod:`~pygen.analysis.bench.measure`) so
the q31 measurement can change on its own.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from host_sim.metrics import deviation
from host_sim.pil import PilRunner, build_image, compile_controller, first_difference
from host_sim.plant_fast import nonlinear_plant
from host_sim.reference_q31 import Q31Reference, q_from_f32
from host_sim.scenarios import get_scenario
from host_sim.controllers import CController, Float64Controller
from host_sim.simulate import simulate
from pygen.analysis.bench.common import BenchError, dc_gain_error, host_outputs, rms_error, target_entry, write_sources
from pygen.codegen.q31 import quantised_realisation
from pygen.core.targets import Q31_TARGETS

__all__ = ["Q31_ROWS", "dc_gain_error_q31", "measure_q31", "closed_loop_accuracy", "ExactStepQuantisedIO"]

#: q31 rows (pygen.codegen.q31): the same default realisation through the float API and the integer entry.
Q31_ROWS = (("step", "modal/q31"), ("step_q31", "modal/q31 int"))


def dc_gain_error_q31(code: Any) -> float:
    """:func:`~pygen.analysis.bench.common.dc_gain_error` of a q31 build.

    Uses the coefficients the integer step uses (mantissas at their scales,
    :func:`pygen.codegen.q31.quantised_realisation`).
    """
    A, B, C, D = code.manifest.controller.arrays()
    n, ne = B.shape
    g64 = D + C @ np.linalg.solve(np.eye(n) - A, B)
    q = quantised_realisation(code.q31, n, ne, C.shape[0])
    gq = q["D"] + q["C"] @ np.linalg.solve(-q["F"], q["B"])
    return float(np.linalg.norm(gq - g64, 2) / np.linalg.norm(g64, 2))


def _integer_twin(code: Any, e32: np.ndarray, u_host: np.ndarray, st_host: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The integer twin's inputs and outputs on ``e32``, checked against the host C."""
    twin = Q31Reference(code.q31, code.safety.fault_after)
    eq = q_from_f32(e32.view(np.uint32), code.q31.e_frac).astype(np.int32)
    uq = np.empty((len(e32), twin.nu), dtype=np.int64)
    st_twin = np.empty(len(e32), dtype=np.int32)
    for k in range(len(e32)):
        u_k, s_k = twin.step_f32(e32[k:k + 1])
        st_twin[k] = s_k[0]
        uq[k] = twin.u_last[0]
        if first_difference(e32[k:k + 1], u_k, u_host[k:k + 1]) is not None:
            raise BenchError(f"q31 host C and integer twin differ at step {k}")
    if not np.array_equal(st_twin, st_host):
        raise BenchError("q31 host C and integer twin statuses differ")
    return eq, uq


def measure_q31(code: Any, e: np.ndarray, targets, work: Path) -> list[dict[str, Any]]:
    """The q31 rows of the table.

    ``code`` (a q31 build) is emulated through ``NAME_step`` on ``e`` and
    through ``NAME_step_q31`` on the same inputs converted to integers; both
    are checked bit for bit against the host C build and the integer twin
    (:mod:`host_sim.reference_q31`).

    Parameters
    ----------
    code : GeneratedCode
        A q31 build.
    e : ndarray, shape (n, NE)
        Recorded controller inputs.
    targets : sequence of str
        Targets to emulate (those without q31 support are skipped).
    work : Path
        Directory for sources, objects and images.

    Returns
    -------
    list of dict
        One row per entry of :data:`Q31_ROWS` (no ratios yet).
    """
    name = code.manifest.name
    write_sources(code, work)
    e32 = np.ascontiguousarray(e, dtype=np.float32)
    u_host, st_host = host_outputs(code, e32)
    eq, uq = _integer_twin(code, e32, u_host, st_host)
    q31_targets = [t for t in targets if t in Q31_TARGETS]
    objects = {t: compile_controller(t, work, name, work / t / "obj" / "controller") for t in q31_targets}
    rows = []
    for entry, label in Q31_ROWS:
        row: dict[str, Any] = {
            "realisation": "modal", "style": "straight", "arithmetic": "q31", "entry": entry, "label": label,
            "multiply_adds": sum(1 for s in code.q31.outputs + code.q31.states for _t in s.terms),
            "dc_gain_error": dc_gain_error_q31(code),
            "rms_error": rms_error(code, e32, u_host),
            "targets": {},
        }
        for target in q31_targets:  # both entries link the same object
            image = build_image(target, objects[target], work, name, work / target / f"pil-{entry}", entry=entry)
            runner = PilRunner(image, timing=True)
            times = runner.run_timed(e32 if entry == "step" else eq)
            same = (first_difference(e32, times.outputs, u_host) is None if entry == "step"
                    else np.array_equal(times.outputs.astype(np.int64), uq))
            if not same or not np.array_equal(times.status, st_host):
                raise BenchError(f"{target} q31 {entry}: emulated step differs from the host C / integer twin")
            row["targets"][target] = target_entry(image, runner, times, len(e))
        rows.append(row)
    return rows


@dataclass
class ExactStepQuantisedIO(Float64Controller):
    """The float64 step fed float32 ``e`` (rounded half away from zero to ``e_frac`` fraction
    bits when given, as the q31 step sees it), its force rounded to float32 as the float API
    returns it: exact arithmetic behind the API's own input and output quantisation, a floor
    no arithmetic behind that API is expected to beat."""

    e_frac: int | None = None

    def step(self, e: np.ndarray) -> np.ndarray:
        """One exact step on the quantised ``e``; the force rounded to float32 (as float64)."""
        e = np.asarray(e, dtype=np.float32).astype(np.float64)
        if self.e_frac is not None:
            e = np.where(e < 0, -1.0, 1.0) * np.floor(np.abs(e) * 2.0**self.e_frac + 0.5) * 2.0**-self.e_frac
        return np.asarray(super().step(e), dtype=np.float32).astype(np.float64)


def closed_loop_accuracy(design: Any, default: Any, q31: Any, scenario: str = "paper") -> dict[str, Any]:
    """Float32 and q31 against the float64 design in closed loop with the nonlinear plant.

    Parameters
    ----------
    design : Design
        The design both builds come from.
    default, q31 : GeneratedCode
        Its float32 default build and its q31 build.
    scenario : str
        The host_sim scenario to fly.

    Returns
    -------
    dict
        Per build (``float32``, ``q31``): max |dv|, max |d angle| against the
        float64 design (same guards and limits) and the DC-gain error; and the same
        for exact arithmetic behind each build's I/O (:class:`ExactStepQuantisedIO`,
        DC-gain error 0 by construction): ``float64, float32 I/O`` and ``float64, q31
        I/O`` (``e`` at the q31 input format too), the floors of the two builds' figures.
    """
    plant = nonlinear_plant(design.config.plant)
    sc = get_scenario(scenario)
    ref = simulate(Float64Controller.from_code(default), plant, sc)

    def exact(e_frac: int | None) -> ExactStepQuantisedIO:
        twin = Float64Controller.from_code(default)  # its own state, not shared with the reference run
        return ExactStepQuantisedIO(inner=twin.inner, dt=twin.dt, e_frac=e_frac)

    runs = (("float32", CController.from_code(default), dc_gain_error(default)),
            ("q31", CController.from_code(q31), dc_gain_error_q31(q31)),
            ("float64, float32 I/O", exact(None), 0.0), ("float64, q31 I/O", exact(q31.q31.e_frac), 0.0))
    out = {}
    for label, controller, dc in runs:
        dev = deviation(simulate(controller, plant, sc), ref)
        out[label] = {"max_dv": dev.max_dv, "max_dangle_deg": dev.max_dangle_deg, "dc_gain_error": dc}
    return out
