"""Template context and manifest record of the q31 (fixed-point) step.

:func:`pygen.codegen.render.generate` calls :func:`render_q31` for ``arithmetic =
"q31"``: the scaling of :func:`pygen.codegen.q31.q31_program` is formatted here into
C expressions, and ``templates/controller_q31.{c,h}.j2`` only loop over them.
"""
from __future__ import annotations

from typing import Any

import jinja2

from pygen.codegen.c_printer import signed_sum
from pygen.codegen.context import TEMPLATE_CDEF
from pygen.codegen.float32 import to_f32
from pygen.codegen.q31 import Q31Program, QSum, q31_program
from pygen.codegen.realise import Realisation
from pygen.codegen.safety import Safety

__all__ = ["render_q31", "q31_manifest", "sum_expression", "shifted_expression", "output_expression"]

_C_VARS = {"v": "v", "e": "e", "u": "uq", "d": "d"}


def _int64(value: int) -> str:
    return f"INT64_C({value})"


def sum_expression(s: QSum, name: str) -> str:
    """``m0 * var0 + ...`` in int64, products 32 x 32 -> 64, then the constant (``name``: the C prefix)."""
    parts = []
    for t in s.terms:
        # the variable first: GCC then makes it the ARM7 multiplier operand Rs, whose
        # magnitude sets the early termination (small signals multiply faster)
        if t.var == "w":  # the low-word term of a view (pygen.codegen.q31.refine_terms)
            # w <= LOW_MAX and |mantissa| <= 2^15: the product fits int32, one MUL
            prod = f"(int64_t)({name}_s32((uint32_t)x[{t.index}] >> 16) * {abs(t.mantissa)})"
        else:
            prod = f"(int64_t){_C_VARS[t.var]}[{t.index}] * {abs(t.mantissa)}"
        parts.append((t.mantissa < 0, prod))
    if s.constant:
        parts.append((s.constant < 0, _int64(abs(s.constant))))
    return signed_sum(parts) or _int64(0)


def shifted_expression(s: QSum, name: str, var: str = "acc") -> str:
    """``var`` moved from the accumulator scale to the destination format (rounding half up):
    an arithmetic shift through ``NAME_asr64``, which shifts no signed value (MISRA C:2012 10.1)."""
    if s.shift > 0:
        return f"{name}_asr64({var} + {_int64(1 << (s.shift - 1))}, {s.shift}u)"
    if s.shift < 0:
        return f"({var} * {_int64(1 << -s.shift)})"
    return var


def output_expression(shift: int, name: str, var: str = "acc") -> str:
    """The int32 ``var >> shift`` of a clamped output (the value fits int32). Up to 32 bits the
    low word of a logical shift of the two's-complement bits is the arithmetic shift's, and it
    costs the same; beyond, ``NAME_asr64``."""
    if shift == 0:
        return f"(int32_t){var}"
    if shift <= 32:
        return f"{name}_s32((uint32_t)((uint64_t){var} >> {shift}))"
    return f"(int32_t){name}_asr64({var}, {shift}u)"


def clamp_thresholds(s: QSum, u_min_q: int, u_max_q: int) -> tuple[int, int]:
    """The clamp's ``above`` and ``below`` of an output sum: ``acc >= above`` exactly when
    ``acc >> shift > u_max_q``, ``acc < below`` exactly when it is below ``u_min_q``, for every
    ``acc`` the sum reaches (``[-bound, bound]`` plus the shift's rounding). A limit beyond that
    reach is moved to its edge: the test is the same on every reachable ``acc``, the constant
    stays an int64 (``(u_max_q + 1) 2^shift`` alone may not) and the high-word window between
    the two lies inside the reach, under 2^31 wide, so its one unsigned compare is exact."""
    rounding = 1 << (s.shift - 1) if s.shift > 0 else 0
    lowest, highest = -s.bound + rounding, s.bound + rounding
    return min((u_max_q + 1) << s.shift, highest + 1), max(u_min_q << s.shift, lowest)


