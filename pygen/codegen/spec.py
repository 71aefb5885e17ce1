"""The controller to emit: :class:`ControllerSpec`, and its constructors.

Every way into code generation (plain matrices, a python-control
``StateSpace``, a design, a ``--controller`` JSON file) ends in
:func:`spec_from_matrices`, which checks shapes and values once: every number
must be a finite, normal float32 value or zero.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pygen.codegen.controller_json import read_controller_json
from pygen.codegen.realise import REALISATIONS
from pygen.codegen.safety import FLOAT32_MAX, FLOAT32_TINY
from pygen.core.config import DesignConfig, LimitsSpec, config_from_dict, config_hash
from pygen.core.errors import BuildError, ConfigError, choice, shown
from pygen.core.limits import force_limits
from pygen.core.names import name_problem
from pygen.design.lock import DesignLock, lock_from_design
from pygen.design.pipeline import Design
from pygen.design.shaper import Shaper

__all__ = [
    "STYLES",
    "ControllerSpec",
    "spec_from_matrices",
    "spec_from_statespace",
    "spec_from_json",
    "spec_from_lock",
    "spec_from_design",
]

STYLES = ("straight", "loops")


@dataclass(frozen=True)
class ControllerSpec:
    """A discrete controller to emit: ``x+ = A x + B e``, ``u = C x + D e + trim``.

    Attributes
    ----------
    name : str
        C identifier prefix of every emitted symbol (``NAME_step``, ...).
    A, B, C, D : ndarray
        The discrete state-space matrices (float64, each entry float32-exact in kind).
    dt : float
        Sample time [s].
    trim : ndarray
        Hover trim added to every output [N].
    realisation : str
        One of :data:`pygen.codegen.realise.REALISATIONS`.
    style : str
        One of :data:`STYLES`: straight-line sums or table loops.
    method : str
        How the controller was discretised (printed into the C preamble).
    provenance : dict
        ``gamma``, ``config_hash`` and ``source`` where known.
    limits : LimitsSpec
        Anti-windup, input guard and state-bound settings.
    u_min, u_max : ndarray or None
        Absolute output limits (trim included); None: bounds derived from the coefficients.
    arithmetic : str
        ``"float32"``, or ``"q31"`` for the fixed-point step of :mod:`pygen.codegen.q31`.
    limits_source : str
        Where ``u_min``/``u_max`` come from: ``"user"`` or ``"vehicle"``.
    allow_unstable : bool
        Emit an unstable or marginal A (the state bound and reset keep it finite).
    """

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
    shaper: Shaper | None = None  # also emit NAME_track (templates/track*.j2) with this reference shaper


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


def _output_bounds(u_min: Any, u_max: Any, nu: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Checked absolute output limits: both or neither, finite, each ``u_min < u_max``."""
    bounds = []
    for label, b in (("u_min", u_min), ("u_max", u_max)):
        if b is None:
            bounds.append(None)
            continue
        arr = _float32_matrix(f"controller {label}", b,
                              hint="; limits must be finite: omit u_min and u_max to get bounds derived from the controller").ravel()
        if arr.shape != (nu,):
            raise BuildError(f"controller {label}: expected {nu} finite numbers, got shape {arr.shape}")
        bounds.append(arr)
    if (bounds[0] is None) != (bounds[1] is None):
        raise BuildError("controller limits: give both u_min and u_max, or neither")
    if bounds[0] is not None and not np.all(bounds[0] < bounds[1]):
        raise BuildError("controller limits: every u_min must be below its u_max")
    return bounds[0], bounds[1]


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

    Parameters
    ----------
    name : str
        C identifier prefix (checked by :func:`pygen.core.names.name_problem`).
    A, B, C, D : array_like
        Discrete state-space matrices.
    dt : float
        Sample time [s], a positive normal float32 number.
    trim : array_like, optional
        Hover trim per output (default zeros).
    realisation, style, method, provenance, limits, limits_source, allow_unstable
        As the :class:`ControllerSpec` attributes of the same names.
    u_min, u_max : array_like, optional
        Absolute output limits (trim included), both or neither. Without them
        the step still clamps, to bounds derived from the coefficients that a
        valid input never reaches (see :mod:`pygen.codegen.safety`).

    Returns
    -------
    ControllerSpec

    Raises
    ------
    BuildError
        When a number is not a finite, normal float32 value or zero (booleans,
        values that overflow float32 and non-zero values that would round to a
        subnormal or to zero are refused), shapes disagree, or an option is unknown.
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
        with np.errstate(over="ignore", under="ignore"):
            as_f32 = float(np.float32(dt))
        raise BuildError(f"controller dt: {float(dt):.3g} s is not a normal float32 number (NAME_DT would be {as_f32!r})")
    trim_arr = np.zeros(C.shape[0]) if trim is None else _float32_matrix("controller trim", trim).ravel()
    if trim_arr.shape != (C.shape[0],):
        raise BuildError(f"controller trim: expected {C.shape[0]} finite numbers, got shape {trim_arr.shape}")
    choice(realisation, REALISATIONS, "realisation", error=BuildError)
    choice(style, STYLES, "code style", error=BuildError)
    lower, upper = _output_bounds(u_min, u_max, C.shape[0])
    return ControllerSpec(
        name=name, A=A, B=B, C=C, D=D, dt=float(dt), trim=trim_arr,
        realisation=realisation, style=style, method=method, provenance=dict(provenance or {}),
        limits=limits or LimitsSpec(), u_min=lower, u_max=upper,
        limits_source=limits_source, allow_unstable=bool(allow_unstable),
    )


