"""C twin of :func:`pygen.core.model.state_derivative`, fixed-step RK4, the vehicle and the closed loop.

The simulator spends almost all of its time in the plant: a 60 s run at 1 ms
with RK4 is 240,000 derivative evaluations, far too many for numpy with a 5x5
``np.linalg.solve`` each. This module compiles (cffi, cached by content hash)
the C sources in ``host_sim/plant/``:

``pg_model.c``    ``pg_derivative``, the corrected Kane model of :mod:`pygen.core.model`
                  in closed form, or a linear model ``ds = A s + B (F - trim + f_e)``
                  (10 states); ``pg_rk4``, ``nsub`` classical RK4 sub-steps with force
                  and f_e held.
``pg_vehicle.c``  the quadrotor between the force command and the airframe: thrust and
                  attitude set-point, attitude loop, motor lag (``pg_vehicle_rk4``
                  integrates it with the plant).
``pg_loop.c``     ``pg_run``, the sampled loop: the sensor (``pg_sample``: delay, hold,
                  noise), ``e = r - (v_meas + noise)``, the controller, its force held
                  over the period while integrating (``pg_period``; the FIL host steps
                  the same two functions frame by frame); and ``pg_sf_ctrl``,
                  full-state feedback (the LQR baseline).
``pg_adapter.c``  ``pg_f32_ctrl``, compiled per controller against the generated header:
                  rounds e to float32 and calls ``NAME_step`` through a correctly typed
                  function pointer.

The controller is called through ``pg_ctrl_fn``: ``pg_f32_ctrl``, ``pg_sf_ctrl``,
or ``pg_py_ctrl``, a cffi ``extern "Python"`` callback into any Python
controller. All run the same C loop.
"""
from __future__ import annotations

import hashlib
import re
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cffi
import numpy as np

from pygen.core.config import VehicleSpec
from pygen.core.errors import BuildError
from pygen.core.linearise import LinearPlant
from pygen.core.model import PlantParams

from host_sim.cffi_build import HOST_CFLAGS, compile_cached

__all__ = [
    "PLANT_KINDS",
    "C_SOURCES",
    "PlantModule",
    "FastPlant",
    "Sensor",
    "LoopState",
    "STATE_SIZE",
    "VEHICLE_STATE_SIZE",
    "load_plant_module",
    "nonlinear_plant",
    "linear_plant",
]

PLANT_KINDS = ("nonlinear", "linear")
#: Plant state: ``[x, y, z, phi_L, theta_L, vx, vy, vz, dphi_L, dtheta_L]``.
STATE_SIZE = 10
#: Vehicle state (quadrotor): ``[roll, pitch, roll rate, pitch rate, thrust]`` (rad, rad/s, N).
VEHICLE_STATE_SIZE = 5

#: Folder of the plant's C sources (shipped as package data of ``host_sim``).
C_SOURCES = Path(__file__).resolve().parent / "plant"
_PLANT_FILES = ("pg_plant.h", "pg_model.c", "pg_vehicle.c", "pg_loop.c")
_ADAPTER_FILES = ("pg_adapter.h", "pg_adapter.c")
_PY_CALLBACK = 'extern "Python" int pg_py_ctrl(void *ctx, const double *e, const double *y, double *u);\n'


def _read_source(fname: str) -> str:
    try:
        return (C_SOURCES / fname).read_text()
    except OSError as exc:
        raise BuildError(f"host plant source {fname} missing from {C_SOURCES} ({exc.strerror})") from None


def _cdef_of(header: str, fname: str) -> str:
    """The declarations between ``/* cdef begin */`` and ``/* cdef end */`` of ``header``."""
    match = re.search(r"/\* cdef begin \*/\n(.*?)/\* cdef end \*/", header, re.S)
    if match is None:
        raise BuildError(f"host plant header {fname}: no '/* cdef begin */ ... /* cdef end */' section")
    return match.group(1)


def _controller_alias_header(name: str) -> str:
    """``pg_controller.h``: the generated ``NAME.h`` and its names as ``pg_adapter.c`` uses them."""
    return (
        f'#include "{name}.h"\n'
        f"typedef {name}_state_t pg_state_t;\n"
        f"typedef {name}_status_t pg_status_t;\n"
        f"#define PG_NE {name.upper()}_NE\n"
        f"#define PG_NU {name.upper()}_NU\n"
    )


