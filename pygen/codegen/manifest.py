"""The manifest: the one contract between generation, build and checks.

``NAME.json``, written next to the C by ``pygen build``, describes exactly what
was generated: dimensions, sample time, the controller as given (float64), the
tables the C holds (as float32 bit patterns and their values), the safety data,
the C symbols, and the firmware each target was built into.

Tables that code generation derives (the realisation, the state-bound ellipsoid)
are recorded at the precision the C holds them, not as the float64 values they
were rounded from: those come out of LAPACK a few ulps apart under different BLAS
kernels, so recording them would make the manifest of the same C differ from one
machine to the next (a build from a design lock is byte-identical everywhere). Like acados' JSON layout it is versioned
(:data:`MANIFEST_VERSION`) and checked against one schema (:data:`SCHEMA`) both
when it is written and when it is read, and code reads the typed
:class:`Manifest`, not dictionary keys.

The schema is written in the small language of :mod:`pygen.core.schema`.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pygen import __version__
from pygen.codegen.float32 import f32_hex
from pygen.codegen.program import StepProgram
from pygen.codegen.q31 import Q31Program
from pygen.codegen.realise import Realisation
from pygen.codegen.render_q31 import q31_manifest
from pygen.codegen.safety import Safety
from pygen.codegen.spec import ControllerSpec
from pygen.codegen.statuses import STATUSES
from pygen.core.errors import BuildError, shown
from pygen.core.jsonfile import read_json_object
from pygen.core.schema import check_schema as _check

__all__ = [
    "MANIFEST_VERSION",
    "SCHEMA",
    "MAX_MANIFEST_BYTES",
    "ManifestError",
    "Dims",
    "MatrixRecord",
    "Realised",
    "TrimRecord",
    "SafetyRecord",
    "Symbols",
    "Manifest",
    "check_schema",
    "manifest_from_dict",
    "read_manifest",
    "build_manifest",
]

# Version 1: the layout of pygen 0.x manifests plus this field. Version 2: derived tables
# without their float64 values (``realised``, ``safety.Q``/``P``; ``realised.T`` rounded to
# float32). Raise it on any change a reader of an older manifest would misread (a renamed,
# removed or retyped field); a reader refuses any other version.
MANIFEST_VERSION = 2
MAX_MANIFEST_BYTES = 64 << 20

_MATRIX = [[float]]
_RECORD = {"float32_hex": [[str]], "float32": _MATRIX}
SCHEMA: dict[str, Any] = {
    "manifest_version": int,
    "generator": {"name": str, "version": str},
    "name": str,
    "dims": {"nx": int, "ne": int, "nu": int},
    "dt": float,
    "dt_float32_hex": str,
    "method": str,
    "realisation": str,
    "style": str,
    "arithmetic": str,
    "gamma": (float, None),
    "config_hash": (str, None),
    "provenance": {str: object},
    "controller": {"A": _MATRIX, "B": _MATRIX, "C": _MATRIX, "D": _MATRIX},
    "realised": {"F": _RECORD, "B": _RECORD, "C": _RECORD, "D": _RECORD, "T": _MATRIX, "incremental": bool},
    "trim": {"float64": [float], "float32_hex": [str]},
    "safety": {
        "saturation": bool, "anti_windup": str, "u_min": [float], "u_max": [float], "u_safe": [float],
        "x_bound": [float], "max_error": float, "fault_after": int, "Q": _RECORD, "freeze": [int], "P": _RECORD,
    },
    "multiply_adds": int,
    "symbols": {
        "header": str, "source": str, "state_type": str, "status_type": str, "init": str, "reset": str,
        "step": str, "status_str": str, "set_output": str, "macros": {str: str}, "statuses": {str: int},
        "step_q31?": str, "force_to_setpoint?": str,
    },
    "source_sha256": str,
    "targets": {str: {str: object}},
    "q31?": {str: object},
    "setpoint?": {str: float},
    "warnings?": [str],
    "loop?": {str: object},  # pygen.toolchain.build.loop_record
}


class ManifestError(BuildError):
    """A manifest of another version, or with a missing, unknown or ill-typed field."""


def check_schema(value: Any, schema: Any, where: str) -> None:
    """:func:`pygen.core.schema.check_schema` raising :class:`ManifestError`.

    Parameters
    ----------
    value : Any
        Decoded JSON data.
    schema : Any
        A schema node (e.g. :data:`SCHEMA`).
    where : str
        Path of ``value`` for the message.

    Raises
    ------
    ManifestError
        One line naming the first field that is missing, unknown or of the wrong type.
    """
    _check(value, schema, where, ManifestError)


@dataclass(frozen=True)
class Dims:
    """Dimensions: ``nx`` states, ``ne`` inputs (velocity errors), ``nu`` outputs (forces)."""

    nx: int
    ne: int
    nu: int


@dataclass(frozen=True)
class MatrixRecord:
    """A table as the C holds it: float32 bit patterns, and those values."""

    float32_hex: list[list[str]]
    float32: list[list[float]]


@dataclass(frozen=True)
class Matrices:
    """The controller ``A, B, C, D`` as given (float64, lists of rows)."""

    A: list[list[float]]
    B: list[list[float]]
    C: list[list[float]]
    D: list[list[float]]

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` as float64 arrays."""
        return tuple(np.asarray(m, dtype=float) for m in (self.A, self.B, self.C, self.D))  # type: ignore[return-value]


