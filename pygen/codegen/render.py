"""Code generation: any discrete controller -> self-contained float32 C + manifest.

Pipeline: :class:`ControllerSpec` (plain matrices + provenance) -> realisation
-> a template context (every number formatted and every name formed here) ->
jinja2 templates in ``templates/`` that only loop over prepared data.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jinja2
import numpy as np

from pygen import __version__
from pygen.codegen.float32 import c_literal, f32_hex, f32_key
from pygen.codegen.q31 import Q31Program
from pygen.codegen.realise import Realisation, REALISATIONS, StepProgram, realise, step_program
from pygen.codegen.render_q31 import ARITHMETICS, q31_manifest, render_q31
from pygen.codegen.safety import FLOAT32_MAX, FLOAT32_TINY, MARGINAL_TOLERANCE, Safety, safety_for, safety_program, spectral_radius
from pygen.codegen.track import shaper_for_design, track_context
from pygen.core.config import LimitsSpec, config_from_dict, config_hash, read_text_limited
from pygen.core.errors import BuildError, ConfigError, shown
from pygen.core.limits import force_limits
from pygen.core.names import name_problem
from pygen.core.resources import data_root
from pygen.core.stages import numerical_stage

__all__ = [
    "HOST_CFLAGS",
    "STYLES",
    "STATUSES",
    "ControllerSpec",
    "GeneratedCode",
    "spec_from_statespace",
    "spec_from_matrices",
    "spec_from_json",
    "read_controller_json",
    "MAX_CONTROLLER_BYTES",
    "spec_from_design",
    "generate",
    "templates_root",
    "realisation_of",
    "program_of",
    "safety_of",
]

STYLES = ("straight", "loops")
# The generated C is clean under these on the host (pygen build's host target,
# the cffi build and the benchmarks all use them); -ffp-contract=off keeps
# a*b+c unfused, which bit-identity with the float32 reference depends on.
HOST_CFLAGS = (
    "-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion",
    "-Wdouble-promotion", "-Wfloat-conversion", "-Wswitch-default", "-Werror", "-ffp-contract=off",
    "-fno-fast-math",
)
# (suffix, value, meaning): the single list the enum, its strings and the cdef come from.
STATUSES = (
    ("OK", 0, "step computed normally"),
    ("SATURATED", 1, "step computed; at least one output was clamped (anti-windup active)"),
    ("INVALID_INPUT", 2, "input rejected (NaN, infinity or out of range): last output held, state kept"),
    ("FAULT", 3, "too many rejected inputs in a row: safe output (hover trim), state reset"),
    ("STATE_RESET", 4, "state left its bound (corruption): state reset, output of this step valid"),
)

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


@dataclass(frozen=True)
class ControllerSpec:
    """A discrete controller to emit: ``x+ = A x + B e``, ``u = C x + D e + trim``."""

    name: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float
    trim: np.ndarray
    realisation: str = "modal"
    style: str = "straight"
    method: str = "unknown"
    provenance: dict[str, Any] = field(default_factory=dict)
    limits: LimitsSpec = field(default_factory=LimitsSpec)
    u_min: np.ndarray | None = None  # absolute output limits; None: bounds derived from the coefficients
    u_max: np.ndarray | None = None
    arithmetic: str = "float32"  # or "q31": the fixed-point step of pygen.codegen.q31
    limits_source: str = "user"  # where u_min/u_max come from: "user" or "vehicle"
    allow_unstable: bool = False  # emit an unstable or marginal A (state bound and reset keep it finite)
    shaper: Any = None  # a pygen.design.shaper.Shaper: also emit NAME_track (templates/track*.j2)


@dataclass(frozen=True)
class GeneratedCode:
    files: dict[str, str]  # file name -> text (NAME.h, NAME.c, NAME.cdef.h)
    manifest: dict[str, Any]
    realisation: Realisation
    program: StepProgram  # with .safety: the limits and safety sums
    q31: Q31Program | None = None  # the fixed-point formats and sums (arithmetic "q31")

    @property
    def safety(self) -> Safety:
        return self.program.safety.limits


def templates_root() -> Path:
    """Templates shipped in the wheel (``pygen/_data/templates``) or the repo's ``templates/``."""
    return data_root("templates")


