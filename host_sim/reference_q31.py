"""Integer twin of the q31 step (``templates/controller_q31.c.j2``), in numpy int64.

:class:`Q31Reference` runs ``batch`` independent controller instances side by
side (row ``b`` of every array is one instance), each step exactly as the C
does it: the float -> Q conversion on the IEEE bits, the same sums in the
same order, the same rounding shifts (``(acc + 2^(k-1)) >> k``, arithmetic),
the same clamps and the same guard / fault / freeze / state-bound logic. With
``check=True`` (the default) it also checks that every intermediate stays
inside the bounds of the overflow argument of :mod:`pygen.codegen.q31`: each product
and partial sum at most 2^62 in magnitude (so the next addition cannot leave
int64), each view at most 2^30, each input at most ``max_error_q``.
:class:`Q31OverflowError` names the first violation.
"""
from __future__ import annotations

import numpy as np

from pygen.codegen.q31 import ACC_LIMIT, VIEW_LIMIT, VIEW_SHIFT, Q31Program, QSum

from host_sim.reference import STATUS, step_status_code

__all__ = ["Q31Reference", "Q31OverflowError", "q_from_f32", "f32_from_q"]

_I64 = np.int64


class Q31OverflowError(AssertionError):
    """An intermediate of the integer step left the range the overflow argument allows."""


def q_from_f32(bits: np.ndarray, frac: int) -> np.ndarray:
    """``round(value 2^frac)`` (half away from zero) from float32 bit patterns, as the C's
    ``NAME_q_from_bits``: exact integer operations on exponent and mantissa. The caller
    guarantees ``|value| 2^frac < 2^31``."""
    b = np.asarray(bits, dtype=np.uint32).astype(_I64)
    mag = b & 0x7FFFFFFF
    exp = mag >> 23
    m = (mag & 0x7FFFFF) | 0x800000
    sh = exp - (150 - frac)
    left = m << np.clip(sh, 0, 31)
    rs = np.clip(-sh, 1, 40)
    right = (m + (_I64(1) << (rs - 1))) >> rs
    q = np.where(sh >= 0, left, np.where(sh > -25, right, 0))
    return np.where((b & 0x80000000) != 0, -q, q).astype(_I64)


def f32_from_q(q: np.ndarray, frac: int) -> np.ndarray:
    """``q 2^-frac`` rounded to float32 (nearest, ties to even), which is what the C's
    bit-level ``NAME_f32_from_q`` computes."""
    return (np.asarray(q, dtype=np.float64) * 2.0**-frac).astype(np.float32)


