"""The closed loop through MuJoCo: generated C -> set-point -> attitude controller -> rotors -> rigid bodies.

Every controller period ``dt`` (row ``k``, time ``k dt``), as in
:func:`host_sim.simulate.simulate`:

1. the vehicle's velocity is measured as ``[vehicle]`` says: ``delay`` late
   (whole MuJoCo steps) plus the scenario's ``delay_periods``, sampled at
   ``measurement_rate`` (0: every period) with white noise ``noise`` (the same
   draws as pygen's own loop, :func:`host_sim.scenarios.sensor_noise`), plus the
   scenario's noise;
2. the controller (``NAME_step`` or ``NAME_track`` of the generated C) turns
   ``e = r - v_meas`` into the force ``u``, and ``NAME_force_to_setpoint`` into
   the collective thrust and the roll and pitch set-points (yaw 0);
3. MuJoCo steps ``dt / timestep`` times; before each step the attitude
   controller, the mixer and the external forces (wind ``f_env`` on the vehicle,
   the cable damping pair) run in C (``pg_mujoco.c``, between ``mj_step1`` and
   ``mj_step2``), so MuJoCo integrates the rotors' lag, the rigid vehicle, the
   ball joint and the load.

The result is a :class:`host_sim.simulate.SimResult` with pygen's state
(vehicle position and velocity in NED, the paper's load angles ``phi_L``,
``theta_L`` of the hook-to-load vector and their rates), so every metric and
divergence rule of pygen applies unchanged.
"""
from __future__ import annotations

import hashlib
import math
import sys
import threading
import time as _time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cffi
import numpy as np

from host_sim.cffi_build import HOST_CFLAGS, build_host_module, compile_cached
from host_sim.mujoco_sim.model import TIMESTEP, attitude_gains, mjcf, rotors
from host_sim.plant_fast import STATE_SIZE
from host_sim.scenarios import Scenario, ScenarioSignals, scenario_signals, sensor_noise
from host_sim.simulate import SimResult, SimState, SimulationError
from pygen.core.config import LimitsSpec, VehicleSpec
from pygen.core.errors import BuildError
from pygen.core.model import PlantParams

__all__ = ["ENGINE", "CSetpoint", "MujocoVehicle", "fly", "tilt_step"]

#: The plant label of a MuJoCo flight (``SimResult.plant``).
ENGINE = "mujoco"
_SOURCES = Path(__file__).resolve().parent
_REC = 20
_LOCK = threading.Lock()
_LOADED: dict[str, Any] = {}


def _mujoco() -> Any:
    """The ``mujoco`` package, imported on first use (half a second: ``pygen sim`` without it does not pay)."""
    try:
        import mujoco
    except ImportError as exc:
        raise BuildError(f"MuJoCo is not installed ({exc}); pip install 'pygen-hinf[mujoco]' or run scripts/setup") \
            from None
    return mujoco


def _module() -> Any:
    """The compiled ``pg_mujoco.c`` (cached by content)."""
    files = {}
    for fname in ("pg_mujoco.h", "pg_mujoco.c"):
        try:
            files[fname] = (_SOURCES / fname).read_text()
        except OSError as exc:
            raise BuildError(f"MuJoCo host source {fname} missing from {_SOURCES} ({exc.strerror})") from None
    header = files["pg_mujoco.h"]
    cdef = header.split("/* cdef begin */\n", 1)[1].split("/* cdef end */", 1)[0]
    parts = [cdef, " ".join(HOST_CFLAGS), sys.version, cffi.__version__, *sorted(files.values())]
    key = hashlib.sha256("\0".join(parts).encode()).hexdigest()[:20]
    with _LOCK:
        if key not in _LOADED:
            _LOADED[key] = compile_cached(f"_pygen_mujoco_{key}", cdef, '#include "pg_mujoco.h"\n', files=files,
                                          strict_sources=["pg_mujoco.c"], libraries=["m"])
        return _LOADED[key]