def _validate_name(name: str) -> None:
    problem = name_problem(name)
    if problem:
        raise BuildError(f"controller name {shown(name, 24)} {problem}")


def _is_number(v: Any) -> bool:
    """A real number, and not a bool (JSON ``true`` must not become 1 s)."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _float32_matrix(label: str, m: Any, hint: str = "") -> np.ndarray:
    """``m`` as a float64 array whose entries float32 holds exactly in kind: finite, normal or zero."""
    def check(v: Any) -> None:
        if isinstance(v, (list, tuple)):
            for item in v:
                check(item)
        elif not _is_number(v):
            raise BuildError(f"{label}: {shown(v)} is not a number")

    if isinstance(m, np.ndarray):
        if m.dtype.kind not in "iuf":
            raise BuildError(f"{label}: not a numeric matrix (dtype {m.dtype})")
    else:
        check(m)
    try:
        arr = np.array(m, dtype=float, ndmin=2)
    except OverflowError:
        raise BuildError(f"{label}: an entry overflows float32 (largest 3.4e38)") from None
    except (TypeError, ValueError):
        raise BuildError(f"{label}: not a numeric matrix") from None
    if arr.ndim != 2:
        raise BuildError(f"{label}: expected 2-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise BuildError(f"{label}: contains NaN or infinity{hint}")
    mag = np.abs(arr)
    if np.any(mag > FLOAT32_MAX):
        raise BuildError(f"{label}: entry {arr.flat[int(np.argmax(mag))]:.3g} overflows float32 (largest 3.4e38)")
    tiny = (mag > 0.0) & (mag < FLOAT32_TINY)
    if np.any(tiny):
        raise BuildError(
            f"{label}: entry {arr[tiny].flat[0]:.3g} is below the smallest normal float32 (1.18e-38) and would "
            "become subnormal or zero; scale the controller or set it to 0"
        )
    return arr


def spec_from_matrices(
    name: str,
    A: Any,
    B: Any,
    C: Any,
    D: Any,
    dt: float,
    trim: Any = None,
    *,
    realisation: str = "modal",
    style: str = "straight",
    method: str = "unknown",
    provenance: dict[str, Any] | None = None,
    limits: LimitsSpec | None = None,
    u_min: Any = None,
    u_max: Any = None,
    limits_source: str = "user",
    allow_unstable: bool = False,
) -> ControllerSpec:
    """Validate shapes and values and build a :class:`ControllerSpec`.

    Every number must be a finite, normal float32 value (or zero): booleans,
    values that overflow float32 and non-zero values that would round to a
    subnormal or to zero are refused. ``u_min``/``u_max`` (absolute, trim
    included) are the output limits, with the anti-windup of ``limits``;
    without them the step still clamps, to bounds derived from the
    coefficients that a valid input never reaches (see ``pygen.codegen.safety``).
    """
    _validate_name(name)
    A, B, C, D = (_float32_matrix(f"controller matrix {label}", m) for label, m in zip("ABCD", (A, B, C, D)))
    n = A.shape[0]
    if A.shape != (n, n) or n < 1:
        raise BuildError(f"controller matrix A: must be square and non-empty, got {A.shape}")
    if B.shape[0] != n or C.shape[1] != n or D.shape != (C.shape[0], B.shape[1]):
        raise BuildError(
            f"controller matrices: inconsistent shapes A {A.shape}, B {B.shape}, C {C.shape}, D {D.shape}"
        )
    if not (_is_number(dt) and np.isfinite(dt) and dt > 0):
        raise BuildError(f"controller dt: must be a positive sample time in seconds, got {dt!r}")
    if not FLOAT32_TINY <= float(dt) <= FLOAT32_MAX:
        raise BuildError(f"controller dt: {float(dt):.3g} s is not a normal float32 number (NAME_DT would be {float(np.float32(dt))!r})")
    trim_arr = np.zeros(C.shape[0]) if trim is None else _float32_matrix("controller trim", trim).ravel()
    if trim_arr.shape != (C.shape[0],):
        raise BuildError(f"controller trim: expected {C.shape[0]} finite numbers, got shape {trim_arr.shape}")
    if realisation not in REALISATIONS:
        raise BuildError(f"unknown realisation {realisation!r}; choose one of {', '.join(REALISATIONS)}")
    if style not in STYLES:
        raise BuildError(f"unknown code style {style!r}; choose one of {', '.join(STYLES)}")
    bounds = []
    for label, b in (("u_min", u_min), ("u_max", u_max)):
        if b is None:
            bounds.append(None)
            continue
        arr = _float32_matrix(f"controller {label}", b,
                              hint="; limits must be finite: omit u_min and u_max to get bounds derived from the controller").ravel()
        if arr.shape != (C.shape[0],):
            raise BuildError(f"controller {label}: expected {C.shape[0]} finite numbers, got shape {arr.shape}")
        bounds.append(arr)
    if (bounds[0] is None) != (bounds[1] is None):
        raise BuildError("controller limits: give both u_min and u_max, or neither")
    if bounds[0] is not None and not np.all(bounds[0] < bounds[1]):
        raise BuildError("controller limits: every u_min must be below its u_max")
    return ControllerSpec(
        name=name, A=A, B=B, C=C, D=D, dt=float(dt), trim=trim_arr,
        realisation=realisation, style=style, method=method, provenance=dict(provenance or {}),
        limits=limits or LimitsSpec(), u_min=bounds[0], u_max=bounds[1],
        limits_source=limits_source, allow_unstable=bool(allow_unstable),
    )


def spec_from_statespace(sys: Any, trim: Any = None, name: str = "hinf", **kwargs: Any) -> ControllerSpec:
    """From a discrete python-control ``StateSpace`` (``sys.dt > 0``)."""
    dt = getattr(sys, "dt", None)
    if dt is None or dt is True or not dt or dt <= 0:
        raise BuildError("controller must be a discrete-time StateSpace with a numeric dt > 0")
    return spec_from_matrices(name, sys.A, sys.B, sys.C, sys.D, float(dt), trim, **kwargs)


def _design_limits(path: Path, raw_config: dict[str, Any], kwargs: dict[str, Any]) -> None:
    """The vehicle force limits and limit settings of the design a whole ``pygen design --json`` came from."""
    try:
        cfg = config_from_dict(raw_config)
    except ConfigError as exc:
        raise BuildError(f"{path}: its config: {exc}") from None
    kwargs.setdefault("limits", cfg.limits)
    if cfg.limits.saturation:
        u_min, u_max = force_limits(cfg.plant, cfg.limits)
        kwargs.setdefault("u_min", u_min)
        kwargs.setdefault("u_max", u_max)
        kwargs.setdefault("limits_source", "vehicle")


def spec_from_json(path: str | Path, name: str = "hinf", trim: Any = None, **kwargs: Any) -> ControllerSpec:
    """From a JSON file: the ``controller`` object of ``pygen design --json``, or the
    whole output of that command (then its ``trim_force``, gamma and the vehicle
    force limits of its ``config`` are used). Without limits (``u_min``/``u_max``
    in the object, or a whole design) the output bounds are derived from the
    coefficients.

    The file is read and checked by :func:`read_controller_json` first: size,
    syntax, types, shapes and float32 range, each refused with one line."""
    path = Path(path)
    caller_limits = kwargs.get("u_min") is not None or kwargs.get("u_max") is not None
    data, provenance, file_trim, design_config = read_controller_json(path)
    trim = file_trim if trim is None else trim
    if design_config is not None:
        _design_limits(path, design_config, kwargs)
    if not caller_limits and (data.get("u_min") is not None or data.get("u_max") is not None):
        kwargs["u_min"], kwargs["u_max"], kwargs["limits_source"] = data.get("u_min"), data.get("u_max"), "user"
    return spec_from_matrices(
        name, data["A"], data["B"], data["C"], data["D"], data["dt"], trim,
        method=data.get("method", "unknown"), provenance=provenance, **kwargs,
    )


# A 200-state controller written by ``pygen design --json`` is under 2 MB.
MAX_CONTROLLER_BYTES = 8 << 20
_METHOD = re.compile(r"[A-Za-z0-9_-]{1,32}\Z")
_HASH = re.compile(r"[0-9a-f]{1,64}\Z")


def _json_number(where: str, value: Any) -> float:
    """A finite JSON number that fits float32 (the generated C holds every coefficient in one)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise BuildError(f"{where}: expected a number, got {shown(value)}")
    try:
        number = float(value)
    except OverflowError:
        raise BuildError(f"{where}: {shown(value)} is beyond float64") from None
    if not math.isfinite(number):  # JSON's NaN and Infinity
        raise BuildError(f"{where}: {value!r} is not a finite number")
    if not abs(number) <= FLOAT32_MAX:
        raise BuildError(f"{where}: {number:g} is beyond float32 (|x| <= {FLOAT32_MAX:.4g}), the C's number type")
    return number


