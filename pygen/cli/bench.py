"""``pygen bench``: the realisation table, measured on the emulated targets.

For each sample time (``--dt``, default 10 ms and 1 ms) the paper design is
run, the paper scenario is simulated in closed loop with the default
controller (nonlinear plant, host C build) and its recorded controller inputs
drive every realisation and code style:

* multiply-adds from the manifest;
* per target, the controller object compiled exactly as for the firmware and
  run in the emulator (:mod:`host_sim.pil`): exact instructions per step and
  estimated cycles (min / median / max over the scenario; timing tables of
  :mod:`host_sim.timing`), flash (text + rodata of the object), RAM (state
  struct + .data/.bss), stack of the step (``.su``) -- the outputs are checked
  bit for bit against the host C build on the way;
* float32 error against the float64 design: DC-gain error of the
  float32-rounded coefficients (relative spectral norm of the gain difference)
  and output RMS error on the recorded inputs (host C vs the float64 design
  with the same safety logic, relative to the RMS of the float64 output minus
  the hover trim).

Ratios are against the ``dense``/``loops`` baseline measured in the same run.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from host_sim.cffi_build import build_host_module
from host_sim.metrics import deviation
from host_sim.pil import PilRunner, build_image, compile_controller, first_difference, paper_inputs
from host_sim.plant_fast import nonlinear_plant
from host_sim.qemu_count import qemu_instruction_counts
from host_sim.reference import Float64Controller
from host_sim.reference_q31 import Q31Reference, q_from_f32
from host_sim.scenarios import get_scenario
from host_sim.simulate import CController, DoubleController, simulate
from host_sim.timing import TIMING_MODELS
from pygen.codegen.q31 import quantised_realisation
from pygen.codegen.render import generate, spec_from_design
from pygen.codegen.render_q31 import Q31_TARGETS
from pygen.core.config import config_from_dict
from pygen.core.errors import ConfigError, PygenError, shown
from pygen.core.output_dir import prepare_output_dir, write_output_dir
from pygen.core.targets import FIRMWARE_TARGETS
from pygen.design.pipeline import run_design

__all__ = [
    "add_arguments",
    "run",
    "BASELINE",
    "CONFIGS",
    "MCU_TARGETS",
    "BenchError",
    "dc_gain_error",
    "rms_error",
    "host_outputs",
    "measure_code",
    "qemu_cross_check",
    "measure",
    "format_table",
    "dc_gain_error_q31",
    "measure_q31",
    "closed_loop_accuracy",
    "Q31_ROWS",
]

# q31 rows (pygen.codegen.q31): the same default realisation through the float API and the integer entry
Q31_ROWS = (("step", "modal/q31"), ("step_q31", "modal/q31 int"))

BASELINE = ("dense", "loops")
CONFIGS = tuple((r, s) for r in ("dense", "delta", "modal") for s in ("loops", "straight"))
MCU_TARGETS = FIRMWARE_TARGETS
# The paper scenario has 6,000 steps at 10 ms and 60,000 at 1 ms; --qemu picks that many of them.
_MAX_QEMU_STEPS = 60_000


class BenchError(PygenError, RuntimeError):
    """A measurement could not be made (or the emulated target disagreed with the host)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dt", metavar="SECONDS", action="append", default=None,
                   help="controller period; repeat for several (default: 0.01 and 0.001)")
    p.add_argument("--target", action="append", default=None,
                   help=f"one of {', '.join(MCU_TARGETS)}; repeat for several (default: all)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--keep", metavar="DIR", default=None,
                   help="keep the objects and PIL images in DIR (as pygen build --out keeps its output)")
    p.add_argument("--force", action="store_true",
                   help="let --keep be an existing directory that pygen did not write (other files are kept)")
    p.add_argument("--qemu", metavar="STEPS", type=int, default=0,
                   help="also count the default's instructions under QEMU on STEPS steps and compare")


