"""The template context of the float32 step: every name formed and every number
formatted here (through :mod:`pygen.codegen.c_printer`), so the templates in
``templates/`` only loop over prepared data.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from pygen import __version__
from pygen.codegen.c_printer import bits_literal, float_literal, float_literals, macro, step_statements, symbol
from pygen.codegen.float32 import f32_hex, f32_key
from pygen.codegen.program import StepProgram
from pygen.codegen.realise import Realisation
from pygen.codegen.safety import FLOAT32_MAX, MARGINAL_TOLERANCE, Safety
from pygen.codegen.spec import ControllerSpec
from pygen.codegen.track import track_context
from pygen.codegen.statuses import STATUSES

__all__ = ["TEMPLATE_H", "TEMPLATE_C", "TEMPLATE_CDEF", "template_context"]

TEMPLATE_H = "controller.h.j2"
TEMPLATE_C = "controller.c.j2"
TEMPLATE_CDEF = "cdef.h.j2"

_LIMITS_SOURCE_DOC = {
    "user": "given with the controller",
    "vehicle": "the vehicle's force limits",
    "reach": "none given: trim -+ {factor} x the largest output any |e| <= {e} reaches; a valid input never meets them",
}

_REALISATION_DOC = {
    "dense": "x+ = A x + B e (shift form)",
    "delta": "x+ = x + ((A - I) x + B e), A - I formed in float64",
    "modal": "real block-diagonal coordinates, increment form x+ = x + ((L - I) x + B e)",
}

_TABLE_DOC = {
    "F": None,  # depends on the realisation: see _table_records
    "B": "Input matrix B",
    "C": "Output matrix C",
    "D": "Feed-through D",
    "Q": "Anti-windup: projection onto the integrator-like modes",
    "P": "Bumpless transfer: pinv(C)",
}


def _table_records(spec: ControllerSpec, r: Realisation, prog: StepProgram,
                   tables: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """The ``static const float`` tables of loop-style code (straight code has none)."""
    if spec.style != "loops":
        return []
    keys = ["F", "B", "C", "D"] + (["Q"] if prog.safety.antiwindup else []) + ["P"]
    docs = dict(_TABLE_DOC, F="State update matrix " + ("A - I" if r.incremental else "A"))
    return [
        {
            "c_name": symbol(spec.name, key),
            "doc": docs[key],
            "rows": tables[key].shape[0],
            "cols": tables[key].shape[1],
            "literal_rows": [float_literals(row) for row in tables[key]],
        }
        for key in keys
    ]


def _preamble_docs(spec: ControllerSpec, safety: Safety) -> dict[str, str]:
    """The limits, stability and state-bound lines of the C preamble."""
    factor = f"{spec.limits.state_bound_factor:g}"
    source = _LIMITS_SOURCE_DOC[safety.limits_source].format(factor=factor, e=f"{safety.max_error:g}")
    limits_doc = (
        f"u in [{', '.join(f'{a:.4g}' for a in safety.u_min)}] .. [{', '.join(f'{b:.4g}' for b in safety.u_max)}] N"
        f" ({source}), anti-windup {safety.anti_windup}"
        + (f" (states {', '.join(map(str, safety.freeze))} frozen while saturated)" if safety.freeze else "")
    )
    if safety.unstable:
        stability_doc = (
            f"UNSTABLE or marginal A (spectral radius {safety.spectral_radius:.9g} >= 1 - {MARGINAL_TOLERANCE:g}), "
            "emitted with --allow-unstable: the output stays clamped and the state is reset "
            "before any sum can overflow float32"
        )
    else:
        stability_doc = f"stable A (spectral radius {safety.spectral_radius:.9g} < 1 - {MARGINAL_TOLERANCE:g})"
    x_bound_doc = (
        f"{factor} x the per-mode reach with |e| <= {safety.max_error:g}"
        + ("; unstable modes: the float32 overflow margin" if safety.unstable else "")
    )
    return {"limits_doc": limits_doc, "stability_doc": stability_doc, "x_bound_doc": x_bound_doc}


def _safety_context(safety: Safety) -> dict[str, Any]:
    """Limits, guards and state bound as C literals and bit patterns."""
    return {
        "u_safe": float_literals(safety.u_safe),
        "u_min": float_literals(safety.u_min),
        "u_max": float_literals(safety.u_max),
        "x_bound": float_literals(safety.x_bound),
        "saturation": safety.saturation,
        "max_error_literal": float_literal(safety.max_error),
        "max_error_bits": f32_hex(safety.max_error),
        "max_output_bits": f32_hex(FLOAT32_MAX),
        "u_min_keys": [str(f32_key(v)) for v in safety.u_min],
        "u_max_keys": [str(f32_key(v)) for v in safety.u_max],
        "x_bound_bits": [bits_literal(v) for v in safety.x_bound],
        "max_error_text": f"{safety.max_error:g}",
        "fault_after": safety.fault_after,
    }


def template_context(spec: ControllerSpec, r: Realisation, prog: StepProgram) -> dict[str, Any]:
    """The context ``templates/controller.{h,c}.j2`` and ``cdef.h.j2`` render from.

    Parameters
    ----------
    spec : ControllerSpec
        Name, dt, method, provenance and limit settings.
    r : Realisation
        The coordinates and tables the step uses.
    prog : StepProgram
        The sums of the step and of its safety code.

    Returns
    -------
    dict
        Plain strings, numbers, lists and booleans only; the q31 context
        (:func:`pygen.codegen.render_q31.render_q31`) starts from it.
    """
    name = spec.name
    n, ne = r.B.shape
    nu = r.C.shape[0]
    safety = prog.safety.limits
    tables = {"F": r.F, "B": r.B, "C": r.C, "D": r.D, "Q": safety.Q, "P": safety.P}
    lines = step_statements(prog, tables, name)
    gamma = spec.provenance.get("gamma")
    return {
        "name": name,
        "NAME": name.upper(),
        "version": __version__,
        "template_h": TEMPLATE_H,
        "template_c": TEMPLATE_C,
        "config_hash": spec.provenance.get("config_hash") or "n/a (controller supplied by user)",
        "gamma": f"{gamma:.9g}" if isinstance(gamma, (int, float)) else "n/a",
        "dt_text": f"{spec.dt:.9g}",
        "dt_literal": float_literal(spec.dt),
        "method": spec.method,
        "arithmetic": spec.arithmetic,
        "realisation": r.kind,
        "realisation_doc": _REALISATION_DOC[r.kind],
        "style": spec.style,
        "incremental": r.incremental,
        "nx": n,
        "ne": ne,
        "nu": nu,
        "trim": float_literals(r.trim),
        "track": track_context(spec.shaper),  # None: no NAME_track (pygen.codegen.track)
        **_safety_context(safety),
        "antiwindup": bool(lines.antiwindup),
        "projecting": bool(prog.safety.antiwindup),
        **_preamble_docs(spec, safety),
        "tables": _table_records(spec, r, prog, tables),
        "output_lines": lines.outputs,
        "state_lines": lines.states,
        "antiwindup_lines": lines.antiwindup,
        "feedthrough_lines": lines.feedthrough,
        "set_state_lines": lines.set_state,
        "statuses": [
            {"c_name": macro(name, suffix), "value": value, "doc": doc} for suffix, value, doc in STATUSES
        ],
    }