def _json_matrix(where: str, value: Any) -> list[list[float]]:
    """A non-empty rectangular matrix of numbers (a number or a flat list is one row)."""
    rows = value if isinstance(value, list) and value and all(isinstance(r, list) for r in value) else [value]
    rows = [r if isinstance(r, list) else [r] for r in rows]
    if not rows[0]:
        raise BuildError(f"{where}: expected a non-empty matrix of numbers, got {shown(value)}")
    width = len(rows[0])
    out = []
    for i, row in enumerate(rows):
        if len(row) != width:
            raise BuildError(f"{where}: ragged matrix: row 0 has {width} entries, row {i} has {len(row)}")
        out.append([_json_number(f"{where}[{i}][{j}]", v) for j, v in enumerate(row)])
    return out


def read_controller_json(path: Path) -> tuple[dict[str, Any], dict[str, Any], Any, dict[str, Any] | None]:
    """Read and check a controller JSON file.

    Returns ``(controller object, provenance, trim or None, the design's config
    or None)``; the last is there when the file is the whole output of
    ``pygen design --json``.

    Every entry of A, B, C, D, trim, u_min and u_max is a finite number
    within float32; dt is a number; ``method`` and ``config_hash`` (they are
    printed into the C header) are short plain words. Raises
    :class:`BuildError` with one line naming the file and the entry.
    """
    text = read_text_limited(path, MAX_CONTROLLER_BYTES, "controller file", f"{MAX_CONTROLLER_BYTES >> 20} MB", BuildError)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise BuildError(f"{path}: invalid JSON ({exc.msg} at line {exc.lineno})") from None
    except RecursionError:
        raise BuildError(f"{path}: invalid JSON (nested too deeply)") from None
    if not isinstance(data, dict):
        raise BuildError(f"{path}: expected a JSON object, got {type(data).__name__}")
    provenance: dict[str, Any] = {"source": path.name}
    trim = None
    design_config = None
    if "controller" in data and isinstance(data["controller"], dict):
        gamma, config_hash = data.get("gamma"), data.get("config_hash")
        if gamma is not None:
            provenance["gamma"] = _json_number(f"{path}: gamma", gamma)
        if config_hash is not None:
            if not (isinstance(config_hash, str) and _HASH.match(config_hash)):
                raise BuildError(f"{path}: config_hash: expected a hex digest, got {shown(config_hash)}")
            provenance["config_hash"] = config_hash
        trim = data.get("trim_force")
        design_config = data.get("config")
        if design_config is not None and not isinstance(design_config, dict):
            raise BuildError(f"{path}: config: expected a table of design settings, got {shown(design_config)}")
        data = data["controller"]
    missing = [k for k in ("A", "B", "C", "D", "dt") if k not in data]
    if missing:
        raise BuildError(f"{path}: controller object lacks {', '.join(missing)}")
    checked = dict(data)
    for key in "ABCD":
        checked[key] = _json_matrix(f"{path}: {key}", data[key])
    checked["dt"] = _json_number(f"{path}: dt", data["dt"])
    trim = data.get("trim", trim)
    for key, value in (("trim", trim), ("u_min", data.get("u_min")), ("u_max", data.get("u_max"))):
        if value is not None:
            if not isinstance(value, list) or any(isinstance(v, list) for v in value):
                raise BuildError(f"{path}: {key}: expected a list of numbers, got {shown(value)}")
            checked[key] = [_json_number(f"{path}: {key}[{i}]", v) for i, v in enumerate(value)]
    method = data.get("method", "unknown")
    if not (isinstance(method, str) and _METHOD.match(method)):
        raise BuildError(f"{path}: method: expected a short name such as 'tustin', got {shown(method)}")
    checked["method"] = method
    return checked, provenance, checked.get("trim"), design_config


