"""The shaped loop ``NAME_track``: float32 twin, the C through cffi, and a simulator adapter.

``NAME_track(s, r, v, u)`` (``templates/track.c.j2``) clamps the reference to
the envelope, runs two FIR filters over the reference history (the shaped
reference ``r_f`` and the feed-forward force ``u_ff``), steps the controller
on ``r_f - v`` and outputs ``clamp(u_fb + u_ff)``. :class:`Float32Track`
repeats every float32 operation in the C's order (products and sums rounded
to float32; each FIR sum adds left to right, newest reference first, through
``numpy.add.accumulate``, which is sequential), so the two agree bit for bit.
:class:`CTrack` calls the generated C; :class:`TrackAdapter` lets either fly
in :func:`host_sim.simulate.simulate`, whose loop hands controllers ``e = r - v``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from host_sim.cffi_build import HostController, build_host_module
from host_sim.reference import STATUS, Float32Reference, Float64Reference
from pygen.codegen.float32 import f32_bits
from pygen.codegen.track import track_tables

__all__ = ["Float32Track", "Float64Track", "CTrack", "TrackAdapter"]

_F32 = np.float32
_FINITE_BITS = f32_bits(float(np.finfo(np.float32).max))


class Float32Track:
    """Float32 twin of ``NAME_track_init`` / ``NAME_track``."""

    kind = "float32+track"

    def __init__(self, code: Any, shaper: Any) -> None:
        self.ctl = Float32Reference(code.realisation, code.program)
        self.h_r, self.h_f, self.step_size = track_tables(shaper)
        self._step_bits = f32_bits(float(self.step_size))
        self.taps = self.h_r.shape[1]
        self.init()

    def init(self) -> None:
        """Start over as ``NAME_track_init`` does: controller, reference history and held output."""
        self.ctl.init()
        self.r_hist = np.zeros((self.taps, 3), dtype=np.float32)
        self.head = 0
        self.u_last = self.ctl.u_last.copy()

    def _fir(self, h: np.ndarray, r_new: np.float32, axis: int) -> np.float32:
        idx = (self.head - np.arange(self.taps - 1)) % self.taps
        terms = np.empty(self.taps, dtype=np.float32)
        terms[0] = h[0] * r_new
        terms[1:] = h[1:] * self.r_hist[idx, axis]
        return np.add.accumulate(terms, dtype=np.float32)[-1]

    def _hold(self, status: int, ufb: np.ndarray) -> tuple[np.ndarray, int]:
        if status == STATUS["FAULT"]:
            self.u_last = np.array(ufb, dtype=np.float32)
        return self.u_last.copy(), status

    def step(self, r: Any, v: Any) -> tuple[np.ndarray, int]:
        """One period: ``(u, status)`` exactly as the C returns them."""
        r = np.asarray(r, dtype=np.float32)
        v = np.asarray(v, dtype=np.float32)
        with np.errstate(all="ignore"):
            if not (self.ctl._valid(r, _FINITE_BITS) and self.ctl._valid(v, _FINITE_BITS)):
                return self._hold(*reversed(self.ctl.reject()))
            rc = np.empty(3, dtype=np.float32)
            e = np.empty(3, dtype=np.float32)
            uff = np.empty(3, dtype=np.float32)
            limited = False
            for a in range(3):
                if (int(r[a].view(np.uint32)) & 0x7FFFFFFF) > self._step_bits:
                    rc[a] = -self.step_size if np.signbit(r[a]) else self.step_size
                    limited = True
                else:
                    rc[a] = r[a]
                e[a] = _F32(self._fir(self.h_r[a], rc[a], a) - v[a])
                uff[a] = self._fir(self.h_f[a], rc[a], a)
            ufb, status = self.ctl.step_status(e)
            if status in (STATUS["INVALID_INPUT"], STATUS["FAULT"]):
                return self._hold(status, ufb)
            u, clamped = self.ctl._clamp((ufb + uff).astype(np.float32))
            self.u_last = u.copy()
            self.head = 0 if self.head == self.taps - 1 else self.head + 1
            self.r_hist[self.head] = rc
        if status == STATUS["OK"] and (limited or clamped):
            status = STATUS["SATURATED"]
        return u, int(status)


class Float64Track:
    """The shaped loop in float64 on the design (no float32 rounding; a yardstick)."""

    kind = "float64+track"

    def __init__(self, code: Any, shaper: Any) -> None:
        self.ctl = Float64Reference.from_generated(code)
        self.safety = code.safety
        self.h_r = np.array(track_tables(shaper)[0], dtype=float)
        self.h_f = np.array(track_tables(shaper)[1], dtype=float)
        self.step_size = float(shaper.spec.step)
        self.init()

    def init(self) -> None:
        """Start over: controller and reference history."""
        self.ctl.init()
        self.r_hist = np.zeros((self.h_r.shape[1], 3))  # newest first

    def step(self, r: Any, v: Any) -> tuple[np.ndarray, int]:
        """One period in float64: ``(u, status)``, the output clamped to the limits."""
        rc = np.clip(np.asarray(r, float), -self.step_size, self.step_size)
        self.r_hist = np.vstack([rc, self.r_hist[:-1]])
        rf = np.einsum("at,ta->a", self.h_r, self.r_hist)
        uff = np.einsum("at,ta->a", self.h_f, self.r_hist)
        ufb, status = self.ctl.step_status(rf - np.asarray(v, float))
        u = np.clip(ufb + uff, self.safety.u_min, self.safety.u_max)
        return u, int(status)


@dataclass
class CTrack:
    """``NAME_track`` of the generated C, built for the host with cffi."""

    host: HostController
    kind: str = "c+track"

    @classmethod
    def from_code(cls, code: Any) -> "CTrack":
        """Build the generated C of ``code`` for the host and wrap its ``NAME_track``."""
        name, dims = code.manifest.name, code.manifest.dims
        return cls(build_host_module(code.files, name, dims.nx, dims.ne, dims.nu))

    def __post_init__(self) -> None:
        ffi, lib, name = self.host.ffi, self.host.lib, self.host.name
        self.state = ffi.new(f"{name}_track_t *")
        self._init = getattr(lib, f"{name}_track_init")
        self._track = getattr(lib, f"{name}_track")
        self._r = ffi.new("float[3]")
        self._v = ffi.new("float[3]")
        self._u = ffi.new("float[3]")
        self._u_view = np.frombuffer(ffi.buffer(self._u), dtype=np.float32)
        self.init()

    def init(self) -> None:
        """Call ``NAME_track_init``."""
        self._init(self.state)

    def step(self, r: Any, v: Any) -> tuple[np.ndarray, int]:
        """One call of ``NAME_track``: ``(u, status)`` as the C returns them."""
        r32, v32 = np.asarray(r, np.float32), np.asarray(v, np.float32)
        for i in range(3):
            self._r[i] = float(r32[i])
            self._v[i] = float(v32[i])
        status = int(self._track(self.state, self._r, self._v, self._u))
        return self._u_view.copy(), status


@dataclass
class TrackAdapter:
    """A track (``step(r, v) -> (u, status)``) as a :class:`host_sim.simulate.Controller`.

    The simulator hands controllers ``e = r - v_meas`` (float64); with the
    scenario's reference sampled at the same period, ``v_meas = r[k] - e``
    (rounded to float32 by the track, as a board would deliver it).
    """

    track: Any
    reference: np.ndarray  # (n, 3) the scenario's reference, one row per period
    dt: float
    kind: str = "c+track"
    input_dtype: type = np.float64
    last_status: int = 0
    k: int = 0

    def reset(self) -> None:
        """Start the track and the reference over."""
        self.track.init()
        self.k = 0

    def step(self, e: np.ndarray) -> np.ndarray:
        """One period from the simulator's error: the track's force output, in float64."""
        r = self.reference[min(self.k, len(self.reference) - 1)]
        self.k += 1
        u, self.last_status = self.track.step(r, r - np.asarray(e, float))
        return np.asarray(u, dtype=np.float64)

    def status_name(self, code: int) -> str:
        """The ``STATUS`` name of ``code`` (the number itself when unknown)."""
        return {v: k for k, v in STATUS.items()}.get(int(code), str(code))
