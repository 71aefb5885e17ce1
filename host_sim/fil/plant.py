"""The host side of the loop: the nonlinear plant follows the firmware's tick count.

Tick ``T`` served by the firmware is scenario row ``T - T0`` (``T0`` the first tick it
served). After the force frame of tick ``T`` the host holds that force over the period,
integrates the plant to the next row, and sends the measurement of that row (delay line
and noise as in :func:`host_sim.simulate.simulate`) with the row number as sequence number.
If the next frame is for a later tick, the periods in between are integrated with the
force still held: a late or skipped tick is seen by the plant as such.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from host_sim.plant_fast import FastPlant, LoopState, load_plant_module
from host_sim.scenarios import Scenario, ScenarioSignals
from host_sim.simulate import SimulationError, default_substeps, initial_state, sensor_for
from host_sim.fil.protocol import BAD_FRAMES, FLAG_HELD, ForceFrame, FrameParser, HostLink

__all__ = ["LinkFault", "HostLoop", "LoopRecord"]

#: What the host does to the velocity frame of a row (tests of the link): "drop" (not sent) or
#: one of :data:`host_sim.fil.protocol.BAD_FRAMES` (sent in its place).
LinkFault = str


@dataclass
class LoopRecord:
    """One row per force frame the firmware sent (numpy arrays after :meth:`HostLoop.record`)."""

    tick: np.ndarray
    tick_now: np.ndarray
    row: np.ndarray
    in_seq: np.ndarray
    force: np.ndarray  # float32 (n, 3)
    status: np.ndarray
    flags: np.ndarray
    tick_age: np.ndarray
    overruns: np.ndarray
    bad_frames: np.ndarray
    missing_frames: np.ndarray
    v: np.ndarray  # float32 (n, 3): the setpoint the firmware used
    r: np.ndarray
    state: np.ndarray  # (n, 10) plant state at the row of the step
    reported: np.ndarray  # (n,) str: the status-round item the board sent with the step
    target: np.ndarray  # (n, 5) SET_ATTITUDE_TARGET q (w, x, y, z) and thrust
    wire_bytes: np.ndarray  # (n,) bytes the board sent for the step (its frames since the last step's)
    clock_fault: int = 0
    host_bad_frames: int = 0
    faults: dict = field(default_factory=dict)

    @property
    def e(self) -> np.ndarray:
        """The controller input the firmware formed: ``r - v`` in float32."""
        return (self.r - self.v).astype(np.float32)

    @property
    def late_ticks(self) -> int:
        """Ticks the plant saw late or skipped: rows jumped over, plus ticks that had
        arrived before the previous step had written its force."""
        gaps = int(np.sum(np.maximum(np.diff(self.tick.astype(np.int64)) - 1, 0)))
        late = int(np.sum(self.tick_now[:-1].astype(np.int64) >= self.tick[1:].astype(np.int64)))
        return gaps + late


class HostLoop:
    """Plant, scenario and bookkeeping of one run.

    The emulator runner calls :meth:`first_setpoint` after the boot frame and
    :meth:`on_force` for every force frame, and sends what they return.

    Parameters
    ----------
    plant : FastPlant
        Usually :func:`host_sim.plant_fast.nonlinear_plant`.
    signals : ScenarioSignals
        The scenario sampled at the controller period.
    steps : int
        Force frames to take (1 .. ``signals.n``).
    faults : dict of int to str, optional
        Row -> ``"drop"`` or a :data:`~host_sim.fil.protocol.BAD_FRAMES` class for that row's
        velocity frame (not row 0).
    substeps : int, optional
        RK4 steps per period (default :func:`host_sim.simulate.default_substeps`).
    scenario : Scenario, optional
        The scenario ``signals`` were sampled from; its seed draws a quadrotor
        sensor's noise (needed only then).
    """

    def __init__(self, plant: FastPlant, signals: ScenarioSignals, steps: int,
                 faults: dict[int, LinkFault] | None = None, substeps: int | None = None,
                 scenario: Scenario | None = None, link: HostLink | None = None) -> None:
        if not 1 <= steps <= signals.n:
            raise SimulationError(f"steps must be 1..{signals.n} for this scenario, got {steps}")
        self.signals = signals
        self.steps = steps
        self.faults = dict(faults or {})
        if 0 in self.faults:
            raise SimulationError("the first setpoint cannot be faulted (the board has no earlier one)")
        for kind in self.faults.values():
            if kind != "drop" and kind not in BAD_FRAMES:
                raise SimulationError(f"unknown link fault {kind!r}; one of drop, {', '.join(BAD_FRAMES)}")
        self.link = link or HostLink()
        self.period_us = max(1, round(signals.dt * 1e6))
        self.rows_by_ms: dict[int, int] = {}
        self.sent_ref: dict[int, np.ndarray] = {}  # row -> the reference sent with it (on changes)
        self._last_r: np.ndarray | None = None
        self.module = load_plant_module()
        self._plant = plant.struct(self.module)
        self.nsub = default_substeps(signals.dt) if substeps is None else int(substeps)
        # the C loop's own state and sensor, stepped here one frame at a time
        if scenario is None and plant.vehicle.model != "ideal" and plant.vehicle.noise > 0:
            raise SimulationError("a noisy vehicle sensor needs the scenario (its seed draws the noise)")
        sensor = sensor_for(plant, scenario, signals, self.nsub)
        start = initial_state(signals, plant, sensor)
        self._loop = LoopState(self.module, sensor, start.plant, start.vehicle, start.held, start.delay_line, 0)
        self.row = 0
        self.meas = self._measure()
        self.force = None
        self.t0 = None
        self.sent: dict[int, np.ndarray] = {}  # row -> the velocity sent with it
        self.frames: list[ForceFrame] = []
        self.rows: list[int] = []
        self.states: list[np.ndarray] = []
        self.clock_fault = 0
        self.done = False

    # -- plant -----------------------------------------------------------------------
    @property
    def s(self) -> np.ndarray:
        """The plant state now (10, a copy)."""
        return self._loop.plant()

    def _measure(self) -> np.ndarray:
        """The measured velocity of this row: the C loop's sensor (``pg_sample``) plus the row's noise."""
        self.module.lib.pg_sample(self._loop.sim, self._loop.sensor_noise)
        return self._loop.held()[5:8] + self.signals.noise[self.row]

    def _advance(self) -> None:
        """The C loop's ``pg_period``: the held force over one period, then the next measurement."""
        buf = self.module.ffi.from_buffer
        f = np.ascontiguousarray(self.force, dtype=np.float64)
        fe = np.ascontiguousarray(self.signals.f_env[self.row])
        code = self.module.lib.pg_period(self._plant, self._loop.sim, buf("double[]", f), buf("double[]", fe),
                                         self._loop.sensor_noise, self.signals.dt, self.nsub)
        if code != 0:
            raise SimulationError(f"plant state is no longer finite at row {self.row}")
        self.row += 1
        if self.row < self.signals.n:
            self.meas = self._measure()

    # -- link ------------------------------------------------------------------------
    def parser(self) -> FrameParser:
        """A parser of the board's frames that names the rows of this loop's velocity stamps."""
        return FrameParser(self.period_us, self.rows_by_ms)

    def _setpoint(self) -> bytes | None:
        """MAVLink frames for the current row (a new reference, then the velocity), after any
        fault; ``None`` if nothing is sent."""
        row = self.row
        v = self.meas.astype(np.float32)
        r = self.signals.reference[row].astype(np.float32)
        time_ms = round(row * self.period_us / 1000)
        self.rows_by_ms[time_ms & 0xFFFFFFFF] = row
        self.sent[row] = v
        out = b""
        if self._last_r is None or not np.array_equal(r, self._last_r):
            out += self.link.reference(time_ms, r)
            self.sent_ref[row] = r
            self._last_r = r
        fault = self.faults.get(row)
        if fault is None:
            out += self.link.velocity(time_ms, v)
        elif fault != "drop":
            out += self.link.bad_velocity(fault, time_ms, v)
        return out or None

    def first_setpoint(self, clock_fault: int = 0) -> bytes | None:
        """The frames of row 0 (after the board's first HEARTBEAT)."""
        self.clock_fault = clock_fault
        return self._setpoint()

    def on_force(self, frame: ForceFrame) -> bytes | None:
        """Apply the force of ``frame``; return the next setpoint (``None``: dropped).
        Sets :attr:`done` after ``steps`` frames."""
        if self.t0 is None:
            self.t0 = frame.tick
        if frame.reported == "st" and not any(f.reported == "st" for f in self.frames):
            self.clock_fault = frame.clock_fault
        row = frame.tick - self.t0
        if row < self.row:
            raise SimulationError(f"firmware served tick {frame.tick} after row {self.row} (ticks went backwards)")
        while self.row < row and self.row < self.signals.n - 1:
            self._advance()  # skipped ticks: the previous force is still held
        self.frames.append(frame)
        self.rows.append(self.row)
        self.states.append(self.s.copy())
        self.force = frame.force.astype(np.float64)
        if len(self.frames) >= self.steps or self.row >= self.signals.n - 1:
            self.done = True
            return None
        self._advance()
        return self._setpoint()

    def record(self, host_bad_frames: int = 0) -> LoopRecord:
        """The run so far, one row per force frame; ``host_bad_frames`` as the runner counted them.

        Raises
        ------
        SimulationError
            No force frame came, or one names a setpoint the host never sent.
        """
        fr = self.frames
        if not fr:
            raise SimulationError("the firmware sent no force frame")
        used = []
        ref = np.zeros(3, dtype=np.float32)  # the board's reference before it took one
        for f in fr:
            if f.in_seq not in self.sent:
                raise SimulationError(f"firmware used velocity sample {f.in_seq}, which the host never sent")
            if f.ref_seq >= 0:  # the board names the reference it took, by its stamp
                if f.ref_seq not in self.sent_ref:
                    raise SimulationError(f"firmware took reference {f.ref_seq}, which the host never sent")
                ref = self.sent_ref[f.ref_seq]
            used.append((self.sent[f.in_seq], ref))
        col = lambda attr, dt=np.int64: np.array([getattr(f, attr) for f in fr], dtype=dt)  # noqa: E731
        in_seq = col("in_seq")
        # held: the sample was the previous step's (the board's own flag comes with its "st" item)
        held = np.concatenate([[False], in_seq[1:] == in_seq[:-1]])
        for k, f in enumerate(fr):
            if f.reported == "st" and bool(f.flags & FLAG_HELD) != bool(held[k]):
                raise SimulationError(f"step {k}: the board's held flag disagrees with the sample it used")
        flags = (col("flags") & ~FLAG_HELD) | held.astype(np.int64)
        return LoopRecord(
            tick=col("tick"), tick_now=col("tick_now"), row=np.array(self.rows), in_seq=in_seq,
            force=np.array([f.force for f in fr], dtype=np.float32), status=col("status", np.int32),
            flags=flags, tick_age=col("tick_age"), overruns=col("overruns"),
            bad_frames=col("bad_frames"), missing_frames=col("missing_frames"),
            v=np.array([u[0] for u in used], dtype=np.float32), r=np.array([u[1] for u in used], dtype=np.float32),
            state=np.array(self.states), reported=np.array([f.reported for f in fr]),
            target=np.array([[*f.q, f.thrust] for f in fr], dtype=np.float32),
            wire_bytes=col("wire_bytes"), clock_fault=self.clock_fault, host_bad_frames=host_bad_frames,
            faults=dict(self.faults),
        )