@dataclass
class PlantModule:
    """A loaded plant library.

    Attributes
    ----------
    ffi, lib
        The cffi ``FFI`` and the compiled library (``lib.pg_run``, ``lib.pg_rk4``, ...).
    has_f32_adapter : bool
        Whether ``lib.pg_f32_ctrl`` is there (built against a controller header).
    controller_name : str or None
        That controller's C name prefix.
    """

    ffi: Any
    lib: Any
    has_f32_adapter: bool
    controller_name: str | None


_LOADED: dict[str, PlantModule] = {}
_LOCK = threading.Lock()


def load_plant_module(header: str | None = None, name: str | None = None) -> PlantModule:
    """Build (or reuse) the plant library, optionally with the float32 adapter.

    Parameters
    ----------
    header : str, optional
        Text of the generated ``NAME.h``. When given, the module contains
        ``pg_f32_ctrl`` compiled against it, so C controllers built from that
        header can run inside the C loop.
    name : str, optional
        The controller's C name prefix (required with ``header``).

    Returns
    -------
    PlantModule

    Raises
    ------
    BuildError
        Only one of ``header`` and ``name`` given, a C source missing or a
        compile error.
    """
    if (header is None) != (name is None):
        raise BuildError("load_plant_module: give both header and name, or neither")
    files = {fname: _read_source(fname) for fname in _PLANT_FILES}
    cdef = _cdef_of(files["pg_plant.h"], "pg_plant.h") + _PY_CALLBACK
    strict = [f for f in _PLANT_FILES if f.endswith(".c")]
    prelude = '#include "pg_plant.h"\n'
    if header is not None:
        files.update({fname: _read_source(fname) for fname in _ADAPTER_FILES})
        files[f"{name}.h"] = header
        files["pg_controller.h"] = _controller_alias_header(name)
        cdef += _cdef_of(files["pg_adapter.h"], "pg_adapter.h")
        strict.append("pg_adapter.c")
        prelude += '#include "pg_adapter.h"\n'
    parts = [cdef, prelude, " ".join(HOST_CFLAGS), sys.version, cffi.__version__]
    parts += [f"{fname}\0{text}" for fname, text in sorted(files.items())]
    key = hashlib.sha256("\0".join(parts).encode()).hexdigest()[:20]
    with _LOCK:
        if key in _LOADED:
            return _LOADED[key]
        module = compile_cached(
            f"_pygen_plant_{key}", cdef, prelude, files=files, strict_sources=strict, libraries=["m"]
        )
        ffi, lib = module.ffi, module.lib

        @ffi.def_extern(name="pg_py_ctrl")
        def _callback(ctx, e, y, u):
            return ffi.from_handle(ctx)(e, y, u)

        loaded = PlantModule(ffi=ffi, lib=lib, has_f32_adapter=header is not None, controller_name=name)
        _LOADED[key] = loaded
        return loaded