@dataclass
class CSetpoint:
    """``NAME_force_to_setpoint`` of the generated C: force (NED) -> ``(thrust, roll, pitch)``, yaw 0."""

    host: Any

    @classmethod
    def from_code(cls, code: Any) -> "CSetpoint":
        """The host build of a :class:`pygen.codegen.render.GeneratedCode` (it must have the set-point)."""
        m = code.manifest
        if m.symbols.force_to_setpoint is None:
            raise SimulationError(f"{m.name}: the generated C has no {m.name}_force_to_setpoint "
                                  "(float32 builds of a 3-output controller have it); MuJoCo cannot fly it")
        return cls(build_host_module(code.files, m.name, m.dims.nx, m.dims.ne, m.dims.nu))

    def __post_init__(self) -> None:
        ffi = self.host.ffi
        self._fn = getattr(self.host.lib, f"{self.host.name}_force_to_setpoint")
        self._f = ffi.new("float[3]")
        self._out = ffi.new("float[3]")
        self._t, self._r, self._p = self._out, self._out + 1, self._out + 2

    def __call__(self, u: Any) -> tuple[float, float, float]:
        f = self._f
        f[0], f[1], f[2] = float(u[0]), float(u[1]), float(u[2])
        self._fn(f, 0.0, self._t, self._r, self._p)
        return self._out[0], self._out[1], self._out[2]


@dataclass(frozen=True)
class MujocoVehicle:
    """What MuJoCo flies: the plant, the ``[vehicle]`` and the ``[limits]`` (thrust), and MuJoCo's step [s]."""

    params: PlantParams
    vehicle: VehicleSpec
    limits: LimitsSpec
    timestep: float = TIMESTEP

    def mjcf(self) -> str:
        """The model's MJCF text (:func:`host_sim.mujoco_sim.model.mjcf`)."""
        return mjcf(self.params, self.vehicle, self.limits, self.timestep)


def _context(lib_ffi: Any, veh: MujocoVehicle, model: Any, data: Any, nsub: int, n: int,
             keep: list[Any]) -> tuple[Any, np.ndarray, np.ndarray]:
    """The C context on ``data``'s buffers, the per-step velocity log and the per-period records."""
    ffi = lib_ffi
    mujoco = _mujoco()
    p, v = veh.params, veh.vehicle
    g, r = attitude_gains(v, veh.timestep), rotors(p, v, veh.limits)
    c = ffi.new("pg_mj_t *")
    log = np.zeros((n * nsub + 1, 3))
    rec = np.zeros((n, _REC))
    for arr in (data.sensordata, data.act, data.ctrl, data.xfrc_applied, log, rec):
        keep.append(arr)
    c.sensordata = ffi.cast("double *", ffi.from_buffer(data.sensordata))
    c.ctrl = ffi.cast("double *", ffi.from_buffer(data.ctrl))
    c.xfrc = ffi.cast("double *", ffi.from_buffer(data.xfrc_applied))
    c.act = ffi.cast("double *", ffi.from_buffer(data.act)) if model.na else ffi.NULL
    c.na = int(model.na)
    c.vehicle_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "vehicle")
    c.load_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "load")
    c.k_att, c.kp, c.ki, c.kd = list(g.k_att), list(g.kp), list(g.ki), list(g.kd)
    c.inertia = [float(j) for j in v.inertia]
    c.int_limit = [0.3 * t / j for t, j in zip(r.torque_max, v.inertia)]
    c.max_rate = g.max_rate
    c.mixer_inv = [float(x) for x in r.mixer_inv.ravel()]
    c.rotor_max = r.thrust_max
    c.h = veh.timestep
    c.c_load = p.d / (p.L * p.L) if v.cable_damping == "load" else 0.0
    c.nsub = nsub
    c.vel_log = ffi.cast("double *", ffi.from_buffer(log))
    c.log_cap = len(log)
    c.rec = ffi.cast("double *", ffi.from_buffer(rec))
    c.rec_cap = n
    c.thrust = (p.m_c + p.m_L) * p.g
    return c, log, rec


