"""The realisation table at one sample time: every realisation and style, emulated per target.

:func:`measure` runs the design at ``dt``, records the paper scenario's
controller inputs in closed loop, and measures each (realisation, style) with
:func:`measure_code` and the q31 build with
:func:`~pygen.analysis.bench.q31.measure_q31`; ratios are against
:data:`BASELINE` and the float32 default measured in the same run.
"""
from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np

from host_sim.pil import PilRunner, build_image, compile_controller, first_difference, paper_inputs
from host_sim.qemu_count import qemu_instruction_counts
from host_sim.timing import TIMING_MODELS
from pygen.analysis.bench.common import BenchError, dc_gain_error, host_outputs, rms_error, target_entry, write_sources
from pygen.analysis.bench.q31 import closed_loop_accuracy, measure_q31
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import config_from_dict
from pygen.core.targets import FIRMWARE_TARGETS, FPU_LESS_TARGETS
from pygen.design.pipeline import run_design

__all__ = ["BASELINE", "CONFIGS", "MAX_QEMU_STEPS", "MAX_STEPS", "DEFAULT_DTS",
           "measure_code", "qemu_cross_check", "measure"]

#: The (realisation, style) every ratio is against.
BASELINE = ("dense", "loops")
#: Every (realisation, style) the table measures.
CONFIGS = tuple((r, s) for r in ("dense", "delta", "modal") for s in ("loops", "straight"))
#: The paper scenario has 6,000 steps at 10 ms and 60,000 at 1 ms; a QEMU check picks that many of them.
MAX_QEMU_STEPS = 60_000
#: Most steps of the paper scenario one sample time may emulate: 1 ms. Every realisation runs them on
#: every target in unicorn (about 30 s of the machine here at 10 ms, 6,000 steps; ten times that at 1 ms).
MAX_STEPS = 60_000
#: s: the sample times measured when none are given.
DEFAULT_DTS = (0.01, 0.001)


def _emulate(target: str, work: Path, name: str, e: np.ndarray) -> tuple[Path, Any, PilRunner, Any]:
    """Compile the controller in ``work`` for ``target`` as the firmware does, link its PIL
    image and run it over ``e`` with the instruction counter: (object, image, runner, times)."""
    obj = compile_controller(target, work, name, work / target / "obj" / "controller")
    image = build_image(target, obj, work, name, work / target / "pil")
    runner = PilRunner(image, timing=True)
    return obj, image, runner, runner.run_timed(e)


def measure_code(code: Any, e: np.ndarray, targets, work: Path) -> dict[str, Any]:
    """Emulate ``code`` on ``targets`` over inputs ``e``: one row of the table (no ratios).

    Parameters
    ----------
    code : GeneratedCode
        A float32 build.
    e : ndarray, shape (n, NE)
        Recorded controller inputs.
    targets : sequence of str
        Targets to emulate.
    work : Path
        Directory for sources, objects and images.

    Returns
    -------
    dict
        Multiply-adds, DC-gain and RMS errors, and per target the timing and sizes.

    Raises
    ------
    BenchError
        When an emulated step differs from the host C build.
    """
    name = code.manifest.name
    write_sources(code, work)
    u_host, st_host = host_outputs(code, e)
    row: dict[str, Any] = {
        "realisation": code.manifest.realisation,
        "style": code.manifest.style,
        "multiply_adds": code.manifest.multiply_adds,
        "dc_gain_error": dc_gain_error(code),
        "rms_error": rms_error(code, e, u_host),
        "targets": {},
    }
    for target in targets:
        _obj, image, runner, times = _emulate(target, work, name, e)
        diff = first_difference(e, times.outputs, u_host, (target, "host C"))
        if diff or not np.array_equal(times.status, st_host):
            raise BenchError(f"{target} {row['realisation']}/{row['style']}: emulated step differs from the host C: "
                             f"{diff or 'statuses differ'}")
        row["targets"][target] = target_entry(image, runner, times, len(e))
    return row


def qemu_cross_check(code: Any, e: np.ndarray, targets, work: Path) -> dict[str, Any]:
    """Per-step instruction counts of ``code`` under QEMU against the PIL counter, on ``e``.

    Returns
    -------
    dict
        Per target: steps, steps with equal counts, the largest difference,
        whether the outputs are bit-identical, and the QEMU command.
    """
    name = code.manifest.name
    write_sources(code, work)
    out = {}
    for target in targets:
        obj, _image, _runner, times = _emulate(target, work, name, e)
        q = qemu_instruction_counts(target, obj, work, name, e, work / target / "qemu")
        out[target] = {
            "steps": int(len(e)),
            "equal_steps": int(np.sum(q.instructions == times.instructions)),
            "max_abs_difference": int(np.max(np.abs(q.instructions - times.instructions))),
            "outputs_identical": first_difference(e, q.outputs, times.outputs) is None
            and bool(np.array_equal(q.status, times.status)),
            "command": q.command,
        }
    return out


