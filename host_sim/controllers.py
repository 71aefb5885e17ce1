"""The controllers the closed-loop simulator runs, one kind each.

:class:`CController`
    The generated C, built for the host with cffi; the C loop calls its
    ``NAME_step`` through a function pointer (``pg_f32_ctrl``).
:class:`Float32Controller`
    The numpy float32 twin of that step (:class:`host_sim.reference.Float32Reference`),
    bit-identical to the C.
:class:`Float64Controller`
    The design in float64 (:class:`host_sim.reference.Float64Reference`).
:class:`StateFeedbackController`
    Full-state feedback ``u = trim + K (x_ref - x)`` (the LQR baseline); the C loop runs
    its law in C (``pg_sf_ctrl``), :meth:`StateFeedbackController.step` is its Python twin.

The first three take the velocity error only (:class:`Controller`); state feedback
also reads the measured plant state.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from host_sim.cffi_build import HostController, build_host_module
from host_sim.reference import STATUS, Float32Reference, Float64Reference
from pygen.codegen.manifest import Manifest

__all__ = [
    "CONTROLLER_KINDS",
    "Controller",
    "CController",
    "Float32Controller",
    "Float64Controller",
    "StateFeedbackController",
    "status_name",
]

CONTROLLER_KINDS = ("c", "float32", "float64")
_STATUS_NAMES = {value: name for name, value in STATUS.items()}
# [phi_L, theta_L, vx, vy, vz, dphi_L, dtheta_L] of the 7-state model in the 10-state plant state
_VELOCITY = slice(2, 5)
_PENDULUM = (0, 1, 5, 6)
_PENDULUM_STATE = (3, 4, 8, 9)


def status_name(code: int) -> str:
    """Name of a status code of the generated C (``"SATURATED"``, ...); unknown codes as digits.

    Parameters
    ----------
    code : int

    Returns
    -------
    str
    """
    return _STATUS_NAMES.get(int(code), str(code))


@runtime_checkable
class Controller(Protocol):
    """What the simulator needs from an output-feedback controller.

    ``step(e)`` takes the velocity error (3, NED, m/s; array of ``input_dtype``)
    and returns the total force command (3, N), advancing the state by one period
    ``dt``. ``reset()`` returns the state to zero. A controller may also expose
    ``last_status`` (int >= 0, the status of the last step; 0 = normal), which
    the simulator records per period, and ``status_name(code)``.
    """

    kind: str
    dt: float
    input_dtype: type

    def reset(self) -> None:
        """Return the controller state to zero."""

    def step(self, e: np.ndarray) -> np.ndarray:
        """One period: error ``e`` (3) in, total force (3) out."""


@dataclass
class CController:
    """The generated C, built for the host with cffi. State lives in a C struct.

    Parameters
    ----------
    host : host_sim.cffi_build.HostController
        The loaded module.
    header : str
        Text of the generated ``NAME.h`` (the C loop's adapter is compiled against it).
    dt : float
        Controller period [s].
    """

    host: HostController
    header: str
    dt: float
    kind: str = "c"
    input_dtype: type = np.float32

    def __post_init__(self) -> None:
        ffi, lib, name = self.host.ffi, self.host.lib, self.host.name
        self.state = self.host.new_state()
        self._step = getattr(lib, f"{name}_step")
        self._reset = getattr(lib, f"{name}_reset")
        self._e = ffi.new("float[]", self.host.ne)
        self._u = ffi.new("float[]", self.host.nu)
        self._u_view = np.frombuffer(ffi.buffer(self._u), dtype=np.float32)
        self.last_status = 0

    @classmethod
    def from_code(cls, code: Any) -> "CController":
        """Build from a :class:`pygen.codegen.render.GeneratedCode`."""
        return cls.from_files(code.files, code.manifest)

    @classmethod
    def from_files(cls, files: dict[str, str], manifest: Manifest) -> "CController":
        """Build from the generated files and their manifest (what a worker process is sent)."""
        dims = manifest.dims
        host = build_host_module(files, manifest.name, dims.nx, dims.ne, dims.nu)
        return cls(host=host, header=files[f"{manifest.name}.h"], dt=float(manifest.dt))

    @property
    def name(self) -> str:
        """The controller's C name prefix."""
        return self.host.name

    def reset(self) -> None:
        """``NAME_reset``: state to zero."""
        self._reset(self.state)

    def step(self, e: np.ndarray) -> np.ndarray:
        """``NAME_step`` on ``e`` rounded to float32; the force (float32, 3)."""
        e32 = np.asarray(e, dtype=np.float32)
        for i in range(self.host.ne):
            self._e[i] = float(e32[i])
        self.last_status = int(self._step(self.state, self._e, self._u))
        return self._u_view.copy()

    def status_name(self, code: int) -> str:
        """Name of a status code from ``NAME_status_str``, without the ``NAME_`` prefix."""
        text = self.host.ffi.string(getattr(self.host.lib, f"{self.name}_status_str")(int(code))).decode()
        prefix = self.name.upper() + "_"
        return text[len(prefix):] if text.startswith(prefix) else text

    def addresses(self) -> tuple[int, int]:
        """``(address of NAME_step, address of the state struct)`` for the C loop."""
        ffi = self.host.ffi
        step = ffi.addressof(self.host.lib, f"{self.name}_step")
        return int(ffi.cast("uintptr_t", step)), int(ffi.cast("uintptr_t", self.state))


@dataclass
class _ReferenceController:
    """A host reference (``step_status(e) -> (u, status)``) as a :class:`Controller`."""

    inner: Any
    dt: float
    kind: str
    input_dtype: type
    last_status: int = 0

    def reset(self) -> None:
        """State to zero."""
        self.inner.reset()

    def step(self, e: np.ndarray) -> np.ndarray:
        """One step of the reference on ``e`` in ``input_dtype``; the force (3)."""
        u, status = self.inner.step_status(np.asarray(e, dtype=self.input_dtype))
        self.last_status = int(status)
        return u

    def status_name(self, code: int) -> str:
        """Name of a status code (those of the generated C)."""
        return status_name(code)


@dataclass
class Float32Controller(_ReferenceController):
    """The numpy float32 reference, bit-identical to the C step: ``Float32Controller(inner, dt)``
    with ``inner`` a :class:`host_sim.reference.Float32Reference` and ``dt`` the period [s]."""

    kind: str = "float32"
    input_dtype: type = np.float32

    @classmethod
    def from_code(cls, code: Any) -> "Float32Controller":
        """The float32 twin of a :class:`pygen.codegen.render.GeneratedCode`."""
        return cls(Float32Reference(code.realisation, code.program), dt=float(code.manifest.dt))


@dataclass
class Float64Controller(_ReferenceController):
    """The discrete design in float64: ``Float64Controller(inner, dt)`` with ``inner`` a
    :class:`host_sim.reference.Float64Reference` and ``dt`` the period [s]."""

    kind: str = "float64"
    input_dtype: type = np.float64

    @classmethod
    def from_design(cls, design: Any) -> "Float64Controller":
        """The bare linear design ``design.discrete.sys`` of a
        :class:`pygen.design.pipeline.Design`, trim added (no output limits)."""
        K = design.discrete.sys
        inner = Float64Reference(
            np.asarray(K.A, float), np.asarray(K.B, float), np.asarray(K.C, float),
            np.asarray(K.D, float), np.asarray(design.plant.trim_force, float),
        )
        return cls(inner=inner, dt=float(design.discrete.dt))

    @classmethod
    def from_code(cls, code: Any) -> "Float64Controller":
        """The float64 twin of a :class:`pygen.codegen.render.GeneratedCode`: its matrices
        with the same output limits and guards as the C, so C and float64 are compared
        like for like."""
        return cls(inner=Float64Reference.from_generated(code), dt=float(code.manifest.dt))


@dataclass
class StateFeedbackController:
    """Full-state feedback of the measured state, with optional output clamping.

    ``u = trim + K_v e - K_p x_p``: ``K`` (3 x 7) acts on the 7-state hover model
    ``[phi_L, theta_L, vx, vy, vz, dphi_L, dtheta_L]``; ``K_v`` are its velocity
    columns, applied to the error ``e = r - v_meas``, and ``K_p`` its pendulum
    columns, applied to the measured ``x_p = [phi_L, theta_L, dphi_L, dtheta_L]``
    (as delayed as the velocity, without its noise). Clamped to
    ``[u_min, u_max]`` when both are given (status 1, ``SATURATED``).

    The simulator runs this law in C (``pg_sf_ctrl``); :meth:`step` computes the
    same sums in the same order, so the two agree bit for bit.

    Parameters
    ----------
    K : numpy.ndarray
        3 x 7 gain.
    trim : numpy.ndarray
        Hover force (3) [N].
    dt : float
        Controller period [s].
    u_min, u_max : numpy.ndarray, optional
        Force limits (3 each) [N].
    """

    K: np.ndarray
    trim: np.ndarray
    dt: float
    u_min: np.ndarray | None = None
    u_max: np.ndarray | None = None
    kind: str = "lqr"
    input_dtype: type = np.float64

    @property
    def clamps(self) -> bool:
        """Whether the output is clamped to the force limits."""
        return self.u_min is not None and self.u_max is not None

    def step(self, e: np.ndarray, x_pend: np.ndarray) -> tuple[np.ndarray, int]:
        """``(u, status)`` for velocity error ``e`` (3) and pendulum states ``x_pend`` (4):
        the total force (3, N) and 1 when an entry was clamped, else 0."""
        K = np.asarray(self.K, dtype=np.float64)
        e = [float(v) for v in e]
        x = [float(v) for v in x_pend]
        u = np.empty(3)
        clamped = 0
        for i in range(3):
            kv = K[i, _VELOCITY.start] * e[0]
            for j in (1, 2):
                kv += K[i, _VELOCITY.start + j] * e[j]
            kp = K[i, _PENDULUM[0]] * x[0]
            for j in (1, 2, 3):
                kp += K[i, _PENDULUM[j]] * x[j]
            v = (float(self.trim[i]) + kv) - kp
            if self.clamps:
                lo, hi = float(self.u_min[i]), float(self.u_max[i])
                w = lo if v < lo else v  # the C's comparisons: a NaN passes and counts as clamped
                w = hi if w > hi else w
                clamped |= int(w != v)
                v = w
            u[i] = v
        return u, clamped

    def step_measured(self, e: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, int]:
        """:meth:`step` with the pendulum states taken from the measured 10-state ``y``."""
        return self.step(e, np.asarray(y)[list(_PENDULUM_STATE)])

    def context(self, ffi: Any) -> Any:
        """A ``pg_sf_ctx_t *`` of ``ffi`` holding this law, for ``pg_sf_ctrl``."""
        ctx = ffi.new("pg_sf_ctx_t *")
        ctx.K = [float(v) for v in np.asarray(self.K, dtype=np.float64).ravel()]
        ctx.trim = [float(v) for v in self.trim]
        ctx.clamp = int(self.clamps)
        if self.clamps:
            ctx.u_min = [float(v) for v in self.u_min]
            ctx.u_max = [float(v) for v in self.u_max]
        return ctx

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def status_name(self, code: int) -> str:
        """``OK`` or ``SATURATED``."""
        return status_name(code)
