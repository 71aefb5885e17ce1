"""The bench result as the text table ``pygen bench`` prints."""
from __future__ import annotations

from typing import Any

__all__ = ["format_table"]


def _is_compare(function: str) -> bool:
    """libgcc's soft-float comparison helpers (``__aeabi_fcmp*``, ``__aeabi_cf*cmp*``, ``__*sf2``)."""
    return "cmp" in function or (function.endswith("sf2") and not function.startswith(("__add", "__sub", "__mul", "__div")))


def _row_lines(result: dict[str, Any]) -> list[str]:
    """One line per (row, target): MACs, errors, instructions, cycles, ratios, sizes."""
    lines = []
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
    return lines


def _default_lines(result: dict[str, Any]) -> list[str]:
    """Where the default realisation's flash, RAM, stack and cycles go, per target."""
    default = next((r for r in result["rows"] if f"{r['realisation']}/{r['style']}" == result["default"]), None)
    if default is None:
        return []
    lines = [f"default {result['default']}: flash = text+rodata of the object (+ libgcc/libc helpers it "
             "pulls in); RAM = state struct + .data/.bss; stack = NAME_step frame (.su) / measured incl. helpers"]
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
    return lines


def _q31_lines(result: dict[str, Any]) -> list[str]:
    """The q31 rows against the float32 default."""
    q31_rows = [r for r in result["rows"] if r.get("arithmetic") == "q31"]
    if not q31_rows:
        return []
    lines = [f"q31 against the float32 default {result['default']} (same run, same inputs), median (max) cycles:"]
    for row in q31_rows:
        lines.append(f"  {row['label']:<14} " + "; ".join(
            f"{target} {t['cycles']['median']:.0f} ({t['cycles']['max']}) = {t['ratio_default_median']:.3f}x "
            f"({t['ratio_default_max']:.3f}x), flash {t['flash']} B (+{t['helper_flash']} helpers)"
            for target, t in row["targets"].items()))
    return lines


def format_table(result: dict[str, Any]) -> str:
    """Human-readable table of one :func:`pygen.analysis.bench.measure` result."""
    lines = [
        f"dt {result['dt']:g} s: {result['steps']} steps; inputs: {result['inputs']}",
        f"cycles are estimates from per-instruction timing tables; ratios against {result['baseline']} "
        "(same run, same inputs)",
        f"{'realisation':<15} {'MACs':>4} {'DC err':>9} {'RMS err':>9}  {'target':<10} {'insns min/med/max':>19} "
        f"{'cycles min/med/max':>20} {'x base med':>10} {'x base max':>10} {'flash':>6} {'RAM':>4} {'stack':>5}",
    ]
    lines += _row_lines(result)
    lines += _default_lines(result)
    lines += _q31_lines(result)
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