def dc_gain_error(code: Any) -> float:
    """Relative DC-gain error of the float32-rounded realisation against the float64 design.

    ``||G32 - G64||_2 / ||G64||_2`` with ``G64 = D + C (I - A)^-1 B`` of the
    design and ``G32`` the same for the realised coefficients rounded to
    float32 (``D - C F^-1 B`` in increment form), evaluated in float64.
    """
    K = code.manifest.controller
    A, B, C, D = K.arrays()
    n = len(A)
    g64 = D + C @ np.linalg.solve(np.eye(n) - A, B)
    r = code.realisation
    F, B32, C32, D32 = (np.asarray(m, dtype=np.float64).astype(np.float32).astype(np.float64) for m in (r.F, r.B, r.C, r.D))
    minus_f = -F if r.incremental else np.eye(n) - F
    g32 = D32 + C32 @ np.linalg.solve(minus_f, B32)
    return float(np.linalg.norm(g32 - g64, 2) / np.linalg.norm(g64, 2))


def dc_gain_error_q31(code: Any) -> float:
    """:func:`dc_gain_error` of a q31 build: the coefficients the integer step uses
    (mantissas at their scales, :func:`pygen.codegen.q31.quantised_realisation`)."""

    K = code.manifest.controller
    A, B, C, D = K.arrays()
    n, ne = B.shape
    g64 = D + C @ np.linalg.solve(np.eye(n) - A, B)
    q = quantised_realisation(code.q31, n, ne, C.shape[0])
    gq = q["D"] + q["C"] @ np.linalg.solve(-q["F"], q["B"])
    return float(np.linalg.norm(gq - g64, 2) / np.linalg.norm(g64, 2))