def spec_from_design(design: Any, name: str = "hinf", **kwargs: Any) -> ControllerSpec:
    """From a :class:`pygen.design.pipeline.Design`."""

    K = design.discrete.sys
    cfg = design.config
    provenance = {"gamma": design.synthesis.gamma, "config_hash": config_hash(cfg), "source": "design"}
    if cfg.limits.saturation:
        u_min, u_max = force_limits(cfg.plant, cfg.limits)
        kwargs.setdefault("u_min", u_min)
        kwargs.setdefault("u_max", u_max)
        kwargs.setdefault("limits_source", "vehicle")
    spec = spec_from_matrices(
        name, K.A, K.B, K.C, K.D, design.discrete.dt, design.plant.trim_force,
        method=design.discrete.method, provenance=provenance, limits=cfg.limits, **kwargs,
    )
    return dataclasses.replace(spec, shaper=shaper_for_design(design))  # None unless [reference] enabled


def realisation_of(spec: ControllerSpec) -> Realisation:
    return realise(spec.A, spec.B, spec.C, spec.D, spec.trim, spec.realisation)


def safety_of(spec: ControllerSpec, r: Realisation) -> Safety:
    """Limits, anti-windup and state bound; refuses an unstable A unless ``spec.allow_unstable``."""
    return safety_for(r, spec.limits, spec.u_min, spec.u_max, spec.dt, source=spec.limits_source,
                      allow_unstable=spec.allow_unstable, radius=spectral_radius(spec.A))