def core_order(prog: Q31Program, name: str) -> list[dict[str, Any]]:
    """The step's statements in order: each output, then every state whose views are all
    formed (a view just before its first use), so that each state is loaded once and its
    update follows its last use while its view is still in a register. The frozen
    (integrator-like) states are advanced at once too and put back at the end when an output
    saturated (anti-windup), so that no view or input has to live until the last output.
    Short live ranges keep the 64-bit sums in registers on ARM7."""
    items: list[dict[str, Any]] = []
    formed: set[int] = set()
    bound_hi = prog.bound_hi
    slot = {i: k for k, i in enumerate(prog.freeze)}

    def views(s: QSum) -> None:
        for j in sorted({t.index for t in s.terms if t.var in ("v", "w")} | ({s.index} if s.target == "x" else set())):
            if j not in formed:
                formed.add(j)
                items.append({"kind": "view", "index": j, "slot": slot.get(j)})

    def block(kind: str, s: QSum) -> dict[str, Any]:
        item = {"kind": kind, "index": s.index, "scale": s.scale, "expr": sum_expression(s, name),
                "shifted": shifted_expression(s, name), "shift": s.shift,
                "slot": slot.get(s.index)}
        if kind != "output":  # an output's index is not a state's (NU may exceed NX)
            item["bound_hi"] = bound_hi[s.index]
        if kind == "output":  # outputs shift right (their scale is at least u_frac)
            above, below = clamp_thresholds(s, prog.u_min_q[s.index], prog.u_max_q[s.index])
            item["rounding"] = f" + {_int64(1 << (s.shift - 1))}" if s.shift > 0 else ""
            item["above"] = _int64(above)
            item["below"] = _int64(below)
            item["narrowed"] = output_expression(s.shift, name)
            # the common case on the high word alone: strictly between the bounds' high words
            above_hi, below_hi = above >> 32, below >> 32
            item["inside_lo"] = (below_hi + 1) & 0xFFFFFFFF
            item["inside_span"] = above_hi - below_hi - 1 if above_hi - below_hi - 1 > 0 else None
        return item

    done: set[int] = set()

    def ready_states() -> None:
        # the free states first: the frozen one's view feeds no other update
        for s in sorted(prog.states, key=lambda s: s.index in slot):
            used = {t.index for t in s.terms if t.var == "v"} | {s.index}
            # an output still to come that reads this state's low word reads it from x itself
            # (no copy, unlike the view): the state waits until that output is formed
            low_read_later = any(t.var == "w" and t.index == s.index for o in pending for t in o.terms)
            if s.index not in done and used <= formed and not low_read_later:
                items.append(block("frozen" if s.index in slot else "state", s))
                done.add(s.index)

    pending = list(prog.outputs)
    for o in prog.outputs:
        views(o)
        items.append(block("output", o))
        pending.remove(o)
        ready_states()
    for s in prog.states:
        if s.index not in done:
            views(s)
            ready_states()
    return items


def frozen_states(prog: Q31Program) -> list[dict[str, Any]]:
    """The frozen states with their save slot and bound, for the anti-windup's put-back."""
    return [{"index": i, "slot": k, "bound_hi": prog.bound_hi[i]} for k, i in enumerate(prog.freeze)]


def _blocks(sums, name: str, rest=None) -> list[dict[str, Any]]:
    return [{"index": s.index, "expr": sum_expression(s, name), "shifted": shifted_expression(s, name),
             "rest": _int64(rest[s.index]) if rest and rest[s.index] else None} for s in sums]


