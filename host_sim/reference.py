"""Host references for the generated step: float32 twin and float64 design.

:class:`Float32Reference` executes the same :class:`pygen.codegen.program.StepProgram`
(and its safety sums) that the templates render: each sum starts with its first
product and adds the others left to right, every product and sum rounded to
float32 (numpy float32 scalars; no ``@``, ``dot`` or ``sum``, whose summation
orders differ). With the C compiled under ``-ffp-contract=off`` the two agree
bit for bit, guards, saturation and anti-windup included.

:class:`Float64Reference` is the design in float64 with the same guard,
saturation and anti-windup logic, in the original (input) coordinates.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pygen.codegen.float32 import f32_bits, f32_key
from pygen.codegen.program import StepProgram
from pygen.codegen.realise import Realisation
from pygen.codegen.statuses import STATUSES
from pygen.codegen.safety import Safety

__all__ = ["Float32Reference", "Float64Reference", "STATUS", "step_status_code"]

#: Status codes of the generated C, name -> value (from :data:`pygen.codegen.render.STATUSES`).
STATUS = {name: value for name, value, _ in STATUSES}
_F32 = np.float32


def step_status_code(state_reset, saturated):
    """Status of a step that passed the input guard: ``STATE_RESET`` before ``SATURATED`` before ``OK``.

    Parameters
    ----------
    state_reset, saturated : bool or numpy.ndarray of bool
        The new state left its bound; an output was clamped (elementwise for arrays).

    Returns
    -------
    int or numpy.ndarray
        The code, or the codes elementwise.
    """
    codes = np.where(state_reset, STATUS["STATE_RESET"], np.where(saturated, STATUS["SATURATED"], STATUS["OK"]))
    return int(codes) if codes.ndim == 0 else codes


def _end_step(ref, u: np.ndarray, xn: np.ndarray, in_bound: bool, saturated: bool) -> tuple[np.ndarray, int]:
    """The end of a step of either reference: keep ``xn``, or reset a state that left its bound."""
    if in_bound:
        ref.x = xn
    else:
        ref.reset()
    return u, step_status_code(not in_bound, saturated)


def _reject(ref, fault_after: int, u_safe: np.ndarray) -> tuple[np.ndarray, int]:
    """A rejected input: hold the last output, or after ``fault_after`` in a row reset and output ``u_safe``."""
    ref.bad_count = min(ref.bad_count + 1, fault_after)
    if ref.bad_count >= fault_after:
        ref.reset()
        ref.u_last = np.array(u_safe, copy=True)
        return ref.u_last.copy(), STATUS["FAULT"]
    return ref.u_last.copy(), STATUS["INVALID_INPUT"]


class _Steps:
    """``step(e)``: the force of ``step_status(e)`` (both references)."""

    def step(self, e) -> np.ndarray:
        """:meth:`step_status` without the status."""
        return self.step_status(e)[0]


@dataclass
class Float32Reference(_Steps):
    """Stateful float32 twin of ``NAME_step`` / ``NAME_set_output``."""

    realisation: Realisation
    program: StepProgram

    def __post_init__(self) -> None:
        r = self.realisation
        sp = self.program.safety
        if sp is None:
            raise ValueError("program has no safety data; build it with pygen.codegen.render.program_of(..., safety)")
        lim: Safety = sp.limits
        f32 = lambda m: np.asarray(m, dtype=np.float64).astype(np.float32)  # noqa: E731
        self._tables = {k: f32(getattr(r, k)) for k in "FBCD"}
        self._tables["Q"] = f32(lim.Q)
        self._freeze = lim.freeze
        self._tables["P"] = f32(lim.P)
        self._trim = f32(r.trim)
        self._u_safe = f32(lim.u_safe)
        self._u_min = f32(lim.u_min)
        self._u_max = f32(lim.u_max)
        self._x_bits = np.array([f32_bits(v) for v in lim.x_bound], dtype=np.uint32)
        self._max_error_bits = f32_bits(lim.max_error)
        self._max_output_bits = f32_bits(float(np.finfo(np.float32).max))
        self._u_min_key = [f32_key(v) for v in lim.u_min]
        self._u_max_key = [f32_key(v) for v in lim.u_max]
        self._fault_after = lim.fault_after
        c = self._compile
        self._outputs = [c(a.terms) for a in self.program.outputs]
        self._states = [c(a.terms) for a in self.program.states]
        self._aw = [(a.index, c(a.terms)) for a in sp.antiwindup if a.terms]
        self._feed = [c(a.terms) for a in sp.feedthrough]
        self._setx = [c(a.terms) for a in sp.set_state]
        self.init()

    def _compile(self, terms):
        return [(self._tables[t.table][t.row, t.col], t.var, t.col) for t in terms]

    def init(self) -> None:
        """``NAME_init``: zero state, last output the safe output, no rejected inputs."""
        self.x = np.zeros(self.realisation.F.shape[0], dtype=np.float32)
        self.u_last = self._u_safe.copy()
        self.bad_count = 0

    def reset(self) -> None:
        """``NAME_reset``: zero state."""
        self.x = np.zeros_like(self.x)

    @staticmethod
    def _sum(terms, vars_):
        acc = None
        for coef, var, col in terms:
            p = coef * vars_[var][col]
            acc = p if acc is None else _F32(acc + p)
        return acc

    @staticmethod
    def _valid(v, bound_bits: int) -> bool:
        """Magnitude check on the bit patterns, as the C does (NaN never passes)."""
        return bool(np.all((np.asarray(v, np.float32).view(np.uint32) & 0x7FFFFFFF) <= bound_bits))

    def reject(self) -> tuple[np.ndarray, int]:
        """What the step does with an input its guard refuses: ``(u, status)`` (the shaped
        loop's twin, :mod:`host_sim.track`, guards its own inputs the same way)."""
        return _reject(self, self._fault_after, self._u_safe)

    def _clamp(self, v) -> tuple[np.ndarray, bool]:
        """``NAME_clamp``: each entry to its limits by the order keys (a NaN goes to a limit too)."""
        out = np.array(v, dtype=np.float32)
        clamped = False
        for i in range(len(out)):
            key = f32_key(out[i])
            if key > self._u_max_key[i]:
                out[i] = self._u_max[i]
                clamped = True
            elif key < self._u_min_key[i]:
                out[i] = self._u_min[i]
                clamped = True
        return out, clamped

    def step_status(self, e) -> tuple[np.ndarray, int]:
        """One step, bit for bit the C's ``NAME_step``.

        Parameters
        ----------
        e : array_like
            Velocity error (NE), rounded to float32.

        Returns
        -------
        u : numpy.ndarray
            float32 force (NU).
        status : int
            A :data:`STATUS` code.
        """
        e = np.asarray(e, dtype=np.float32)
        with np.errstate(all="ignore"):
            if not self._valid(e, self._max_error_bits):
                return _reject(self, self._fault_after, self._u_safe)
            self.bad_count = 0
            x = self.x
            vars_ = {"x": x, "e": e}
            nu = len(self._outputs)
            uc = np.empty(nu, dtype=np.float32)
            for i, terms in enumerate(self._outputs):
                acc = self._sum(terms, vars_)
                uc[i] = self._trim[i] if acc is None else _F32(acc + self._trim[i])
            u, saturated = self._clamp(uc)
            self.u_last = u.copy()
            xn = np.empty_like(x)
            for i, terms in enumerate(self._states):
                acc = self._sum(terms, vars_)
                if self.program.incremental:
                    xn[i] = x[i] if acc is None else _F32(x[i] + acc)
                else:
                    xn[i] = _F32(0.0) if acc is None else acc
            if saturated:
                for i in self._freeze:
                    xn[i] = x[i]
                if self._aw:
                    dx = np.array([_F32(xn[i] - x[i]) for i in range(len(xn))], dtype=np.float32)
                    for i, terms in self._aw:
                        xn[i] = _F32(xn[i] - self._sum(terms, {"dx": dx}))
            in_bound = not np.any((xn.view(np.uint32) & 0x7FFFFFFF) > self._x_bits)
            return _end_step(self, u, xn, in_bound, saturated)

    def set_output(self, u0, e0) -> int:
        """``NAME_set_output``: clamp the target, set the state, refuse one beyond the bound."""
        u0 = np.asarray(u0, dtype=np.float32)
        e0 = np.asarray(e0, dtype=np.float32)
        with np.errstate(all="ignore"):
            if not (self._valid(e0, self._max_error_bits) and self._valid(u0, self._max_output_bits)):
                return STATUS["INVALID_INPUT"]
            ut, clamped = self._clamp(u0)
            d = np.empty(len(u0), dtype=np.float32)
            for i, terms in enumerate(self._feed):
                base = _F32(ut[i] - self._trim[i])
                acc = self._sum(terms, {"e": e0})
                d[i] = base if acc is None else _F32(base - acc)
            x = np.empty_like(self.x)
            for i, terms in enumerate(self._setx):
                acc = self._sum(terms, {"d": d})
                x[i] = _F32(0.0) if acc is None else acc
            if np.any((x.view(np.uint32) & 0x7FFFFFFF) > self._x_bits):
                return STATUS["INVALID_INPUT"]
            self.x = x
        self.u_last = ut
        self.bad_count = 0
        return STATUS["SATURATED"] if clamped else STATUS["OK"]


@dataclass
class Float64Reference(_Steps):
    """The discrete design in float64: ``x+ = A x + B e``, ``u = C x + D e + trim``.

    With ``safety`` (and the realisation's coordinate map ``T``) it applies the
    same guard, saturation and anti-windup as the generated C.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    trim: np.ndarray
    safety: Safety | None = None
    T: np.ndarray | None = None  # x_input = T x_realisation (maps H, P, x_bound)
    _Q: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n = self.A.shape[0]
        T = np.eye(n) if self.T is None else np.asarray(self.T)
        self._Ti = np.linalg.inv(T)
        self._Q = T @ self.safety.Q @ self._Ti if self.safety is not None else np.zeros((n, n))
        self._P = T @ self.safety.P if self.safety is not None else np.linalg.pinv(self.C)
        self.init()

    @classmethod
    def from_generated(cls, code) -> "Float64Reference":
        """The float64 design of a :class:`pygen.codegen.render.GeneratedCode`, with its safety logic."""
        return cls(*code.manifest.controller.arrays(), np.asarray(code.manifest.trim.float64, float),
                   safety=code.safety, T=code.realisation.T)

    def init(self) -> None:
        """Zero state, last output the safe output (the trim without safety), no rejected inputs."""
        self.x = np.zeros(self.A.shape[0])
        self.u_last = np.array(self.safety.u_safe if self.safety is not None else self.trim, dtype=float)
        self.bad_count = 0

    def reset(self) -> None:
        """Zero state."""
        self.x = np.zeros(self.A.shape[0])

    def step_status(self, e) -> tuple[np.ndarray, int]:
        """One step in float64 with the C's guard, clamp and anti-windup.

        ``e`` is the velocity error (3, m/s); returns the total force (3, N) and a
        :data:`STATUS` code.
        """
        e = np.asarray(e, dtype=np.float64)
        s = self.safety
        if s is not None and not np.all(np.abs(e) <= s.max_error):
            return _reject(self, s.fault_after, np.asarray(s.u_safe, dtype=float))
        self.bad_count = 0
        uc = self.C @ self.x + self.D @ e + self.trim
        u = np.clip(uc, s.u_min, s.u_max) if s is not None else uc
        xn = self.A @ self.x + self.B @ e
        saturated = bool(np.any(u != uc))
        if saturated:
            xn = xn - self._Q @ (xn - self.x)
        self.u_last = u.copy()
        in_bound = s is None or bool(np.all(np.abs(self._Ti @ xn) <= s.x_bound))
        return _end_step(self, u, xn, in_bound, saturated)

    def set_output(self, u0, e0) -> int:
        """Set the state so that the output for input ``e0`` is ``u0`` (clamped to the limits).

        Returns a :data:`STATUS` code: ``INVALID_INPUT`` (state kept) when that
        state would leave its bound, ``SATURATED`` when ``u0`` was clamped.
        """
        u0, e0 = np.asarray(u0, float), np.asarray(e0, float)
        s = self.safety
        ut = np.clip(u0, s.u_min, s.u_max) if s is not None else u0
        x = self._P @ (ut - self.trim - self.D @ e0)
        if s is not None and not np.all(np.abs(self._Ti @ x) <= s.x_bound):
            return STATUS["INVALID_INPUT"]
        self.x = x
        self.u_last = ut.copy()
        self.bad_count = 0
        return STATUS["SATURATED"] if bool(np.any(ut != u0)) else STATUS["OK"]