@dataclass(frozen=True)
class FastPlant:
    """A plant the C library can integrate: the Kane model or a linear 10-state model.

    Use :func:`nonlinear_plant` or :func:`linear_plant` to make one.

    Attributes
    ----------
    kind : str
        One of :data:`PLANT_KINDS`.
    params : pygen.core.model.PlantParams
        Masses, cable length, gravity, damping and inertia.
    A, B, trim : numpy.ndarray or None
        Linear only: ``ds = A s + B (F - trim + f_e)`` (10 x 10, 10 x 3, 3).
    vehicle : pygen.core.config.VehicleSpec
        What turns the commanded force into the force on the airframe:
        ``ideal`` (at once; the default) or ``quadrotor`` (thrust and attitude
        set-points, attitude loop, motor lag; its sensor's delay, noise and rate
        are applied by the loop, see :func:`host_sim.simulate.sensor_for`).
    """

    kind: str
    params: PlantParams
    A: np.ndarray | None = None
    B: np.ndarray | None = None
    trim: np.ndarray | None = None
    vehicle: VehicleSpec = field(default_factory=VehicleSpec)

    @property
    def label(self) -> str:
        """``kind``, with the vehicle when it is not the ideal one (``"nonlinear, quadrotor"``)."""
        return self.kind if self.vehicle.model == "ideal" else f"{self.kind}, {self.vehicle.model}"

    @property
    def hover_thrust(self) -> float:
        """Thrust [N] that holds the vehicle at rest: the weight, or the linear model's trim."""
        if self.kind == "linear":
            return float(np.linalg.norm(self.trim))
        return float((self.params.m_c + self.params.m_L) * self.params.g)

    def struct(self, module: PlantModule) -> Any:
        """A ``pg_plant_t *`` for ``module`` describing this plant."""
        ffi = module.ffi
        s = ffi.new("pg_plant_t *")
        s.kind = PLANT_KINDS.index(self.kind)
        p = self.params
        s.m_c, s.m_L, s.L, s.g, s.d, s.xi = p.m_c, p.m_L, p.L, p.g, p.d, p.xi
        if self.kind == "linear":
            s.A = [float(v) for v in self.A.ravel()]
            s.B = [float(v) for v in self.B.ravel()]
            s.trim = [float(v) for v in self.trim]
        q = self.vehicle
        s.vehicle.kind = 0 if q.model == "ideal" else 1
        s.vehicle.order = int(q.attitude_order)
        s.vehicle.omega, s.vehicle.zeta = float(q.attitude_bandwidth), float(q.attitude_damping)
        s.vehicle.motor_tau, s.vehicle.yaw = float(q.motor_tau), 0.0
        return s

    def derivative(self, state, force, f_env=None, module: PlantModule | None = None) -> np.ndarray:
        """``ds/dt`` at ``state`` (10) for total force ``force`` (3, NED) and ``f_env`` (3, default 0)."""
        module, _, args = self._call_args(state, force, f_env, module)
        out = np.empty(10)
        module.lib.pg_derivative(*args, module.ffi.from_buffer("double[]", out))
        return out

    def rk4(self, state, force, h: float, nsub: int = 1, f_env=None, module: PlantModule | None = None) -> np.ndarray:
        """``nsub`` RK4 steps of size ``h`` from ``state`` with ``force`` and ``f_env`` held; the new state."""
        module, s, args = self._call_args(state, force, f_env, module)
        module.lib.pg_rk4(*args, float(h), int(nsub))
        return s

    def _call_args(self, state, force, f_env, module: PlantModule | None) -> tuple[PlantModule, np.ndarray, list]:
        """``(module, state copy, [plant, state, force, f_env] as C arguments)``."""
        module = module or load_plant_module()
        buf = module.ffi.from_buffer
        s = np.array(state, dtype=np.float64)
        f = np.ascontiguousarray(force, dtype=np.float64)
        fe = np.zeros(3) if f_env is None else np.ascontiguousarray(f_env, dtype=np.float64)
        return module, s, [self.struct(module), buf("double[]", s), buf("double[]", f), buf("double[]", fe)]


def nonlinear_plant(params: PlantParams, vehicle: VehicleSpec | None = None) -> FastPlant:
    """The corrected Kane model of :mod:`pygen.core.model`.

    Parameters
    ----------
    params : pygen.core.model.PlantParams
    vehicle : pygen.core.config.VehicleSpec, optional
        Default: the ideal vehicle (the force acts at once).

    Returns
    -------
    FastPlant
    """
    return FastPlant(kind="nonlinear", params=params, vehicle=vehicle or VehicleSpec())


def linear_plant(plant: LinearPlant, params: PlantParams, vehicle: VehicleSpec | None = None) -> FastPlant:
    """The 7-state hover model as a 10-state one (positions integrate velocities).

    The 7 states ``[phi, theta, vx, vy, vz, dphi, dtheta]`` sit at indices 3..9
    of the 10-state vector; the force input is ``F - trim + f_e``.

    Parameters
    ----------
    plant : pygen.core.linearise.LinearPlant
        The 7-state, 3-input hover model.
    params : pygen.core.model.PlantParams
        Kept with the plant (metrics read the trim from it).
    vehicle : pygen.core.config.VehicleSpec, optional
        Default: the ideal vehicle.

    Returns
    -------
    FastPlant

    Raises
    ------
    BuildError
        ``plant`` is not 7-state, 3-input.
    """
    if plant.A.shape != (7, 7) or plant.B.shape != (7, 3):
        raise BuildError(f"linear plant: expected a 7-state, 3-input model, got A {plant.A.shape}")
    A = np.zeros((10, 10))
    A[0:3, 5:8] = np.eye(3)
    A[3:, 3:] = plant.A
    B = np.zeros((10, 3))
    B[3:, :] = plant.B
    return FastPlant(kind="linear", params=params, A=A, B=B, trim=np.asarray(plant.trim_force, dtype=float),
                     vehicle=vehicle or VehicleSpec())


