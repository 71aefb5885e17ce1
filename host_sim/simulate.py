"""Closed-loop simulation: a sampled controller on the nonlinear (or linear) plant.

Every controller period ``dt`` (row ``k``, time ``k dt``):

1. the true velocity ``v`` is measured, ``delay_periods`` periods old, plus noise;
2. ``e = r - v_meas`` is computed in float64 and handed to the controller
   (float32 controllers receive it rounded to float32, as the firmware would);
3. the controller's total force ``u`` (trim included) is held (zero-order hold)
   while the plant is integrated over the period by ``substeps`` fixed RK4 steps,
   with the environmental force ``f_e`` of that period held too.

The loop itself runs in C (:mod:`host_sim.plant_fast`). The controller is any
object following :class:`Controller`: :class:`CController` (the generated C,
built with :func:`host_sim.cffi_build.build_host_module`, called from the C loop
through a function pointer), :class:`Float32Controller` (the numpy float32
reference) or :class:`DoubleController` (the float64 design); Python
controllers are called back from the C loop once per period.

A run can be split: pass ``stop`` to stop early and ``initial=result.final``
(with the same controller object, whose state carries over) to continue.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from host_sim import reference
from host_sim.cffi_build import HostController, build_host_module
from host_sim.plant_fast import FastPlant, PlantModule, load_plant_module
from host_sim.reference import Float32Reference, Float64Controller
from host_sim.scenarios import Scenario, ScenarioSignals, scenario_signals
from pygen.codegen.manifest import Manifest
from pygen.core.errors import PygenError


__all__ = [
    "CONTROLLER_KINDS",
    "Controller",
    "CController",
    "Float32Controller",
    "DoubleController",
    "SimState",
    "SimResult",
    "SimulationError",
    "default_substeps",
    "initial_state",
    "simulate",
]

CONTROLLER_KINDS = ("c", "float32", "float64")


class SimulationError(PygenError, RuntimeError):
    """The closed loop could not be run as asked (mismatched dt, diverged plant, ...)."""


@runtime_checkable
class Controller(Protocol):
    """What the simulator needs from a controller.

    ``step(e)`` takes the velocity error (3, NED, m/s; array of ``input_dtype``)
    and returns the total force command (3, N), advancing the state by one period
    ``dt``. ``reset()`` returns the state to zero. A controller may also expose
    ``last_status`` (int >= 0, the status of the last step; 0 = normal), which
    the simulator records per period.
    """

    kind: str
    dt: float
    input_dtype: type

    def reset(self) -> None: ...

    def step(self, e: np.ndarray) -> np.ndarray: ...


@dataclass
class CController:
    """The generated C, built for the host with cffi. State lives in a C struct."""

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
        return self.host.name

    def reset(self) -> None:
        self._reset(self.state)

    def step(self, e: np.ndarray) -> np.ndarray:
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
class Float32Controller:
    """The numpy float32 reference, bit-identical to the C step."""

    reference: Float32Reference
    dt: float
    kind: str = "float32"
    input_dtype: type = np.float32
    last_status: int = 0

    @classmethod
    def from_code(cls, code: Any) -> "Float32Controller":
        return cls(Float32Reference(code.realisation, code.program), dt=float(code.manifest.dt))

    def reset(self) -> None:
        self.reference.reset()

    def step(self, e: np.ndarray) -> np.ndarray:
        u, self.last_status = _step_status(self.reference, np.asarray(e, dtype=np.float32))
        return u

    def status_name(self, code: int) -> str:
        return _status_name(code)


@dataclass
class DoubleController:
    """The discrete design in float64 (``design.discrete.sys``, trim added)."""

    inner: Float64Controller
    dt: float
    kind: str = "float64"
    input_dtype: type = np.float64
    last_status: int = 0

    @classmethod
    def from_design(cls, design: Any) -> "DoubleController":
        """The bare linear design ``design.discrete.sys`` (no output limits)."""
        K = design.discrete.sys
        inner = Float64Controller(
            np.asarray(K.A, float), np.asarray(K.B, float), np.asarray(K.C, float),
            np.asarray(K.D, float), np.asarray(design.plant.trim_force, float),
        )
        return cls(inner=inner, dt=float(design.discrete.dt))

    @classmethod
    def from_code(cls, code: Any) -> "DoubleController":
        """The float64 twin of a :class:`pygen.codegen.render.GeneratedCode`: its matrices and,
        where :class:`Float64Controller` provides ``from_generated``, the same
        output limits and guards as the C, so C and float64 are compared like for like."""
        make = getattr(Float64Controller, "from_generated", None)
        if make is not None:
            inner = make(code)
        else:
            K = code.manifest.controller
            inner = Float64Controller(
                *K.arrays(),
                np.asarray(code.manifest.trim.float64, dtype=float),
            )
        return cls(inner=inner, dt=float(code.manifest.dt))

    def reset(self) -> None:
        self.inner.reset()

    def step(self, e: np.ndarray) -> np.ndarray:
        u, self.last_status = _step_status(self.inner, np.asarray(e, dtype=np.float64))
        return u

    def status_name(self, code: int) -> str:
        return _status_name(code)


def _step_status(reference: Any, e: np.ndarray) -> tuple[np.ndarray, int]:
    """``(u, status)`` from a reference with ``step_status``, else ``(step(e), 0)``."""
    step_status = getattr(reference, "step_status", None)
    if step_status is not None:
        u, status = step_status(e)
        return u, int(status)
    return reference.step(e), 0


def _status_name(code: int) -> str:

    names = {v: k for k, v in getattr(reference, "STATUS", {"OK": 0}).items()}
    return names.get(int(code), str(code))


@dataclass(frozen=True)
class SimState:
    """Where a run stopped: next period index, plant state (10) and delay line."""

    k: int
    plant: np.ndarray
    vbuf: np.ndarray  # (delay_periods, 3) true velocities, oldest first


@dataclass(frozen=True)
class SimResult:
    """One run, one row per controller period (time ``k dt``, before the step).

    ``state`` is the 10-state ``[x, y, z, phi_L, theta_L, vx, vy, vz, dphi, dtheta]``
    (rad, m, m/s); ``force`` the controller's total force held over the period (N);
    ``e`` the controller inputs exactly as fed (float32 for float32 controllers,
    so they can be replayed); ``f_env`` the environmental force (N); ``status``
    the controller's status per period (0 = normal) and ``status_names`` the
    names of the codes that occurred.
    """

    scenario: Scenario
    controller: str
    plant: str
    dt: float
    substeps: int
    time: np.ndarray
    reference: np.ndarray
    state: np.ndarray
    force: np.ndarray
    e: np.ndarray
    f_env: np.ndarray
    final: SimState
    status: np.ndarray | None = None
    status_names: dict[int, str] = field(default_factory=dict)
    seconds: float = field(default=0.0, compare=False)

    @property
    def velocity(self) -> np.ndarray:
        return self.state[:, 5:8]

    @property
    def angles(self) -> np.ndarray:
        """Load angles ``[phi_L, theta_L]`` in rad."""
        return self.state[:, 3:5]

    @property
    def angles_deg(self) -> np.ndarray:
        return np.degrees(self.state[:, 3:5])


def default_substeps(dt: float, max_step: float = 1e-3) -> int:
    """RK4 sub-steps per period so that the plant step is at most ``max_step`` s."""
    return max(1, math.ceil(dt / max_step - 1e-9))


def initial_state(signals: ScenarioSignals) -> SimState:
    """At rest at hover, the delay line full of zero velocities."""
    return SimState(k=0, plant=np.zeros(10), vbuf=np.zeros((signals.delay_periods, 3)))


class _PyRunner:
    """Callable behind the ``pg_py_ctrl`` handle: one Python controller step."""

    def __init__(self, controller: Controller, ffi: Any) -> None:
        self.controller = controller
        self.ffi = ffi
        self.dtype = controller.input_dtype
        self.error: BaseException | None = None

    def __call__(self, e_ptr: Any, u_ptr: Any) -> int:
        try:
            e = np.frombuffer(self.ffi.buffer(e_ptr, 24), dtype=np.float64).astype(self.dtype)
            u = self.controller.step(e)
            u_ptr[0], u_ptr[1], u_ptr[2] = float(u[0]), float(u[1]), float(u[2])
            return int(getattr(self.controller, "last_status", 0))
        except BaseException as exc:  # re-raised after the C loop returns
            self.error = exc
            return -2


def simulate(
    controller: Controller,
    plant: FastPlant,
    scenario: Scenario,
    dt: float | None = None,
    *,
    substeps: int | None = None,
    initial: SimState | None = None,
    stop: int | None = None,
    signals: ScenarioSignals | None = None,
    python_loop: bool = False,
) -> SimResult:
    """Run ``controller`` in closed loop with ``plant`` through ``scenario``.

    Parameters
    ----------
    controller : Controller
        Its state is used as is (call ``reset()`` first for a fresh run).
    plant : FastPlant
        :func:`host_sim.plant_fast.nonlinear_plant` or ``linear_plant``.
    scenario : Scenario
        What drives the run; sampled with :func:`scenario_signals` unless
        ``signals`` (sampled from the same scenario) is given.
    dt : float, optional
        Controller period; defaults to ``controller.dt`` and must equal it.
    substeps : int, optional
        RK4 steps per period (default :func:`default_substeps`).
    initial : SimState, optional
        Continue from here (``result.final`` of an earlier part).
    stop : int, optional
        Period index to stop before (default: the end of the scenario).
    python_loop : bool
        Call even a :class:`CController` back through Python (for testing the
        loop; results are identical).

    Returns
    -------
    SimResult
    """
    dt = float(controller.dt if dt is None else dt)
    if abs(dt - controller.dt) > 1e-12 * dt:
        raise SimulationError(
            f"controller was designed for dt {controller.dt:g} s but the run uses {dt:g} s; "
            "redesign with discretisation.dt"
        )
    if signals is None:
        signals = scenario_signals(scenario, dt)
    elif abs(signals.dt - dt) > 1e-12 * dt:
        raise SimulationError(f"signals sampled at {signals.dt:g} s, run at {dt:g} s")
    nsub = default_substeps(dt) if substeps is None else int(substeps)
    if nsub < 1:
        raise SimulationError(f"substeps: must be >= 1, got {substeps!r}")
    start = initial_state(signals) if initial is None else initial
    k0 = start.k
    k1 = signals.n if stop is None else min(int(stop), signals.n)
    if not 0 <= k0 <= k1:
        raise SimulationError(f"cannot run periods {k0}..{k1} of {signals.n}")
    n = k1 - k0
    fast = isinstance(controller, CController) and not python_loop
    module: PlantModule = (
        load_plant_module(controller.header, controller.name) if fast else load_plant_module()
    )
    ffi, lib = module.ffi, module.lib

    s = np.array(start.plant, dtype=np.float64)
    vbuf = np.array(start.vbuf, dtype=np.float64).reshape(signals.delay_periods, 3)
    vbuf_c = np.ascontiguousarray(vbuf).ravel() if vbuf.size else np.zeros(1)
    r = np.ascontiguousarray(signals.reference[k0:k1])
    fe = np.ascontiguousarray(signals.f_env[k0:k1])
    noise = np.ascontiguousarray(signals.noise[k0:k1])
    xs = np.empty((n, 10))
    es = np.empty((n, 3))
    us = np.empty((n, 3))
    st = np.zeros(n, dtype=np.intc)
    status = ffi.new("int *")
    runner = None
    if fast:
        ctx = ffi.new("pg_f32_ctx_t *")
        ctx.step, ctx.state = controller.addresses()
        fn = ffi.addressof(lib, "pg_f32_ctrl")
    else:
        runner = _PyRunner(controller, ffi)
        ctx = ffi.new_handle(runner)
        fn = ffi.addressof(lib, "pg_py_ctrl")
    buf = ffi.from_buffer
    t0 = _time.perf_counter()
    done = lib.pg_run(
        plant.struct(module), fn, ctx, buf("double[]", s), buf("double[]", vbuf_c),
        signals.delay_periods, n, nsub, dt, buf("double[]", r), buf("double[]", fe),
        buf("double[]", noise), buf("double[]", xs), buf("double[]", es), buf("double[]", us),
        buf("int[]", st), status,
    )
    seconds = _time.perf_counter() - t0
    if runner is not None and runner.error is not None:
        raise runner.error
    if status[0] != 0:
        t_fail = (k0 + done) * dt
        what = "plant state is no longer finite" if status[0] == -1 else f"controller returned {status[0]}"
        raise SimulationError(f"closed loop stopped at t = {t_fail:.6g} s: {what}")
    names = {}
    namer = getattr(controller, "status_name", None)
    for code in np.unique(st).tolist():
        names[int(code)] = namer(code) if namer is not None else ("OK" if code == 0 else str(code))
    final = SimState(k=k1, plant=s.copy(), vbuf=vbuf_c[: vbuf.size].reshape(signals.delay_periods, 3).copy())
    return SimResult(
        scenario=scenario,
        controller=controller.kind,
        plant=plant.kind,
        dt=dt,
        substeps=nsub,
        time=signals.time[k0:k1].copy(),
        reference=r,
        state=xs,
        force=us,
        e=es.astype(controller.input_dtype),
        f_env=fe,
        final=final,
        status=st.astype(np.int32),
        status_names=names,
        seconds=seconds,
    )