def _check_tables(kind: str, tables: dict[str, np.ndarray]) -> None:
    """Every coefficient the C will hold is a normal float32 or zero (none silently flushed or overflowed)."""
    for key, m in tables.items():
        mag = np.abs(np.asarray(m, float))
        bad = (mag > FLOAT32_MAX) | ((mag > 0.0) & (mag < FLOAT32_TINY)) | ~np.isfinite(mag)
        if np.any(bad):
            raise BuildError(
                f"{kind} realisation: coefficient {np.asarray(m, float)[bad].flat[0]:.3g} of table {key} is not a "
                "normal float32 number; scale the controller or choose another realisation"
            )


def program_of(r: Realisation, style: str, safety: Safety | None = None) -> StepProgram:
    """Loop code multiplies every table entry, straight-line code only the non-zeros."""
    keep = style == "loops"
    prog = step_program(r, keep_zeros=keep)
    if safety is None:
        return prog
    return dataclasses.replace(prog, safety=safety_program(r, safety, keep_zeros=keep))


def _f32(m: np.ndarray) -> np.ndarray:
    return np.asarray(m, dtype=np.float64).astype(np.float32)


def _sum_expr(terms, tables: dict[str, np.ndarray], rename: dict[str, str] | None = None) -> str:
    parts = []
    for t in terms:
        lit = c_literal(float(tables[t.table][t.row, t.col]))
        var = (rename or {}).get(t.var, t.var)
        product = f"{lit.lstrip('-')} * {var}[{t.col}]"
        negative = lit.startswith("-")
        if not parts:
            parts.append(("-" if negative else "") + product)
        else:
            parts.append(("- " if negative else "+ ") + product)
    return " ".join(parts)