@dataclass(frozen=True)
class Realised:
    """The realisation's tables; ``T`` maps its coordinates to the given ones (``x = T x_r``, rounded to float32)."""

    F: MatrixRecord
    B: MatrixRecord
    C: MatrixRecord
    D: MatrixRecord
    T: list[list[float]]
    incremental: bool


@dataclass(frozen=True)
class TrimRecord:
    """The hover trim in float64 and as float32 bit patterns."""

    float64: list[float]
    float32_hex: list[str]


@dataclass(frozen=True)
class SafetyRecord:
    """Limits, guards, anti-windup and state bound of the step (see :mod:`pygen.codegen.safety`)."""

    saturation: bool
    anti_windup: str
    u_min: list[float]
    u_max: list[float]
    u_safe: list[float]
    x_bound: list[float]
    max_error: float
    fault_after: int
    Q: MatrixRecord
    freeze: list[int]
    P: MatrixRecord


@dataclass(frozen=True)
class Symbols:
    """The C names: files, types, functions, macros and status codes."""

    header: str
    source: str
    state_type: str
    status_type: str
    init: str
    reset: str
    step: str
    status_str: str
    set_output: str
    macros: dict[str, str]
    statuses: dict[str, int]
    step_q31: str | None = None
    force_to_setpoint: str | None = None


@dataclass(frozen=True)
class Generator:
    """The program that wrote the manifest."""

    name: str
    version: str


# Optional fields that are left out of the JSON when None (a null gamma stays: it is data).
_OMITTED_WHEN_NONE = frozenset({"step_q31", "force_to_setpoint", "q31", "setpoint", "warnings", "loop"})


