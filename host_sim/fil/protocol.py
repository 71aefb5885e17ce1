"""The host end of the board link: MAVLink 2, packed and parsed by pymavlink (the reference
implementation), never by pygen code.

The host plays the vehicle (system 1, the autopilot's component 1): per row it packs
``LOCAL_POSITION_NED`` (the measured velocity; ``time_boot_ms`` stamps the row) and, when the
reference changes, ``SET_POSITION_TARGET_LOCAL_NED`` (velocity only, by the type mask). The
board sends per step ``DEBUG_VECT "u"`` (the force; its ``time_usec`` is the stamp of the
velocity sample it answers), one ``NAMED_VALUE_INT`` of its status round, ``"ref"`` (the
stamp of a reference it has just taken) or a ``HEARTBEAT``, then ``SET_ATTITUDE_TARGET`` (whose ``time_boot_ms`` is the tick it served);
:class:`FrameParser` turns them into one :class:`ForceFrame` per step. The bad frames of the
link tests are pymavlink's too: a MAVLink 1 packer, another system's packer, and a message
of the ``ardupilotmega`` dialect that ``common`` does not have; only the CRC corruption and
the truncation are made here, from a good frame's bytes.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import ardupilotmega
from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["BAD_FRAMES", "FLAG_HELD", "BootFrame", "ForceFrame", "FrameParser", "HostLink", "ROUND"]

FLAG_HELD = 1
#: The bad-frame classes the link tests send, in the firmware's counting order (link.h).
BAD_FRAMES = ("corrupt", "truncate", "unknown", "mavlink1", "foreign")
#: NAMED_VALUE_INT names of the board's status round (board_link.c).
ROUND = ("st", "ovr", "bad", "mis", "lat", "now")
#: SET_POSITION_TARGET_LOCAL_NED type mask: position, acceleration, yaw and yaw rate ignored.
_VELOCITY_ONLY = (mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
                  | mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
                  | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                  | mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE
                  | mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


@dataclass(frozen=True)
class BootFrame:
    """The board's first HEARTBEAT (sent by ``board_init``)."""

    component: int
    mav_type: int
    clock_fault: int = 0


@dataclass(frozen=True)
class ForceFrame:
    """One controller step as the board reported it (see firmware/README.md).

    ``status``, ``overruns``, ``bad_frames``, ``missing_frames``, ``tick_age`` and ``tick_now``
    are the latest values of the board's status round; ``reported`` names the one sent with
    this step (none on a HEARTBEAT step)."""

    seq: int
    in_seq: int
    tick: int
    tick_now: int
    tick_age: int
    status: int
    flags: int
    force: np.ndarray  # float32 (3,)
    overruns: int
    bad_frames: int
    missing_frames: int
    q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    thrust: float = 0.0
    reported: str = ""
    heartbeat: bool = False
    ref_seq: int = -1  # the row of the reference the board took this step (-1: none new)
    wire_bytes: int = 0  # bytes of the frames since the previous step's, this step's included

    @property
    def held(self) -> bool:
        """The firmware held its previous velocity (no fresh sample this step)."""
        return bool(self.flags & FLAG_HELD)

    @property
    def clock_fault(self) -> int:
        """The clock-fault bits the firmware reports in its status word."""
        return (self.flags >> 8) & 0xFF


@dataclass
class _Latest:
    values: dict[str, int] = field(default_factory=lambda: dict.fromkeys(ROUND, 0))
    force: np.ndarray | None = None
    in_ms: int = -1
    ref_ms: int = -1
    reported: str = ""
    heartbeat: bool = False
    wire_bytes: int = 0