def host_outputs(code: Any, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The host C build stepped over ``e`` (n, NE): (u float32 (n, NU), status (n,))."""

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
    """Output RMS error of ``u32`` (the float32 C on ``e``) against the float64 design
    (:class:`host_sim.reference.Float64Controller`, same safety logic), relative to
    the RMS of the float64 output minus the hover trim."""

    ref = Float64Controller.from_generated(code)
    e64 = np.asarray(e, dtype=np.float64)
    u64 = np.array([ref.step(row) for row in e64])
    trim = np.asarray(code.manifest.trim.float64, dtype=float)
    scale = math.sqrt(float(np.mean((u64 - trim) ** 2)))
    return math.sqrt(float(np.mean((np.asarray(u32, float) - u64) ** 2))) / scale


def _write_sources(code: Any, work: Path) -> None:
    work.mkdir(parents=True, exist_ok=True)
    for fname, text in code.files.items():
        (work / fname).write_text(text, encoding="utf-8")


def _target_entry(image: Any, runner: Any, times: Any, steps: int) -> dict[str, Any]:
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


def measure_code(code: Any, e: np.ndarray, targets, work: Path) -> dict[str, Any]:
    """Emulate ``code`` on ``targets`` over inputs ``e``: one row of the table (no ratios)."""

    name = code.manifest.name
    _write_sources(code, work)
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
        obj = compile_controller(target, work, name, work / target / "obj" / "controller")
        image = build_image(target, obj, work, name, work / target / "pil")
        runner = PilRunner(image, timing=True)
        times = runner.run_timed(e)
        diff = first_difference(e, times.outputs, u_host, (target, "host C"))
        if diff or not np.array_equal(times.status, st_host):
            raise BenchError(f"{target} {row['realisation']}/{row['style']}: emulated step differs from the host C: "
                             f"{diff or 'statuses differ'}")
        row["targets"][target] = _target_entry(image, runner, times, len(e))
    return row


def measure_q31(code: Any, e: np.ndarray, targets, work: Path) -> list[dict[str, Any]]:
    """The q31 rows: ``code`` (a q31 build) emulated through ``NAME_step`` on ``e`` and
    through ``NAME_step_q31`` on the same inputs converted to integers; both checked bit
    for bit against the host C build and the integer twin (:mod:`host_sim.reference_q31`)."""


    name = code.manifest.name
    _write_sources(code, work)
    e32 = np.ascontiguousarray(e, dtype=np.float32)
    u_host, st_host = host_outputs(code, e32)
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
            row["targets"][target] = _target_entry(image, runner, times, len(e))
        rows.append(row)
    return rows


def closed_loop_accuracy(design: Any, default: Any, q31: Any, scenario: str = "paper") -> dict[str, Any]:
    """Max |dv| and |d angle| against the float64 design (same guards and limits) in closed
    loop with the nonlinear plant, for the float32 default and its q31 build, with the
    DC-gain errors of both."""

    plant = nonlinear_plant(design.config.plant)
    sc = get_scenario(scenario)
    ref = simulate(DoubleController.from_code(default), plant, sc)
    out = {}
    for label, code, dc in (("float32", default, dc_gain_error(default)), ("q31", q31, dc_gain_error_q31(q31))):
        dev = deviation(simulate(CController.from_code(code), plant, sc), ref)
        out[label] = {"max_dv": dev.max_dv, "max_dangle_deg": dev.max_dangle_deg, "dc_gain_error": dc}
    return out


def qemu_cross_check(code: Any, e: np.ndarray, targets, work: Path) -> dict[str, Any]:
    """Per-step instruction counts of ``code`` under QEMU against the PIL counter, on ``e``."""

    name = code.manifest.name
    _write_sources(code, work)
    out = {}
    for target in targets:
        obj = compile_controller(target, work, name, work / target / "obj" / "controller")
        times = PilRunner(build_image(target, obj, work, name, work / target / "pil"), timing=True).run_timed(e)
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


def measure(dt: float, targets=MCU_TARGETS, work: Path | None = None, configs=CONFIGS,
            qemu_steps: int = 0) -> dict[str, Any]:
    """The whole table at sample time ``dt`` (plain data, JSON-ready); with ``qemu_steps``
    the default realisation's counts are also checked under QEMU on that many steps."""


    if BASELINE not in configs:
        configs = (BASELINE, *configs)
    own = None
    if work is None:
        own = tempfile.TemporaryDirectory(prefix="pygen-bench-")
        work = Path(own.name)
    try:
        design = run_design(config_from_dict({"discretisation": {"dt": dt}}))
        default = generate(spec_from_design(design))
        rec = paper_inputs(design, default)
        rows = []
        for real, style in configs:
            code = generate(spec_from_design(design, realisation=real, style=style))
            rows.append(measure_code(code, rec.e, targets, Path(work) / f"dt{dt:g}" / f"{real}-{style}"))
        q31 = generate(dataclasses.replace(spec_from_design(design), arithmetic="q31"))
        rows += measure_q31(q31, rec.e, targets, Path(work) / f"dt{dt:g}" / "modal-q31")
        _add_ratios(rows)
        accuracy = closed_loop_accuracy(design, default, q31)
        qemu = None
        if qemu_steps > 0:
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


def format_table(result: dict[str, Any]) -> str:
    """Human-readable table of one :func:`measure` result."""
    lines = [
        f"dt {result['dt']:g} s: {result['steps']} steps; inputs: {result['inputs']}",
        f"cycles are estimates from per-instruction timing tables; ratios against {result['baseline']} "
        "(same run, same inputs)",
        f"{'realisation':<15} {'MACs':>4} {'DC err':>9} {'RMS err':>9}  {'target':<10} {'insns min/med/max':>19} "
        f"{'cycles min/med/max':>20} {'x base med':>10} {'x base max':>10} {'flash':>6} {'RAM':>4} {'stack':>5}",
    ]
    for row in result["rows"]:
        first = True
        for target, t in row["targets"].items():
            label = row.get("label") or f"{row['realisation']}/{row['style']}"
            head = (f"{label:<15} {row['multiply_adds']:>4} "
                    f"{row['dc_gain_error']:>9.2e} {row['rms_error']:>9.2e}") if first else " " * 40
            i, c = t["instructions"], t["cycles"]
            lines.append(
                f"{head}  {target:<10} {i['min']:>5}/{i['median']:>6.0f}/{i['max']:>6} "
                f"{c['min']:>6}/{c['median']:>6.0f}/{c['max']:>6} {t['ratio_median']:>10.3f} {t['ratio_max']:>10.3f} "
                f"{t['flash']:>6} {t['ram']:>4} {t['stack']:>5}"
            )
            first = False
    default = next((r for r in result["rows"] if f"{r['realisation']}/{r['style']}" == result["default"]), None)
    if default is not None:
        lines.append(f"default {result['default']}: flash = text+rodata of the object (+ libgcc/libc helpers it "
                     "pulls in); RAM = state struct + .data/.bss; stack = NAME_step frame (.su) / measured incl. helpers")
        for target, t in default["targets"].items():
            fns = t["functions"]
            total = sum(f["cycles"] for f in fns.values()) or 1.0
            compares = sum(f["cycles"] for k, f in fns.items() if _is_compare(k))
            top = sorted(fns.items(), key=lambda kv: -kv[1]["cycles"])[:3]
            lines.append(
                f"  {target:<10} flash {t['flash']} B (+{t['helper_flash']} helpers), step function {t['step_text']} B; "
                f"RAM {t['ram']} B (state {t['state_bytes']}); stack {t['stack']} / {t['stack_measured']} B; cycles/step: "
                + ", ".join(f"{k} {f['cycles']:.0f} ({100 * f['cycles'] / total:.0f}%)" for k, f in top)
                + (f", soft-float compares {compares:.0f} ({100 * compares / total:.0f}%)" if compares else "")
            )
    q31_rows = [r for r in result["rows"] if r.get("arithmetic") == "q31"]
    if q31_rows:
        lines.append(f"q31 against the float32 default {result['default']} (same run, same inputs), median (max) cycles:")
        for row in q31_rows:
            lines.append(f"  {row['label']:<14} " + "; ".join(
                f"{target} {t['cycles']['median']:.0f} ({t['cycles']['max']}) = {t['ratio_default_median']:.3f}x "
                f"({t['ratio_default_max']:.3f}x), flash {t['flash']} B (+{t['helper_flash']} helpers)"
                for target, t in row["targets"].items()))
    if result.get("accuracy"):
        lines.append("closed loop vs the float64 design (paper scenario, nonlinear plant): "
                     + "; ".join(f"{k}: max |dv| {a['max_dv']:.3g} m/s, max |d angle| {a['max_dangle_deg']:.3g} deg, "
                                 f"DC-gain error {a['dc_gain_error']:.2g}" for k, a in result["accuracy"].items()))
    if result.get("qemu"):
        lines.append("instruction counts vs QEMU single-step exec trace (default realisation): " + "; ".join(
            f"{t}: {q['equal_steps']}/{q['steps']} steps equal, max |diff| {q['max_abs_difference']}, "
            f"outputs {'bit-identical' if q['outputs_identical'] else 'DIFFER'}" for t, q in result["qemu"].items()))
    lines.append("timing tables: " + "; ".join(f"{v['core']}: {v['source']} ({v['assumptions']})"
                                               for v in result["timing"].values()))
    return "\n".join(lines)


def _is_compare(function: str) -> bool:
    """libgcc's soft-float comparison helpers (``__aeabi_fcmp*``, ``__aeabi_cf*cmp*``, ``__*sf2``)."""
    return "cmp" in function or (function.endswith("sf2") and not function.startswith(("__add", "__sub", "__mul", "__div")))


def _dts(values) -> list[float]:
    out = []
    for text in values or ("0.01", "0.001"):
        try:
            v = float(text)
        except ValueError:
            raise ConfigError(f"--dt: expected a number of seconds, got {shown(text)}") from None
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"--dt: must be a positive number of seconds, got {shown(text)}")
        out.append(v)
    return out


def run(args: argparse.Namespace) -> int:
    dts = _dts(args.dt)
    targets = tuple(args.target or MCU_TARGETS)
    for t in targets:
        if t not in MCU_TARGETS:
            raise ConfigError(f"--target: unknown target {shown(t)}; choose one of {', '.join(MCU_TARGETS)}")
    start = time.perf_counter()
    if not 0 <= args.qemu <= _MAX_QEMU_STEPS:
        raise ConfigError(f"--qemu: expected a number of steps in [0, {_MAX_QEMU_STEPS}], got {shown(args.qemu)}")
    # --keep follows pygen build --out: checked before any work, only pygen's own files replaced
    keep = prepare_output_dir(args.keep, "bench", force=args.force) if args.keep is not None else None
    results: list = []

    def measure_all(directory: Path | None) -> None:
        results.extend(measure(dt, targets, directory, qemu_steps=args.qemu) for dt in dts)

    if keep is not None:
        write_output_dir(keep, measure_all)
    else:
        measure_all(None)
    if args.json:
        print(json.dumps({"results": results}, indent=1))
        return 0
    for res in results:
        print(format_table(res))
        print()
    print(f"pygen bench: {len(results)} sample time(s), {time.perf_counter() - start:.1f} s")
    return 0