@dataclass(frozen=True)
class Sensor:
    """How the loop measures the state, in plant steps ``h = dt / substeps``.

    Attributes
    ----------
    delay_steps : int
        A sample is the true state this many plant steps old.
    hold_steps : int
        Plant steps between samples (the controller reads the latest; zero-order hold).
    noise : numpy.ndarray or None
        ``(samples, 3)`` noise added to the velocity of sample ``j`` (taken at plant
        step ``j hold_steps`` of the scenario); ``None``: none.
    """

    delay_steps: int
    hold_steps: int
    noise: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.hold_steps < 1 or self.delay_steps < 0:
            raise BuildError(f"sensor: hold_steps >= 1 and delay_steps >= 0 needed, got {self.hold_steps}, "
                             f"{self.delay_steps}")

    @property
    def line_cap(self) -> int:
        """States the delay line holds at most: ``ceil(delay_steps / hold_steps)``."""
        return -(-self.delay_steps // self.hold_steps)


class LoopState:
    """A ``pg_sim_t`` of ``module``: plant and vehicle state, held sample, delay line, step count.

    Parameters
    ----------
    module : PlantModule
    sensor : Sensor
    plant, vehicle, held : array_like
        States (10, 5, 10).
    line : array_like
        ``(count, 10)`` states taken but not yet due, oldest first (count <= ``sensor.line_cap``).
    step : int
        Plant steps since the start of the scenario.
    """

    def __init__(self, module: PlantModule, sensor: Sensor, plant, vehicle, held, line, step: int) -> None:
        ffi = module.ffi
        line = np.asarray(line, dtype=np.float64).reshape(-1, STATE_SIZE)
        if len(line) > sensor.line_cap:
            raise BuildError(f"delay line of {len(line)} states, the sensor holds at most {sensor.line_cap}")
        self.ffi = ffi
        self._line = np.zeros((max(sensor.line_cap, 1), STATE_SIZE))
        self._line[: len(line)] = line
        self._noise = None if sensor.noise is None else np.ascontiguousarray(sensor.noise, dtype=np.float64)
        self.sim = ffi.new("pg_sim_t *")
        self.sim.s = [float(v) for v in np.asarray(plant, dtype=np.float64)]
        self.sim.v = [float(v) for v in np.asarray(vehicle, dtype=np.float64)]
        self.sim.held = [float(v) for v in np.asarray(held, dtype=np.float64)]
        self.sim.line = ffi.from_buffer("double[]", self._line)
        self.sim.line_len, self.sim.line_cap = len(line), sensor.line_cap
        self.sim.delay_steps, self.sim.hold_steps = sensor.delay_steps, sensor.hold_steps
        self.sim.step = int(step)

    @property
    def sensor_noise(self) -> Any:
        """The ``sensor_noise`` pointer of ``pg_sample`` / ``pg_period`` (``NULL``: none)."""
        return self.ffi.NULL if self._noise is None else self.ffi.from_buffer("double[]", self._noise)

    def plant(self) -> np.ndarray:
        """Plant state (10, a copy)."""
        return np.array(list(self.sim.s))

    def vehicle(self) -> np.ndarray:
        """Vehicle state (5, a copy)."""
        return np.array(list(self.sim.v))

    def held(self) -> np.ndarray:
        """The held sample (10, a copy)."""
        return np.array(list(self.sim.held))

    def line(self) -> np.ndarray:
        """The delay line's states, oldest first (``(count, 10)``, a copy)."""
        return self._line[: self.sim.line_len].copy()