def _context(spec: ControllerSpec, r: Realisation, prog: StepProgram) -> dict[str, Any]:
    name = spec.name
    NAME = name.upper()
    n, ne = r.B.shape
    nu = r.C.shape[0]
    safety: Safety = prog.safety.limits
    sprog = prog.safety
    tables = {"F": r.F, "B": r.B, "C": r.C, "D": r.D, "Q": safety.Q, "P": safety.P}
    output_lines = []
    for a in prog.outputs:
        expr = _sum_expr(a.terms, tables)
        rhs = f"{expr} + {name}_trim[{a.index}]" if expr else f"{name}_trim[{a.index}]"
        output_lines.append(f"uc[{a.index}] = {rhs};")
    state_lines = []
    for a in prog.states:
        expr = _sum_expr(a.terms, tables)
        if prog.incremental:
            rhs = f"x[{a.index}] + ({expr})" if expr else f"x[{a.index}]"
        else:
            rhs = expr or "0.0f"
        state_lines.append(f"xn[{a.index}] = {rhs};")
    if safety.freeze:
        antiwindup_lines = [f"xn[{i}] = x[{i}];" for i in safety.freeze]
    else:
        antiwindup_lines = [f"dx[{i}] = xn[{i}] - x[{i}];" for i in range(n)] if sprog.antiwindup else []
        antiwindup_lines += [
            f"xn[{a.index}] = xn[{a.index}] - ({_sum_expr(a.terms, tables)});" for a in sprog.antiwindup if a.terms
        ]
    feedthrough_lines = []
    for a in sprog.feedthrough:
        expr = _sum_expr(a.terms, tables, {"e": "e0"})
        base = f"ut[{a.index}] - {name}_trim[{a.index}]"
        feedthrough_lines.append(f"d[{a.index}] = ({base}) - ({expr});" if expr else f"d[{a.index}] = {base};")
    set_state_lines = [
        f"xs[{a.index}] = {_sum_expr(a.terms, tables) or '0.0f'};" for a in sprog.set_state
    ]
    if not any(a.terms for a in sprog.set_state):
        set_state_lines.append("(void)d;  /* pinv(C) = 0: no state depends on the target */")
    docs = {
        "F": "State update matrix " + ("A - I" if r.incremental else "A"),
        "B": "Input matrix B",
        "C": "Output matrix C",
        "D": "Feed-through D",
        "Q": "Anti-windup: projection onto the integrator-like modes",
        "P": "Bumpless transfer: pinv(C)",
    }
    keys = []
    if spec.style == "loops":
        keys = ["F", "B", "C", "D"] + (["Q"] if sprog.antiwindup else []) + ["P"]
    table_ctx = [
        {
            "c_name": f"{name}_{key}",
            "doc": docs[key],
            "rows": tables[key].shape[0],
            "cols": tables[key].shape[1],
            "literal_rows": [[c_literal(float(v)) for v in row] for row in tables[key]],
        }
        for key in keys
    ]
    gamma = spec.provenance.get("gamma")
    lits = lambda v: [c_literal(float(x)) for x in v]  # noqa: E731
    limits_doc = (
        f"u in [{', '.join(f'{a:.4g}' for a in safety.u_min)}] .. [{', '.join(f'{b:.4g}' for b in safety.u_max)}] N"
        f" ({_LIMITS_SOURCE_DOC[safety.limits_source].format(factor=f'{spec.limits.state_bound_factor:g}', e=f'{safety.max_error:g}')}), "
        f"anti-windup {safety.anti_windup}"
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
        f"{spec.limits.state_bound_factor:g} x the per-mode reach with |e| <= {safety.max_error:g}"
        + ("; unstable modes: the float32 overflow margin" if safety.unstable else "")
    )
    return {
        "name": name,
        "NAME": NAME,
        "version": __version__,
        "template_h": "controller.h.j2",
        "template_c": "controller.c.j2",
        "config_hash": spec.provenance.get("config_hash") or "n/a (controller supplied by user)",
        "gamma": f"{gamma:.9g}" if isinstance(gamma, (int, float)) else "n/a",
        "dt_text": f"{spec.dt:.9g}",
        "dt_literal": c_literal(spec.dt),
        "method": spec.method,
        "realisation": r.kind,
        "realisation_doc": _REALISATION_DOC[r.kind],
        "style": spec.style,
        "incremental": r.incremental,
        "nx": n,
        "ne": ne,
        "nu": nu,
        "trim": lits(r.trim),
        "u_safe": lits(safety.u_safe),
        "u_min": lits(safety.u_min),
        "u_max": lits(safety.u_max),
        "x_bound": lits(safety.x_bound),
        "saturation": safety.saturation,
        "antiwindup": bool(antiwindup_lines),
        "projecting": bool(sprog.antiwindup),
        "limits_doc": limits_doc,
        "stability_doc": stability_doc,
        "x_bound_doc": x_bound_doc,
        "max_error_literal": c_literal(safety.max_error),
        "max_error_bits": f32_hex(safety.max_error),
        "max_output_bits": f32_hex(FLOAT32_MAX),
        "u_min_keys": [str(f32_key(v)) for v in safety.u_min],
        "u_max_keys": [str(f32_key(v)) for v in safety.u_max],
        "x_bound_bits": [f32_hex(v) + "u" for v in safety.x_bound],
        "max_error_text": f"{safety.max_error:g}",
        "fault_after": safety.fault_after,
        "tables": table_ctx,
        "output_lines": output_lines,
        "state_lines": state_lines,
        "antiwindup_lines": antiwindup_lines,
        "feedthrough_lines": feedthrough_lines,
        "set_state_lines": set_state_lines,
        "statuses": [
            {"c_name": f"{NAME}_{suffix}", "value": value, "doc": doc} for suffix, value, doc in STATUSES
        ],
        "track": track_context(spec.shaper),  # None: no NAME_track (pygen.codegen.track)
    }