def _state(rec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """pygen's plant state (n, 10) and vehicle state (n, 5) from the per-period records (NED / FRD)."""
    n = len(rec)
    d, dd = rec[:, 13:16], rec[:, 16:19]
    length = np.linalg.norm(d, axis=1)
    theta = np.arcsin(np.clip(d[:, 0] / length, -1.0, 1.0))
    phi = np.arctan2(-d[:, 1], d[:, 2])
    with np.errstate(divide="ignore", invalid="ignore"):
        dtheta = dd[:, 0] / (length * np.cos(theta))
        dphi = (-dd[:, 1] * d[:, 2] + d[:, 1] * dd[:, 2]) / (d[:, 1] ** 2 + d[:, 2] ** 2)
    state = np.empty((n, STATE_SIZE))
    state[:, 0:3], state[:, 3], state[:, 4] = rec[:, 0:3], phi, theta
    state[:, 5:8], state[:, 8], state[:, 9] = rec[:, 3:6], dphi, dtheta
    w, x, y, z = rec[:, 6], rec[:, 7], rec[:, 8], rec[:, 9]
    vehicle = np.empty((n, 5))
    vehicle[:, 0] = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    vehicle[:, 1] = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    vehicle[:, 2:4], vehicle[:, 4] = rec[:, 10:12], rec[:, 19]
    return state, vehicle


def fly(controller: Any, setpoint: Any, vehicle: MujocoVehicle, scenario: Scenario,
        signals: ScenarioSignals | None = None) -> SimResult:
    """Fly ``scenario`` in MuJoCo with ``controller`` (its state used as is; reset it first).

    Parameters
    ----------
    controller : host_sim.simulate.Controller
        ``step(e) -> u`` at its ``dt`` (a :class:`~host_sim.controllers.CController`, or a
        :class:`~host_sim.track.TrackAdapter` of ``NAME_track``).
    setpoint : callable
        ``u -> (thrust, roll, pitch)``, e.g. :class:`CSetpoint`.
    vehicle : MujocoVehicle
    scenario : Scenario
    signals : ScenarioSignals, optional
        ``scenario`` sampled at the controller's ``dt``.

    Returns
    -------
    SimResult
        ``plant`` is ``"mujoco"``, ``substeps`` the MuJoCo steps per period.

    Raises
    ------
    SimulationError
        A period that is not a whole number of MuJoCo steps, or a state that MuJoCo
        could not integrate (not finite, or MuJoCo's bad-acceleration warning).
    """
    dt, h = float(controller.dt), vehicle.timestep
    nsub = round(dt / h)
    if nsub < 1 or abs(nsub * h - dt) > 1e-9 * dt:
        raise SimulationError(f"the controller period {dt:g} s is not a whole number of MuJoCo steps of {h:g} s")
    signals = scenario_signals(scenario, dt) if signals is None else signals
    n = signals.n
    mujoco = _mujoco()
    model = mujoco.MjModel.from_xml_string(vehicle.mjcf())
    data = mujoco.MjData(model)
    p, v = vehicle.params, vehicle.vehicle
    data.act[:] = (p.m_c + p.m_L) * p.g / 4.0
    data.ctrl[:] = data.act if model.na else (p.m_c + p.m_L) * p.g / 4.0
    lib_mod = _module()
    ffi, lib = lib_mod.ffi, lib_mod.lib
    keep: list[Any] = []
    c, log, rec = _context(ffi, vehicle, model, data, nsub, n, keep)
    delay = signals.delay_periods * nsub + round(v.delay / h)
    hold = nsub if v.measurement_rate == 0 else max(1, round(1.0 / (v.measurement_rate * h)))
    noise = sensor_noise(scenario, (n * nsub) // hold + 1, v.noise) if v.noise > 0 else None
    ref, fe, scen_noise = signals.reference, signals.f_env, signals.noise
    es, us = np.empty((n, 3)), np.empty((n, 3))
    st = np.zeros(n, dtype=np.int32)
    step1, step2, sense, act, sub = mujoco.mj_step1, mujoco.mj_step2, lib.pg_mj_sense, lib.pg_mj_act, lib.pg_mj_substep
    bad_qacc = mujoco.mjtWarning.mjWARN_BADQACC
    done = n
    t0 = _time.perf_counter()
    for k in range(n):
        step1(model, data)
        sense(c)
        if c.bad or data.warning[bad_qacc].number:
            done = k
            break
        m = k * nsub
        ms = (m // hold) * hold
        meas = log[ms - delay] if ms >= delay else np.zeros(3)
        if noise is not None:
            meas = meas + noise[ms // hold]
        e = ref[k] - (meas + scen_noise[k])
        u = controller.step(e)
        es[k], us[k] = e, u
        st[k] = getattr(controller, "last_status", 0)
        c.thrust, c.roll, c.pitch = setpoint(u)
        c.f_env[0], c.f_env[1], c.f_env[2] = fe[k, 0], fe[k, 1], fe[k, 2]
        act(c)
        step2(model, data)
        for _ in range(nsub - 1):
            step1(model, data)
            sub(c)
            step2(model, data)
    seconds = _time.perf_counter() - t0
    if done < n or c.bad or data.warning[bad_qacc].number:
        what = "the state is no longer finite" if c.bad else "MuJoCo's accelerations blew up (mjWARN_BADQACC)"
        raise SimulationError(f"MuJoCo flight stopped near t = {done * dt:.6g} s: {what}")
    state, vstate = _state(rec)
    namer = getattr(controller, "status_name", None)
    names = {int(s): namer(s) if namer is not None else ("OK" if s == 0 else str(s)) for s in np.unique(st).tolist()}
    final = SimState(k=n, plant=state[-1].copy(), delay_line=np.zeros((0, STATE_SIZE)), vehicle=vstate[-1].copy(),
                     held=np.zeros(STATE_SIZE))
    return SimResult(scenario=scenario, controller=controller.kind, plant=ENGINE, dt=dt, substeps=nsub,
                     time=signals.time.copy(), reference=ref.copy(), state=state, force=us,
                     e=es.astype(controller.input_dtype), f_env=fe.copy(), final=final, status=st,
                     status_names=names, seconds=seconds, vehicle_state=vstate)


def tilt_step(vehicle: MujocoVehicle, pitch: float, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """The vehicle's pitch after a step of its pitch set-point to ``pitch`` [rad] at hover thrust.

    The attitude controller, mixer and rotors of :func:`fly` on the MuJoCo model (no wind),
    every MuJoCo step recorded: the identification the ``[vehicle]`` model is checked by.

    Returns
    -------
    time, pitch : numpy.ndarray
        ``k timestep`` [s] and the pitch at that time [rad] (ZYX Euler angle, NED / FRD).
    """
    n = max(1, round(duration / vehicle.timestep))
    mujoco = _mujoco()
    model = mujoco.MjModel.from_xml_string(vehicle.mjcf())
    data = mujoco.MjData(model)
    p = vehicle.params
    data.act[:] = (p.m_c + p.m_L) * p.g / 4.0
    lib_mod = _module()
    keep: list[Any] = []
    c, _, rec = _context(lib_mod.ffi, vehicle, model, data, 1, n, keep)
    c.thrust, c.roll, c.pitch = (p.m_c + p.m_L) * p.g, 0.0, float(pitch)
    for _ in range(n):
        mujoco.mj_step1(model, data)
        lib_mod.lib.pg_mj_substep(c)
        mujoco.mj_step2(model, data)
    if c.bad:
        raise SimulationError("MuJoCo tilt step: the state is no longer finite")
    return np.arange(n) * vehicle.timestep, _state(rec)[1][:, 1]