class FrameParser:
    """Board bytes -> :class:`BootFrame` and :class:`ForceFrame`, parsed by pymavlink.

    Parameters
    ----------
    period_us : int
        The controller period, us (the board stamps the served tick in ms).
    rows_by_ms : dict, optional
        The host's velocity stamps (ms) -> row, to name the sample each force answered.
    """

    def __init__(self, period_us: int = 10_000, rows_by_ms: dict[int, int] | None = None) -> None:
        self.mav = mavlink2.MAVLink(None)
        self.mav.robust_parsing = True
        self.period_us = int(period_us)
        self.rows_by_ms = rows_by_ms if rows_by_ms is not None else {}
        self.bad = 0  # bytes pymavlink could not parse, or frames it rejected
        self.texts: list[str] = []
        self.heartbeats = 0
        self.frames = 0
        self._now = _Latest()
        self._seq = 0
        self._booted = False

    def feed(self, data: bytes) -> list:
        """Parse ``data``; return the boot and step frames it completed."""
        out = []
        for msg in self.mav.parse_buffer(data) or []:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                self.bad += 1
                continue
            self.frames += 1
            self._now.wire_bytes += len(msg.get_msgbuf())
            if kind == "HEARTBEAT":
                self.heartbeats += 1
                if not self._booted:
                    self._booted = True
                    out.append(BootFrame(msg.get_srcComponent(), msg.type))
                else:
                    self._now.heartbeat = True
            elif kind == "STATUSTEXT":
                self.texts.append(msg.text)
            elif kind == "DEBUG_VECT" and msg.name == "u":
                self._now.force = np.array([msg.x, msg.y, msg.z], dtype=np.float32)
                self._now.in_ms = int(msg.time_usec // 1000)
            elif kind == "NAMED_VALUE_INT" and msg.name == "ref":
                self._now.ref_ms = int(msg.value) & 0xFFFFFFFF
            elif kind == "NAMED_VALUE_INT" and msg.name in ROUND:
                self._now.values[msg.name] = int(msg.value)
                self._now.reported = msg.name
            elif kind == "SET_ATTITUDE_TARGET" and self._now.force is not None:
                out.append(self._step(msg))
        return out

    def _step(self, msg) -> ForceFrame:
        now, vals = self._now, self._now.values
        tick = round(msg.time_boot_ms * 1000 / self.period_us)
        in_seq = self.rows_by_ms.get(now.in_ms, -1)
        word = vals["st"] & 0xFFFFFFFF
        flags = ((word >> 8) & 1) | (((word >> 16) & 0xFF) << 8)
        status = word & 0xFF
        frame = ForceFrame(
            seq=self._seq, in_seq=in_seq, tick=tick,
            tick_now=vals["now"] if now.reported == "now" else tick, tick_age=vals["lat"],
            status=status, flags=flags, force=now.force, overruns=vals["ovr"], bad_frames=vals["bad"],
            missing_frames=vals["mis"], q=tuple(float(x) for x in msg.q), thrust=float(msg.thrust),
            reported=now.reported, heartbeat=now.heartbeat,
            ref_seq=self.rows_by_ms.get(now.ref_ms, -1) if now.ref_ms >= 0 else -1,
            wire_bytes=now.wire_bytes)
        self._seq += 1
        self._now = _Latest(values=dict(vals))
        return frame


class HostLink:
    """The vehicle's side: pymavlink packers for what the board reads.

    Parameters
    ----------
    system_id, autopilot, board : int
        The vehicle's system id, the autopilot's component (the sender) and the board's
        component (the target), as in ``[mavlink]``.
    """

    def __init__(self, system_id: int = 1, autopilot: int = 1, board: int = 191) -> None:
        self.system_id, self.board = system_id, board
        self.mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=autopilot)
        self.v1 = mavlink1.MAVLink(None, srcSystem=system_id, srcComponent=autopilot)
        self.other = mavlink2.MAVLink(None, srcSystem=(system_id % 255) + 1, srcComponent=autopilot)
        self.apm = ardupilotmega.MAVLink(None, srcSystem=system_id, srcComponent=autopilot)

    def velocity(self, time_ms: int, v) -> bytes:
        """``LOCAL_POSITION_NED`` with velocity ``v`` (float32 values, m/s NED)."""
        vx, vy, vz = (float(x) for x in np.asarray(v, dtype=np.float32))
        return self.mav.local_position_ned_encode(int(time_ms) & 0xFFFFFFFF, 0.0, 0.0, 0.0, vx, vy, vz).pack(self.mav)

    def reference(self, time_ms: int, r, type_mask: int = _VELOCITY_ONLY) -> bytes:
        """``SET_POSITION_TARGET_LOCAL_NED`` to the board: velocity ``r`` only (by the type mask)."""
        vx, vy, vz = (float(x) for x in np.asarray(r, dtype=np.float32))
        return self.mav.set_position_target_local_ned_encode(
            int(time_ms) & 0xFFFFFFFF, self.system_id, self.board, mavlink2.MAV_FRAME_LOCAL_NED, type_mask,
            0.0, 0.0, 0.0, vx, vy, vz, 0.0, 0.0, 0.0, 0.0, 0.0).pack(self.mav)

    def command(self, command: int, *params: float) -> bytes:
        """``COMMAND_LONG`` to the board."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        return self.mav.command_long_encode(self.system_id, self.board, command, 0, *p).pack(self.mav)

    def bad_velocity(self, kind: str, time_ms: int, v) -> bytes:
        """A velocity frame of one of the :data:`BAD_FRAMES` classes (the board must drop it)."""
        vx, vy, vz = (float(x) for x in np.asarray(v, dtype=np.float32))
        if kind == "corrupt":
            frame = bytearray(self.velocity(time_ms, v))
            frame[30] ^= 0x40  # a velocity byte: only the CRC can tell
            return bytes(frame)
        if kind == "truncate":
            return self.velocity(time_ms, v)[:-7]
        if kind == "mavlink1":
            return self.v1.local_position_ned_encode(time_ms, 0.0, 0.0, 0.0, vx, vy, vz).pack(self.v1)
        if kind == "foreign":
            return self.other.local_position_ned_encode(time_ms, 0.0, 0.0, 0.0, vx, vy, vz).pack(self.other)
        if kind == "unknown":  # AHRS (163): ardupilotmega, not common
            return self.apm.ahrs_encode(vx, vy, vz, 0.0, 0.0, 0.0, 0.0).pack(self.apm)
        raise ValueError(f"unknown bad-frame class {kind!r}; one of {', '.join(BAD_FRAMES)}")