def _environment() -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(templates_root())),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        autoescape=False,
    )


def _matrix_record(m: np.ndarray) -> dict[str, Any]:
    m32 = _f32(m)
    return {
        "float64": [[float(v) for v in row] for row in m],
        "float32_hex": [[f32_hex(float(v)) for v in row] for row in m32],
        "float32": [[float(v) for v in row] for row in m32],
    }


def generate(spec: ControllerSpec) -> GeneratedCode:
    """Render ``NAME.h``, ``NAME.c`` and ``NAME.cdef.h`` plus the manifest for ``spec``."""
    source = spec.provenance.get("source", "matrices")
    inputs = f"controller {spec.name!r} ({spec.A.shape[0]} states, from {source})"
    with numerical_stage("realisation and safety bounds", inputs, BuildError):
        r = realisation_of(spec)
        _check_tables(r.kind, {"F": r.F, "B": r.B, "C": r.C, "D": r.D, "trim": r.trim[None, :]})
        safety = safety_of(spec, r)
        _check_tables(r.kind, {"Q": safety.Q, "P": safety.P, "u_min": safety.u_min[None, :],
                               "u_max": safety.u_max[None, :]})
        prog = program_of(r, spec.style, safety)
        ctx = _context(spec, r, prog)
    env = _environment()
    qprog = None
    if spec.arithmetic not in ARITHMETICS:
        raise BuildError(f"unknown arithmetic {spec.arithmetic!r}; choose one of {', '.join(ARITHMETICS)}")
    if spec.arithmetic == "q31":
        if spec.style != "straight":
            raise BuildError("q31 arithmetic is generated as straight-line code only (style 'straight')")
        files, qprog = render_q31(env, ctx, r, safety)
    else:
        files = {
            f"{spec.name}.h": env.get_template("controller.h.j2").render(ctx),
            f"{spec.name}.c": env.get_template("controller.c.j2").render(ctx),
            f"{spec.name}.cdef.h": env.get_template("cdef.h.j2").render(ctx),
        }
    source_hash = hashlib.sha256("".join(files[k] for k in sorted(files)).encode()).hexdigest()
    NAME = spec.name.upper()
    manifest = {
        "generator": {"name": "pygen", "version": __version__},
        "name": spec.name,
        "dims": {"nx": ctx["nx"], "ne": ctx["ne"], "nu": ctx["nu"]},
        "dt": spec.dt,
        "method": spec.method,
        "realisation": r.kind,
        "style": spec.style,
        "arithmetic": spec.arithmetic,
        "gamma": spec.provenance.get("gamma"),
        "config_hash": spec.provenance.get("config_hash"),
        "provenance": spec.provenance,
        "controller": {k: [[float(v) for v in row] for row in getattr(spec, k)] for k in "ABCD"},
        "realised": {
            "F": _matrix_record(r.F),
            "B": _matrix_record(r.B),
            "C": _matrix_record(r.C),
            "D": _matrix_record(r.D),
            "T": [[float(v) for v in row] for row in r.T],
            "incremental": r.incremental,
        },
        "trim": {"float64": [float(v) for v in spec.trim], "float32_hex": [f32_hex(float(v)) for v in spec.trim]},
        "safety": {
            "saturation": safety.saturation,
            "anti_windup": safety.anti_windup,
            "u_min": [float(v) for v in safety.u_min],
            "u_max": [float(v) for v in safety.u_max],
            "u_safe": [float(v) for v in safety.u_safe],
            "x_bound": [float(np.float32(v)) for v in safety.x_bound],
            "max_error": safety.max_error,
            "fault_after": safety.fault_after,
            "Q": _matrix_record(safety.Q),
            "freeze": list(safety.freeze),
            "P": _matrix_record(safety.P),
        },
        "dt_float32_hex": f32_hex(spec.dt),
        "multiply_adds": sum(len(a.terms) for a in prog.outputs + prog.states),
        "symbols": {
            "header": f"{spec.name}.h",
            "source": f"{spec.name}.c",
            "state_type": f"{spec.name}_state_t",
            "status_type": f"{spec.name}_status_t",
            "init": f"{spec.name}_init",
            "reset": f"{spec.name}_reset",
            "step": f"{spec.name}_step",
            "status_str": f"{spec.name}_status_str",
            "set_output": f"{spec.name}_set_output",
            "macros": {k: f"{NAME}_{k}" for k in ("NX", "NE", "NU", "DT")},
            "statuses": {f"{NAME}_{s}": v for s, v, _ in STATUSES},
        },
        "source_sha256": source_hash,
        "targets": {},
    }
    if qprog is not None:
        manifest["q31"] = q31_manifest(qprog)
        manifest["symbols"]["step_q31"] = f"{spec.name}_step_q31"
        manifest["symbols"]["macros"].update({k: f"{NAME}_{k}" for k in ("E_FRAC_BITS", "U_FRAC_BITS", "E_SCALE", "U_SCALE", "MAX_ERROR_Q")})
    return GeneratedCode(files=files, manifest=manifest, realisation=r, program=prog, q31=qprog)
