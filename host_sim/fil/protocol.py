"""The board link's frames (``firmware/common/link.h``), built and parsed on the host.

Frame: ``A5 5A type n payload[n] crc16``; the CRC-16/CCITT-FALSE (poly 0x1021,
init 0xFFFF) covers ``type n payload`` and is sent little-endian, like every field.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

__all__ = [
    "SYNC", "SETPOINT", "BOOT", "FORCE", "FLAG_HELD",
    "crc16", "setpoint_frame", "BootFrame", "ForceFrame", "FrameParser",
]

SYNC = b"\xa5\x5a"
SETPOINT = 0x01
BOOT = 0x80
FORCE = 0x81
FLAG_HELD = 1
_LENGTHS = {SETPOINT: 28, BOOT: 8, FORCE: 48}


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (``crc16(b"123456789") == 0x29B1``)."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def _frame(kind: int, payload: bytes) -> bytes:
    body = bytes([kind, len(payload)]) + payload
    return SYNC + body + struct.pack("<H", crc16(body))


def setpoint_frame(seq: int, v: np.ndarray, r: np.ndarray) -> bytes:
    """Host -> board: sequence number, measured velocity and reference (float32, m/s)."""
    v32 = np.asarray(v, dtype="<f4")
    r32 = np.asarray(r, dtype="<f4")
    return _frame(SETPOINT, struct.pack("<HH", seq & 0xFFFF, 0) + v32.tobytes() + r32.tobytes())


@dataclass(frozen=True)
class BootFrame:
    """Board -> host, once after ``board_init``."""

    version: int
    clock_fault: int


@dataclass(frozen=True)
class ForceFrame:
    """Board -> host, once per controller step (see firmware/README.md)."""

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

    @property
    def held(self) -> bool:
        """The firmware held its previous output (no fresh setpoint this step)."""
        return bool(self.flags & FLAG_HELD)

    @property
    def clock_fault(self) -> int:
        """The clock-fault code the firmware reports in bits 8..15 of ``flags``."""
        return (self.flags >> 8) & 0xFF


def _decode(kind: int, payload: bytes):
    if kind == BOOT:
        version, fault = struct.unpack("<II", payload)
        return BootFrame(version, fault)
    seqs, tick, now, age, status, flags = struct.unpack_from("<IIIIiI", payload)
    force = np.frombuffer(payload[24:36], dtype="<f4").astype(np.float32)
    overruns, bad, missing = struct.unpack_from("<III", payload, 36)
    return ForceFrame(seqs & 0xFFFF, seqs >> 16, tick, now, age, status, flags, force, overruns, bad, missing)


class FrameParser:
    """Byte stream -> frames. ``feed(data)`` returns the complete, valid frames;
    anything else is counted in ``bad`` (the host must see a clean stream)."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.bad = 0

    def feed(self, data: bytes) -> list:
        """Append ``data``; return the frames completed by it (bad bytes are counted in ``bad``)."""
        self.buf += data
        out = []
        while True:
            start = self.buf.find(SYNC)
            if start < 0:
                keep = 1 if self.buf[-1:] == SYNC[:1] else 0  # may be the start of a sync
                if len(self.buf) > keep:
                    self.bad += 1
                del self.buf[: len(self.buf) - keep]
                return out
            if start:
                self.bad += 1
                del self.buf[:start]
            if len(self.buf) < 4:
                return out
            kind, n = self.buf[2], self.buf[3]
            if _LENGTHS.get(kind) != n:
                self.bad += 1
                del self.buf[:2]
                continue
            if len(self.buf) < n + 6:
                return out
            body = bytes(self.buf[2:4 + n])
            (crc,) = struct.unpack_from("<H", self.buf, 4 + n)
            del self.buf[: n + 6]
            if crc != crc16(body):
                self.bad += 1
                continue
            out.append(_decode(kind, body[2:]))
