"""Closed-loop simulation: a sampled controller on the nonlinear (or linear) plant.

Every controller period ``dt`` (row ``k``, time ``k dt``):

1. the true plant state is measured ``delay_periods`` periods old; the velocity
   ``v_meas`` is its velocity plus noise;
2. ``e = r - v_meas`` is computed in float64 and handed to the controller
   (float32 controllers receive it rounded to float32, as the firmware would;
   state feedback also reads the measured state);
3. the controller's total force ``u`` (trim included) is held (zero-order hold)
   while the plant is integrated over the period by ``substeps`` fixed RK4 steps,
   with the environmental force ``f_e`` of that period held too.

The loop itself runs in C (``pg_run`` of :mod:`host_sim.plant_fast`), for every
controller of :mod:`host_sim.controllers`: the generated C and state feedback
are called from it in C, the Python references are called back once per period.

A run can be split: pass ``stop`` to stop early and ``initial=result.final``
(with the same controller object, whose state carries over) to continue.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from host_sim.controllers import CController, Controller, StateFeedbackController
from host_sim.plant_fast import (
    STATE_SIZE, VEHICLE_STATE_SIZE, FastPlant, LoopState, PlantModule, Sensor, load_plant_module,
)
from host_sim.scenarios import Scenario, ScenarioSignals, scenario_signals, sensor_noise
from pygen.core.errors import PygenError

__all__ = [
    "SimState",
    "SimResult",
    "SimulationError",
    "default_substeps",
    "initial_state",
    "sensor_for",
    "simulate",
]


class SimulationError(PygenError, RuntimeError):
    """The closed loop could not be run as asked (mismatched dt, diverged plant, ...)."""


@dataclass(frozen=True)
class SimState:
    """Where a run stopped.

    Attributes
    ----------
    k : int
        Next period index.
    plant : numpy.ndarray
        Plant state (10).
    delay_line : numpy.ndarray
        ``(count, 10)`` true plant states taken by the sensor but not yet due, oldest
        first (for the ideal vehicle: the last ``delay_periods`` period states).
    vehicle : numpy.ndarray
        Vehicle state (5; quadrotor: roll, pitch, their rates, thrust).
    held : numpy.ndarray
        The sensor's latest sample (10).
    """

    k: int
    plant: np.ndarray
    delay_line: np.ndarray
    vehicle: np.ndarray = field(default_factory=lambda: np.zeros(VEHICLE_STATE_SIZE))
    held: np.ndarray = field(default_factory=lambda: np.zeros(STATE_SIZE))


@dataclass(frozen=True)
class SimResult:
    """One run, one row per controller period (time ``k dt``, before the step).

    Attributes
    ----------
    scenario : Scenario
        What drove the run.
    controller, plant : str
        The controller's ``kind`` and the plant's ``kind``.
    dt : float
        Controller period [s].
    substeps : int
        RK4 steps per period.
    time : numpy.ndarray
        ``k dt`` per row [s].
    reference : numpy.ndarray
        Velocity reference (n, 3) [m/s].
    state : numpy.ndarray
        Plant state ``[x, y, z, phi_L, theta_L, vx, vy, vz, dphi, dtheta]`` (n, 10)
        (m, rad, m/s, rad/s).
    force : numpy.ndarray
        The controller's total force held over the period (n, 3) [N].
    e : numpy.ndarray
        The controller inputs exactly as fed (float32 for float32 controllers, so
        they can be replayed) (n, 3).
    f_env : numpy.ndarray
        Environmental force (n, 3) [N].
    final : SimState
        Where the run stopped (to continue it).
    vehicle_state : numpy.ndarray or None
        Vehicle state (n, 5) per row (zeros for the ideal vehicle).
    status : numpy.ndarray or None
        The controller's status per period (0 = normal).
    status_names : dict of int to str
        Names of the codes that occurred.
    seconds : float
        Wall time of the loop [s] (not compared).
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
    vehicle_state: np.ndarray | None = None

    @property
    def velocity(self) -> np.ndarray:
        """Velocity ``[vx, vy, vz]`` (n, 3) in m/s."""
        return self.state[:, 5:8]

    @property
    def angles(self) -> np.ndarray:
        """Load angles ``[phi_L, theta_L]`` (n, 2) in rad."""
        return self.state[:, 3:5]

    @property
    def angles_deg(self) -> np.ndarray:
        """Load angles ``[phi_L, theta_L]`` (n, 2) in degrees."""
        return np.degrees(self.state[:, 3:5])