def render_q31(env: jinja2.Environment, ctx: dict[str, Any], r: Realisation, safety: Safety) -> tuple[dict[str, str], Q31Program]:
    """Render ``NAME.h``, ``NAME.c`` and ``NAME.cdef.h`` of the q31 step from the float
    context ``ctx`` (names, statuses, documentation) and the realisation."""
    prog = q31_program(r, safety)
    name = ctx["name"]
    reads_d = any(t.var == "d" for s in prog.set_state for t in s.terms)
    q = dict(ctx)
    q.update({
        "template_h": "controller_q31.h.j2",
        "template_c": "controller_q31.c.j2",
        "track": None,  # the q31 step has no NAME_track (nor a set-point function)
        "e_frac": prog.e_frac,
        "u_frac": prog.u_frac,
        "e_scale": f"{float(1 << prog.e_frac):.1f}f",
        "u_scale": f"{float(1 << prog.u_frac):.1f}f",
        "max_error_q": prog.max_error_q,
        "max_error_bits": f"0x{prog.max_error_bits:08x}",
        "u_abs_bits": f"0x{prog.u_abs_bits:08x}",
        "u_min_q": [str(v) for v in prog.u_min_q],
        "u_max_q": [str(v) for v in prog.u_max_q],
        "u_safe_q": [str(v) for v in prog.u_safe_q],
        "freeze": list(prog.freeze),
        "state_formats": [
            {"index": i, "frac": f, "view": g, "bound": f"{b:.6g}", "reach": f"{rch:.6g}"}
            for i, (f, g, b, rch) in enumerate(zip(prog.state_frac, prog.view_frac, prog.x_bound, prog.reach))
        ],
        "core_items": core_order(prog, name),
        "frozen": frozen_states(prog),
        # only what the states read is computed: with C = 0 no state reads a residual d, with
        # D = 0 no residual reads e0 (either would be a set-but-unused variable)
        "feed_blocks": _blocks(prog.feedthrough, name) if reads_d else [],
        "set_output_reads_e": reads_d and any(t.var == "e" for s in prog.feedthrough for t in s.terms),
        "set_blocks": _blocks(prog.set_state, name, prog.x_rest),
        "x_rest": [_int64(v) for v in prog.x_rest],
    })
    files = {
        f"{name}.h": env.get_template("controller_q31.h.j2").render(q),
        f"{name}.c": env.get_template("controller_q31.c.j2").render(q),
        f"{name}.cdef.h": env.get_template(TEMPLATE_CDEF).render(q),
    }
    return files, prog


def _sum_record(s: QSum) -> dict[str, Any]:
    return {
        "index": s.index,
        "scale": s.scale,
        "shift": s.shift,
        "bound": s.bound,
        "bound_bits": s.bound.bit_length(),
        "constant": s.constant,
        "terms": [{"var": t.var, "index": t.index, "mantissa": t.mantissa, "value": to_f32(t.value)} for t in s.terms],
    }


def q31_manifest(prog: Q31Program) -> dict[str, Any]:
    """The formats, the bound each came from and every sum's scale and bound (JSON-ready).

    Derived numbers (term values, reaches) at float32 precision: the float64 values come out of
    LAPACK a few ulps apart under different BLAS kernels, and the manifest of the same C must be
    the same on every machine."""
    return {
        "e": {"frac_bits": prog.e_frac, "max_q": prog.max_error_q,
              "from": f"input guard |e| <= {prog.max_error_q / 2 ** prog.e_frac:g}"},
        "u": {"frac_bits": prog.u_frac, "min_q": list(prog.u_min_q), "max_q": list(prog.u_max_q),
              "from": "force limits"},
        "states": [
            {"index": i, "frac_bits": f, "view_frac_bits": g, "x_bound": b, "x_bound_q": bq, "reset_above_high_word": bh,
             "reach": to_f32(rch), "set_output_reach": to_f32(sr), "stored_as_x_plus": rest,
             "from": src}
            for i, (f, g, b, bq, bh, rch, sr, src, rest) in enumerate(zip(
                prog.state_frac, prog.view_frac, prog.x_bound, prog.x_bound_q, prog.bound_hi, prog.reach, prog.set_reach,
                prog.proof["reach_from"], prog.x_rest))
        ],
        "freeze": list(prog.freeze),
        "outputs": [_sum_record(s) for s in prog.outputs],
        "state_updates": [_sum_record(s) for s in prog.states],
        "set_output_residuals": [_sum_record(s) for s in prog.feedthrough],
        "set_output_states": [_sum_record(s) for s in prog.set_state],
        "proof": prog.proof,
    }