@dataclass(frozen=True)
class Manifest:
    """What one generation produced, typed; :meth:`to_dict` is the JSON layout of :data:`SCHEMA`.

    Attributes
    ----------
    name : str
        The controller name (prefix of every C symbol).
    dims : Dims
    dt : float
        Sample time [s]; ``dt_float32_hex`` is ``NAME_DT``'s bit pattern.
    method, realisation, style, arithmetic : str
        How the controller was discretised, realised, printed and computed.
    gamma : float or None
        The H-infinity norm of the design, when known.
    config_hash : str or None
        Hash of the design configuration, when known.
    controller : Matrices
        The matrices as given; ``realised`` the tables in the step's coordinates.
    trim : TrimRecord
    safety : SafetyRecord
    multiply_adds : int
        Products per step (outputs and states).
    symbols : Symbols
    source_sha256 : str
        Hash of the generated files.
    targets : dict
        Target name -> build record, filled by ``pygen build``.
    q31 : dict or None
        The fixed-point formats (arithmetic ``"q31"``).
    setpoint : dict or None
        The thrust and tilt limits of ``NAME_force_to_setpoint`` (3-output float32 controllers).
    warnings : list of str or None
        The design's warnings, as ``pygen build`` printed them.
    loop : dict or None
        The sampled loop through the configured ``[vehicle]`` that ``pygen build`` checked:
        stability, largest ``|z|`` and per axis the disk and extra-delay margins (float32 precision).
    """

    generator: Generator
    name: str
    dims: Dims
    dt: float
    dt_float32_hex: str
    method: str
    realisation: str
    style: str
    arithmetic: str
    gamma: float | None
    config_hash: str | None
    provenance: dict[str, Any]
    controller: Matrices
    realised: Realised
    trim: TrimRecord
    safety: SafetyRecord
    multiply_adds: int
    symbols: Symbols
    source_sha256: str
    targets: dict[str, dict[str, Any]] = field(default_factory=dict)
    q31: dict[str, Any] | None = None
    setpoint: dict[str, float] | None = None
    warnings: list[str] | None = None
    loop: dict[str, Any] | None = None
    manifest_version: int = MANIFEST_VERSION

    def to_dict(self) -> dict[str, Any]:
        """The JSON layout (checked against :data:`SCHEMA`); optional fields that are None left out."""
        return _plain(self)

    def to_json(self) -> str:
        """The text of ``NAME.json``: sorted keys, one-space indent, final newline."""
        data = self.to_dict()
        check_schema(data, SCHEMA, f"manifest of {self.name}")
        return json.dumps(data, indent=1, sort_keys=True) + "\n"


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if not (f.name in _OMITTED_WHEN_NONE and getattr(value, f.name) is None)}
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def _typed(cls: type, data: dict[str, Any]) -> Any:
    """``cls`` from checked JSON data, nested dataclass fields built from their objects."""
    hints = typing.get_type_hints(cls)
    values = {}
    for f in dataclasses.fields(cls):
        if f.name in data:
            hint = hints[f.name]
            values[f.name] = _typed(hint, data[f.name]) if dataclasses.is_dataclass(hint) else data[f.name]
    return cls(**values)


def manifest_from_dict(data: Any, where: str = "manifest") -> Manifest:
    """A :class:`Manifest` from decoded JSON, version and schema checked.

    Parameters
    ----------
    data : Any
        The decoded ``NAME.json``.
    where : str
        How to name it in a message (the file's path).

    Returns
    -------
    Manifest

    Raises
    ------
    ManifestError
        One line: not an object, no or another ``manifest_version``, or a
        missing, unknown or ill-typed field.
    """
    if not isinstance(data, dict):
        raise ManifestError(f"{where}: expected a JSON object, got {shown(data)}")
    version = data.get("manifest_version")
    if version is None:
        raise ManifestError(f"{where}: no manifest_version; not a pygen manifest (or one older than version 1)")
    if version != MANIFEST_VERSION or isinstance(version, bool):
        raise ManifestError(f"{where}: manifest_version {shown(version)} is not supported; "
                            f"this pygen reads version {MANIFEST_VERSION}")
    check_schema(data, SCHEMA, where)
    return _typed(Manifest, data)


def read_manifest(path: str | Path) -> Manifest:
    """Read and check the manifest ``NAME.json`` that ``pygen build`` wrote.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Manifest

    Raises
    ------
    BuildError
        One line for an unreadable, oversized or invalid file, or any
        :class:`ManifestError` of :func:`manifest_from_dict`.
    """
    data = read_json_object(path, MAX_MANIFEST_BYTES, "pygen manifest", f"{MAX_MANIFEST_BYTES >> 20} MB", BuildError)
    return manifest_from_dict(data, str(path))


def _rows(m: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in m]


def _matrix_record(m: np.ndarray) -> MatrixRecord:
    m32 = np.asarray(m, dtype=np.float64).astype(np.float32)
    return MatrixRecord(float32_hex=[[f32_hex(float(v)) for v in row] for row in m32], float32=_rows(m32))