def _add_ratios(rows: list[dict[str, Any]]) -> None:
    base = next(r for r in rows if (r["realisation"], r["style"]) == BASELINE)
    default = next(r for r in rows if (r["realisation"], r["style"]) == ("modal", "straight")
                   and r.get("arithmetic", "float32") == "float32")
    for row in rows:
        for target, t in row["targets"].items():
            t["ratio_default_median"] = t["cycles"]["median"] / default["targets"][target]["cycles"]["median"]
            t["ratio_default_max"] = t["cycles"]["max"] / default["targets"][target]["cycles"]["max"]
            b = base["targets"][target]["cycles"]
            t["ratio_median"] = t["cycles"]["median"] / b["median"]
            t["ratio_max"] = t["cycles"]["max"] / b["max"]


def measure(dt: float, targets=FIRMWARE_TARGETS, work: Path | None = None, configs=CONFIGS,
            qemu_steps: int = 0, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The whole table at sample time ``dt`` (plain data, JSON-ready).

    Parameters
    ----------
    dt : float
        Controller period [s] (overrides the paper design's).
    targets : sequence of str
        Targets to emulate.
    work : Path, optional
        Keep the sources, objects and images here (default: a temporary directory).
    configs : sequence of (str, str)
        (realisation, style) pairs; :data:`BASELINE` is always added.
    qemu_steps : int
        With ``qemu_steps > 0`` the default realisation's counts are also
        checked under QEMU on that many steps.
    log : callable, optional
        Called with the name of each stage as it starts.

    Returns
    -------
    dict
        The rows (float32 then q31) with ratios, the closed-loop accuracy, the
        q31 formats, the timing tables used and the QEMU check.
    """
    log = log or (lambda stage: None)
    if BASELINE not in configs:
        configs = (BASELINE, *configs)
    own = None
    if work is None:
        own = tempfile.TemporaryDirectory(prefix="pygen-bench-")
        work = Path(own.name)
    try:
        log(f"dt {dt:g} s: designing")
        design = run_design(config_from_dict({"discretisation": {"dt": dt}}))
        default = generate(spec_from_design(design))
        log(f"dt {dt:g} s: recording the paper scenario's inputs")
        rec = paper_inputs(design, default)
        rows = []
        where = ", ".join(targets)
        for real, style in configs:
            log(f"dt {dt:g} s: {real}/{style} on {where} ({len(rec.e)} steps)")
            code = generate(spec_from_design(design, realisation=real, style=style))
            rows.append(measure_code(code, rec.e, targets, Path(work) / f"dt{dt:g}" / f"{real}-{style}"))
        q31_where = ", ".join(t for t in targets if t in FPU_LESS_TARGETS) or "no FPU-less target (skipped)"
        log(f"dt {dt:g} s: modal/q31 on {q31_where} ({len(rec.e)} steps)")
        q31 = generate(dataclasses.replace(spec_from_design(design), arithmetic="q31"))
        rows += measure_q31(q31, rec.e, targets, Path(work) / f"dt{dt:g}" / "modal-q31")
        _add_ratios(rows)
        log(f"dt {dt:g} s: closed-loop accuracy against the float64 design")
        accuracy = closed_loop_accuracy(design, default, q31)
        qemu = None
        if qemu_steps > 0:
            log(f"dt {dt:g} s: QEMU cross-check ({qemu_steps} steps)")
            pick = np.linspace(0, len(rec.e) - 1, qemu_steps).round().astype(int)
            qemu = qemu_cross_check(default, rec.e[pick], targets, Path(work) / f"dt{dt:g}" / "qemu")
    finally:
        if own is not None:
            own.cleanup()
    return {
        "dt": dt,
        "steps": int(len(rec.e)),
        "inputs": rec.source,
        "baseline": "/".join(BASELINE),
        "default": f"{default.manifest.realisation}/{default.manifest.style}",
        "qemu": qemu,
        "accuracy": accuracy,
        "q31_formats": {"e_frac": q31.q31.e_frac, "u_frac": q31.q31.u_frac, "state_frac": list(q31.q31.state_frac)},
        "timing": {t: {"core": TIMING_MODELS[t].core, "source": TIMING_MODELS[t].source,
                       "assumptions": TIMING_MODELS[t].assumptions} for t in targets},
        "rows": rows,
    }