def default_substeps(dt: float, max_step: float = 1e-3) -> int:
    """RK4 sub-steps per controller period ``dt`` so that the plant step is at most ``max_step`` s."""
    return max(1, math.ceil(dt / max_step - 1e-9))


def sensor_for(plant: FastPlant, scenario: Scenario | None, signals: ScenarioSignals, substeps: int) -> Sensor:
    """The loop's sensor for ``plant`` flying ``scenario`` with ``substeps`` plant steps per period.

    The ideal vehicle's sensor samples every period, ``signals.delay_periods`` old,
    exactly as the paper's loop. A quadrotor's adds the vehicle's delay (rounded
    to the plant step ``h = dt / substeps``), samples at ``measurement_rate`` Hz
    (the period rounded to a whole number of plant steps; 0: every controller
    period) and adds white noise of ``noise`` m/s per sample
    (:func:`host_sim.scenarios.sensor_noise`, seeded by the scenario).

    Parameters
    ----------
    plant : host_sim.plant_fast.FastPlant
    scenario : Scenario or None
        Its seed draws the sensor noise (may be ``None`` when there is none).
    signals : ScenarioSignals
        ``scenario`` sampled at the controller period.
    substeps : int

    Returns
    -------
    host_sim.plant_fast.Sensor
    """
    delay = signals.delay_periods * substeps
    q = plant.vehicle
    if q.model == "ideal":
        return Sensor(delay_steps=delay, hold_steps=substeps)
    h = signals.dt / substeps
    hold = substeps if q.measurement_rate == 0 else max(1, round(1.0 / (q.measurement_rate * h)))
    delay += round(q.delay / h)
    samples = (signals.n * substeps) // hold + 1
    noise = sensor_noise(scenario, samples, q.noise) if q.noise > 0 else None
    return Sensor(delay_steps=delay, hold_steps=hold, noise=noise)


def initial_state(signals: ScenarioSignals, plant: FastPlant | None = None, sensor: Sensor | None = None) -> SimState:
    """At rest at hover, the sensor's delay line full of that rest state.

    Parameters
    ----------
    signals : ScenarioSignals
    plant : host_sim.plant_fast.FastPlant, optional
        Gives the vehicle's hover thrust (default: the ideal vehicle, no state).
    sensor : host_sim.plant_fast.Sensor, optional
        Gives the delay line's length (default: ``signals.delay_periods``).

    Returns
    -------
    SimState
    """
    count = signals.delay_periods if sensor is None else sensor.line_cap
    vehicle = np.zeros(VEHICLE_STATE_SIZE)
    if plant is not None and plant.vehicle.model != "ideal":
        vehicle[4] = plant.hover_thrust
    return SimState(k=0, plant=np.zeros(STATE_SIZE), delay_line=np.zeros((count, STATE_SIZE)), vehicle=vehicle)


class _PyRunner:
    """Callable behind the ``pg_py_ctrl`` handle: one Python controller step."""

    def __init__(self, controller: Controller | StateFeedbackController, ffi: Any) -> None:
        self.controller = controller
        self.ffi = ffi
        self.dtype = controller.input_dtype
        self.error: BaseException | None = None

    def __call__(self, e_ptr: Any, y_ptr: Any, u_ptr: Any) -> int:
        try:
            e = np.frombuffer(self.ffi.buffer(e_ptr, 24), dtype=np.float64).astype(self.dtype)
            if isinstance(self.controller, StateFeedbackController):
                y = np.frombuffer(self.ffi.buffer(y_ptr, 8 * STATE_SIZE), dtype=np.float64)
                u, status = self.controller.step_measured(e, y)
            else:
                u = self.controller.step(e)
                status = getattr(self.controller, "last_status", 0)
            u_ptr[0], u_ptr[1], u_ptr[2] = float(u[0]), float(u[1]), float(u[2])
            return int(status)
        except BaseException as exc:  # re-raised after the C loop returns
            self.error = exc
            return -2


@dataclass
class _CtrlCall:
    """The ``pg_ctrl_fn`` and context ``pg_run`` calls, and the module they live in."""

    module: PlantModule
    fn: Any
    ctx: Any
    runner: _PyRunner | None = None