def _safety_record(safety: Safety) -> SafetyRecord:
    return SafetyRecord(
        saturation=safety.saturation, anti_windup=safety.anti_windup,
        u_min=[float(v) for v in safety.u_min], u_max=[float(v) for v in safety.u_max],
        u_safe=[float(v) for v in safety.u_safe], x_bound=[float(np.float32(v)) for v in safety.x_bound],
        max_error=safety.max_error, fault_after=safety.fault_after,
        Q=_matrix_record(safety.Q), freeze=list(safety.freeze), P=_matrix_record(safety.P),
    )


def _symbols(name: str, q31: bool, setpoint: bool) -> Symbols:
    NAME = name.upper()
    macros = {k: f"{NAME}_{k}" for k in ("NX", "NE", "NU", "DT")}
    if q31:
        macros.update({k: f"{NAME}_{k}" for k in ("E_FRAC_BITS", "U_FRAC_BITS", "E_SCALE", "U_SCALE", "MAX_ERROR_Q")})
    return Symbols(
        header=f"{name}.h", source=f"{name}.c", state_type=f"{name}_state_t", status_type=f"{name}_status_t",
        init=f"{name}_init", reset=f"{name}_reset", step=f"{name}_step", status_str=f"{name}_status_str",
        set_output=f"{name}_set_output", macros=macros, statuses={f"{NAME}_{s}": v for s, v, _ in STATUSES},
        step_q31=f"{name}_step_q31" if q31 else None,
        force_to_setpoint=f"{name}_force_to_setpoint" if setpoint else None,
    )


def build_manifest(spec: ControllerSpec, r: Realisation, prog: StepProgram, files: dict[str, str],
                   qprog: Q31Program | None = None, setpoint: dict[str, float] | None = None) -> Manifest:
    """The manifest of one generation.

    Parameters
    ----------
    spec : ControllerSpec
        What was asked for.
    r : Realisation
        The realisation the C uses.
    prog : StepProgram
        Its sums and safety data.
    files : dict
        File name -> generated text (hashed into ``source_sha256``).
    qprog : Q31Program, optional
        The fixed-point program, for arithmetic ``"q31"``.
    setpoint : dict, optional
        The limits of ``NAME_force_to_setpoint`` when the C has it
        (:func:`pygen.codegen.setpoint.setpoint_manifest`).

    Returns
    -------
    Manifest
        With no build targets yet (``pygen build`` adds them).
    """
    safety = prog.safety.limits
    n, ne = r.B.shape
    return Manifest(
        generator=Generator(name="pygen", version=__version__),
        name=spec.name, dims=Dims(nx=n, ne=ne, nu=r.C.shape[0]), dt=spec.dt, dt_float32_hex=f32_hex(spec.dt),
        method=spec.method, realisation=r.kind, style=spec.style, arithmetic=spec.arithmetic,
        gamma=spec.provenance.get("gamma"), config_hash=spec.provenance.get("config_hash"),
        provenance=spec.provenance,
        controller=Matrices(A=_rows(spec.A), B=_rows(spec.B), C=_rows(spec.C), D=_rows(spec.D)),
        realised=Realised(F=_matrix_record(r.F), B=_matrix_record(r.B), C=_matrix_record(r.C),
                          D=_matrix_record(r.D), T=_rows(np.asarray(r.T).astype(np.float32)),
                          incremental=r.incremental),
        trim=TrimRecord(float64=[float(v) for v in spec.trim], float32_hex=[f32_hex(float(v)) for v in spec.trim]),
        safety=_safety_record(safety),
        multiply_adds=sum(len(a.terms) for a in prog.outputs + prog.states),
        symbols=_symbols(spec.name, qprog is not None, setpoint is not None),
        source_sha256=hashlib.sha256("".join(files[k] for k in sorted(files)).encode()).hexdigest(),
        q31=q31_manifest(qprog) if qprog is not None else None,
        setpoint=setpoint,
    )