class Q31Reference:
    """Stateful integer twin of ``NAME_step_q31`` / ``NAME_step`` / ``NAME_set_output``.

    Parameters
    ----------
    program : pygen.codegen.q31.Q31Program
        The formats and sums of the generated code (``GeneratedCode.q31``).
    fault_after : int
        Rejected samples in a row before ``FAULT``.
    batch : int
        Number of independent instances stepped together.
    check : bool
        Check every intermediate against the overflow argument.
    """

    def __init__(self, program: Q31Program, fault_after: int, batch: int = 1, check: bool = True) -> None:
        self.p = program
        self.fault_after = int(fault_after)
        self.batch = int(batch)
        self.check = check
        self.nx = len(program.states)
        self.nu = len(program.outputs)
        self._xb = np.array(program.x_bound_q, dtype=_I64)
        self._bh = np.array(program.bound_hi, dtype=_I64)
        self._umin = np.array(program.u_min_q, dtype=_I64)
        self._umax = np.array(program.u_max_q, dtype=_I64)
        self._usafe = np.array(program.u_safe_q, dtype=_I64)
        # the stored word of a zero state (a free state is stored half a view quantum up)
        self._rest = np.array(program.x_rest or (0,) * self.nx, dtype=_I64)
        self._vlim = np.array(program.view_limit or (VIEW_LIMIT,) * self.nx, dtype=_I64)
        self._xlim = self._vlim << _I64(VIEW_SHIFT)  # the largest stored |word| the views allow
        self._max_error_bits = program.max_error_bits
        self.init()

    # -- state ---------------------------------------------------------------
    def init(self) -> None:
        """Zero the states and the fault count; the held output is the safe output."""
        self.x = np.tile(self._rest, (self.batch, 1))
        self.u_last = np.tile(self._usafe, (self.batch, 1))
        self.bad_count = np.zeros(self.batch, dtype=_I64)

    def reset(self, rows=None) -> None:
        """Zero the states (of ``rows`` only when given), as ``NAME_reset`` does: each stored word
        becomes its ``x_rest``."""
        if rows is None:
            self.x[:] = self._rest
        else:
            self.x[rows] = self._rest

    # -- arithmetic ------------------------------------------------------------
    def _fail(self, what: str) -> None:
        raise Q31OverflowError(what)

    def _sum(self, s: QSum, vars_: dict[str, np.ndarray]) -> np.ndarray:
        acc = np.full(self.batch, s.constant, dtype=_I64)
        for t in s.terms:
            v = vars_[t.var][:, t.index]
            if self.check and np.any(np.abs(v) > 2**31):
                self._fail(f"{s.target}[{s.index}]: operand {t.var}[{t.index}] outside int32")
            acc = acc + _I64(t.mantissa) * v
            if self.check and np.any(np.abs(acc) > ACC_LIMIT):
                self._fail(f"{s.target}[{s.index}]: partial sum beyond 2^62 (scale {s.scale})")
        return acc

    def _shift(self, acc: np.ndarray, shift: int) -> np.ndarray:
        if shift > 0:
            return (acc + (_I64(1) << _I64(shift - 1))) >> _I64(shift)
        if shift < 0:
            # numpy wraps silently: a left shift that leaves int64 must be caught before it happens
            if self.check and np.any(np.abs(acc) > (np.iinfo(_I64).max >> -shift)):
                self._fail(f"left shift by {-shift} leaves int64")
            return acc * (_I64(1) << _I64(-shift))
        return acc

    def _advance(self, x: np.ndarray, inc: np.ndarray) -> np.ndarray:
        """``x + inc``; with ``check``, a sum that wraps int64 (numpy does so silently) fails."""
        xn = x + inc
        if self.check and np.any(((x >= 0) == (inc >= 0)) & ((xn >= 0) != (x >= 0))):
            self._fail("state update wraps int64")
        return xn

    def _views(self) -> np.ndarray:
        """The high word of every stored state word (round(X / 2^32) for a free state, stored
        2^31 up; floor(X / 2^32) for a frozen one)."""
        v = self.x >> _I64(VIEW_SHIFT)
        if self.check and np.any(np.abs(v) > self._vlim):
            self._fail("state view beyond its limit")
        return v

    def _low_words(self) -> np.ndarray:
        """``(uint32_t)X >> 16`` of every state: the top of the bits the view drops, 0..2^16 - 1."""
        return (self.x & _I64(2**32 - 1)) >> _I64(16)

    # -- steps -----------------------------------------------------------------
    def _reject(self, rows: np.ndarray, u: np.ndarray, status: np.ndarray) -> None:
        bc = self.bad_count
        bc[rows] = np.minimum(bc[rows] + 1, self.fault_after)
        fault = rows & (bc >= self.fault_after)
        self.x[fault] = self._rest
        self.u_last[fault] = self._usafe
        u[rows] = self.u_last[rows]
        status[rows] = np.where(fault[rows], STATUS["FAULT"], STATUS["INVALID_INPUT"])

    def _core(self, eq: np.ndarray, ok: np.ndarray, u: np.ndarray, status: np.ndarray) -> None:
        """The step after the guard, for the rows of ``ok``."""
        p = self.p
        if self.check and np.any(np.abs(eq[ok]) > p.max_error_q):
            self._fail("input beyond max_error_q passed the guard")
        self.bad_count[ok] = 0
        v = self._views()
        vars_ = {"v": v, "w": self._low_words(), "e": eq}
        uq = np.empty((self.batch, self.nu), dtype=_I64)
        sat = np.zeros(self.batch, dtype=bool)
        for s in p.outputs:
            uc = self._shift(self._sum(s, vars_), s.shift)
            hi, lo = uc > self._umax[s.index], uc < self._umin[s.index]
            sat |= hi | lo
            uq[:, s.index] = np.where(hi, self._umax[s.index], np.where(lo, self._umin[s.index], uc))
        xn = np.empty_like(self.x)
        for s in p.states:
            xn[:, s.index] = self._advance(self.x[:, s.index], self._shift(self._sum(s, vars_), s.shift))
        for i in p.freeze:
            xn[sat, i] = self.x[sat, i]
        hi = xn >> _I64(32)
        out_of_bound = np.any((hi > self._bh) | (hi < -self._bh - 1), axis=1)
        if self.check and np.any(np.abs(xn) > self._xlim):
            self._fail("state beyond the limit of its view")
        u[ok] = uq[ok]
        self.u_last[ok] = uq[ok]
        keep = ok & ~out_of_bound
        self.x[keep] = xn[keep]
        reset = ok & out_of_bound
        self.x[reset] = self._rest
        status[ok] = step_status_code(out_of_bound[ok], sat[ok])

    def step_q31(self, eq) -> tuple[np.ndarray, np.ndarray]:
        """``NAME_step_q31`` on int32 inputs ``eq`` (batch, NE): (u_q (batch, NU), status (batch,))."""
        eq = np.asarray(eq, dtype=_I64).reshape(self.batch, -1)
        ok = np.all((eq <= self.p.max_error_q) & (eq >= -self.p.max_error_q), axis=1)
        u = np.empty((self.batch, self.nu), dtype=_I64)
        status = np.empty(self.batch, dtype=np.int32)
        self._reject(~ok, u, status)
        if ok.any():
            self._core(np.where(ok[:, None], eq, 0), ok, u, status)
        return u, status

    def step_f32(self, e) -> tuple[np.ndarray, np.ndarray]:
        """``NAME_step`` on float32 inputs (batch, NE): (u float32 (batch, NU), status)."""
        e = np.ascontiguousarray(np.asarray(e, dtype=np.float32).reshape(self.batch, -1))
        bits = e.view(np.uint32)
        ok = np.all((bits & 0x7FFFFFFF) <= self._max_error_bits, axis=1)
        u = np.empty((self.batch, self.nu), dtype=_I64)
        status = np.empty(self.batch, dtype=np.int32)
        self._reject(~ok, u, status)
        if ok.any():
            eq = q_from_f32(np.where(ok[:, None], bits, 0), self.p.e_frac)
            self._core(eq, ok, u, status)
        return f32_from_q(u, self.p.u_frac), status

    # single-instance conveniences (batch == 1), the interface of host_sim.reference
    def step_status(self, e) -> tuple[np.ndarray, int]:
        """:meth:`step_f32` of one instance: ``(u float32 (NU), status)``, as the float32 references."""
        u, st = self.step_f32(np.asarray(e, dtype=np.float32).reshape(1, -1))
        return u[0], int(st[0])

    def step(self, e) -> np.ndarray:
        """:meth:`step_status` without the status."""
        return self.step_status(e)[0]

    def set_output(self, u0, e0) -> int:
        """``NAME_set_output`` (batch == 1): u0 must lie inside the force limits, e0 pass the guard."""
        p = self.p
        u0 = np.ascontiguousarray(np.asarray(u0, dtype=np.float32).reshape(1, -1))
        e0 = np.ascontiguousarray(np.asarray(e0, dtype=np.float32).reshape(1, -1))
        ebits = e0.view(np.uint32)
        if np.any((ebits & 0x7FFFFFFF) > self._max_error_bits):
            return STATUS["INVALID_INPUT"]
        ubits = u0.view(np.uint32)
        if np.any((ubits & 0x7FFFFFFF) > p.u_abs_bits):
            return STATUS["INVALID_INPUT"]
        uq = q_from_f32(ubits, p.u_frac)
        if np.any((uq < self._umin) | (uq > self._umax)):
            return STATUS["INVALID_INPUT"]
        eq = q_from_f32(ebits, p.e_frac)
        d = np.empty((1, self.nu), dtype=_I64)
        for s in p.feedthrough:
            d[:, s.index] = self._shift(self._sum(s, {"u": uq, "e": eq}), s.shift)
        x = np.empty_like(self.x)
        for s in p.set_state:
            x[:, s.index] = self._shift(self._sum(s, {"d": d}), s.shift)
        if self.check and np.any(np.abs(x) > self._xb):
            self._fail("set_output state beyond x_bound")
        self.x = x + self._rest
        self.u_last = uq.copy()
        self.bad_count[:] = 0
        return STATUS["OK"]