def spec_from_statespace(sys: Any, trim: Any = None, name: str = "hinf", **kwargs: Any) -> ControllerSpec:
    """From a discrete python-control ``StateSpace``.

    Parameters
    ----------
    sys : control.StateSpace
        Discrete-time system (``sys.dt`` a number > 0).
    trim : array_like, optional
        Hover trim per output.
    name : str
        C identifier prefix.
    **kwargs
        Passed on to :func:`spec_from_matrices`.

    Returns
    -------
    ControllerSpec

    Raises
    ------
    BuildError
        When ``sys`` is continuous-time or its ``dt`` is unspecified (``True``).
    """
    dt = sys.dt
    if dt is None or dt is True or not dt or dt <= 0:
        raise BuildError("controller must be a discrete-time StateSpace with a numeric dt > 0")
    return spec_from_matrices(name, sys.A, sys.B, sys.C, sys.D, float(dt), trim, **kwargs)


def _vehicle_limits(cfg: DesignConfig, kwargs: dict[str, Any]) -> None:
    """The vehicle's force limits of ``cfg`` into ``kwargs`` (unless the caller gave limits)."""
    if cfg.limits.saturation:
        u_min, u_max = force_limits(cfg.plant, cfg.limits)
        kwargs.setdefault("u_min", u_min)
        kwargs.setdefault("u_max", u_max)
        kwargs.setdefault("limits_source", "vehicle")


def _design_limits(path: Path, raw_config: dict[str, Any], kwargs: dict[str, Any]) -> None:
    """The vehicle force limits and limit settings of the design a whole ``pygen design --json`` came from."""
    try:
        cfg = config_from_dict(raw_config)
    except ConfigError as exc:
        raise BuildError(f"{path}: its config: {exc}") from None
    kwargs.setdefault("limits", cfg.limits)
    _vehicle_limits(cfg, kwargs)


def spec_from_json(path: str | Path, name: str = "hinf", trim: Any = None, **kwargs: Any) -> ControllerSpec:
    """From a controller JSON file (read and checked by :func:`read_controller_json`).

    Parameters
    ----------
    path : str or Path
        The ``controller`` object of ``pygen design --json``, or the whole
        output of that command (then its ``trim_force``, gamma and the vehicle
        force limits of its ``config`` are used).
    name : str
        C identifier prefix.
    trim : array_like, optional
        Overrides the file's trim.
    **kwargs
        Passed on to :func:`spec_from_matrices`; ``u_min``/``u_max`` given here
        override the file's. Without limits (in the object, or a whole design)
        the output bounds are derived from the coefficients.

    Returns
    -------
    ControllerSpec

    Raises
    ------
    BuildError
        With one line for a bad file (size, syntax, types, shapes, float32 range).
    """
    path = Path(path)
    caller_limits = kwargs.get("u_min") is not None or kwargs.get("u_max") is not None
    read = read_controller_json(path)
    data = read.controller
    trim = read.trim if trim is None else trim
    if read.design_config is not None:
        _design_limits(path, read.design_config, kwargs)
    if not caller_limits and (data.get("u_min") is not None or data.get("u_max") is not None):
        kwargs["u_min"], kwargs["u_max"], kwargs["limits_source"] = data.get("u_min"), data.get("u_max"), "user"
    return spec_from_matrices(
        name, data["A"], data["B"], data["C"], data["D"], data["dt"], trim,
        method=data.get("method", "unknown"), provenance=read.provenance, **kwargs,
    )


def spec_from_lock(lock: DesignLock, cfg: DesignConfig, name: str = "hinf", **kwargs: Any) -> ControllerSpec:
    """From a design's numbers (:class:`pygen.design.lock.DesignLock`) and the config they came from.

    Parameters
    ----------
    lock : DesignLock
        The discrete controller, trim, gamma and shaper of a design.
    cfg : DesignConfig
        The design's config: its limits settings and (with ``limits.saturation``) the
        vehicle's force limits are used.
    name : str
        C identifier prefix.
    **kwargs
        Passed on to :func:`spec_from_matrices`.

    Returns
    -------
    ControllerSpec
    """
    K = lock.controller
    provenance = {"gamma": lock.gamma, "config_hash": lock.config_hash, "source": "design"}
    _vehicle_limits(cfg, kwargs)
    spec = spec_from_matrices(
        name, K.A, K.B, K.C, K.D, lock.dt, lock.trim,
        method=lock.method, provenance=provenance, limits=cfg.limits, **kwargs,
    )
    return dataclasses.replace(spec, shaper=lock.shaper)  # None unless [reference] enabled


def spec_from_design(design: Design, name: str = "hinf", **kwargs: Any) -> ControllerSpec:
    """From a :class:`pygen.design.pipeline.Design`: :func:`spec_from_lock` of its lock.

    Parameters
    ----------
    design : Design
        A finished design; its discrete controller, trim, gamma, config hash
        and (with ``limits.saturation``) the vehicle's force limits are used.
    name : str
        C identifier prefix.
    **kwargs
        Passed on to :func:`spec_from_matrices`.

    Returns
    -------
    ControllerSpec
    """
    return spec_from_lock(lock_from_design(design), design.config, name, **kwargs)