def _controller_call(controller: Any, python_loop: bool) -> _CtrlCall:
    """How the C loop calls ``controller``: in C where it can, else back into Python."""
    if isinstance(controller, CController) and not python_loop:
        module = load_plant_module(controller.header, controller.name)
        ctx = module.ffi.new("pg_f32_ctx_t *")
        ctx.step, ctx.state = controller.addresses()
        return _CtrlCall(module, module.ffi.addressof(module.lib, "pg_f32_ctrl"), ctx)
    module = load_plant_module()
    if isinstance(controller, StateFeedbackController) and not python_loop:
        return _CtrlCall(module, module.ffi.addressof(module.lib, "pg_sf_ctrl"), controller.context(module.ffi))
    runner = _PyRunner(controller, module.ffi)
    return _CtrlCall(module, module.ffi.addressof(module.lib, "pg_py_ctrl"), module.ffi.new_handle(runner), runner)


def _periods(controller: Any, plant: FastPlant, scenario: Scenario, dt: float | None, substeps: int | None,
             initial: SimState | None, stop: int | None,
             signals: ScenarioSignals | None) -> tuple[float, ScenarioSignals, int, Sensor, SimState, int]:
    """Check the arguments of :func:`simulate`; ``(dt, signals, substeps, sensor, start, stop period)``."""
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
    sensor = sensor_for(plant, scenario, signals, nsub)
    start = initial_state(signals, plant, sensor) if initial is None else initial
    k1 = signals.n if stop is None else min(int(stop), signals.n)
    if not 0 <= start.k <= k1:
        raise SimulationError(f"cannot run periods {start.k}..{k1} of {signals.n}")
    if len(start.delay_line) > sensor.line_cap:
        raise SimulationError(f"initial delay line holds {len(start.delay_line)} states, this run's sensor "
                              f"{sensor.line_cap}; continue a run with the plant and scenario it started with")
    return dt, signals, nsub, sensor, start, k1


def simulate(
    controller: Controller | StateFeedbackController,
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
    controller : Controller or StateFeedbackController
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
    signals : ScenarioSignals, optional
        ``scenario`` already sampled at ``dt``.
    python_loop : bool
        Call even a :class:`CController` or state feedback back through Python
        (for testing the loop; results are identical).

    Returns
    -------
    SimResult

    Raises
    ------
    SimulationError
        Mismatched ``dt``, bad ``substeps`` or periods, or a plant state that
        stops being finite.
    """
    dt, signals, nsub, sensor, start, k1 = _periods(controller, plant, scenario, dt, substeps, initial, stop, signals)
    k0, n = start.k, k1 - start.k
    call = _controller_call(controller, python_loop)
    ffi, lib = call.module.ffi, call.module.lib
    state = LoopState(call.module, sensor, start.plant, start.vehicle, start.held, start.delay_line, k0 * nsub)
    r = np.ascontiguousarray(signals.reference[k0:k1])
    fe = np.ascontiguousarray(signals.f_env[k0:k1])
    noise = np.ascontiguousarray(signals.noise[k0:k1])
    xs, es, us = np.empty((n, STATE_SIZE)), np.empty((n, 3)), np.empty((n, 3))
    vs = np.empty((n, VEHICLE_STATE_SIZE))
    st = np.zeros(n, dtype=np.intc)
    buf = ffi.from_buffer
    io = ffi.new("pg_io_t *")
    io.r, io.f_env, io.noise = buf("double[]", r), buf("double[]", fe), buf("double[]", noise)
    io.sensor_noise = state.sensor_noise
    io.xs, io.es, io.us, io.vs = buf("double[]", xs), buf("double[]", es), buf("double[]", us), buf("double[]", vs)
    io.st = buf("int[]", st)
    status = ffi.new("int *")
    t0 = _time.perf_counter()
    done = lib.pg_run(plant.struct(call.module), call.fn, call.ctx, state.sim, io, n, nsub, dt, status)
    seconds = _time.perf_counter() - t0
    if call.runner is not None and call.runner.error is not None:
        raise call.runner.error
    if status[0] != 0:
        what = "plant state is no longer finite" if status[0] == -1 else f"controller returned {status[0]}"
        raise SimulationError(f"closed loop stopped at t = {(k0 + done) * dt:.6g} s: {what}")
    namer = getattr(controller, "status_name", None)
    names = {int(c): namer(c) if namer is not None else ("OK" if c == 0 else str(c)) for c in np.unique(st).tolist()}
    final = SimState(k=k1, plant=state.plant(), delay_line=state.line(), vehicle=state.vehicle(), held=state.held())
    return SimResult(
        scenario=scenario, controller=controller.kind, plant=plant.label, dt=dt, substeps=nsub,
        time=signals.time[k0:k1].copy(), reference=r, state=xs, force=us,
        e=es.astype(controller.input_dtype), f_env=fe, final=final,
        status=st.astype(np.int32), status_names=names, seconds=seconds, vehicle_state=vs,
    )
