"""Q31 fixed-point scaling of the modal controller, with the bounds that justify it.

The integer step (``templates/controller_q31.c.j2``, twin
:mod:`host_sim.reference_q31`) works on these formats:

* input ``e``: int32, value ``e_q 2^-e_frac``, ``e_frac`` the largest with
  ``max_error 2^e_frac < 2^31`` (the input guard makes ``|e| <= max_error``);
* output ``u``: int32, value ``u_q 2^-u_frac``, from the largest force limit;
* state ``x_i``: int64, value ``X_i 2^-(32 + g_i)``. The high word of its stored
  word (``v_i``, value ``v_i 2^-g_i``, ``|v_i|`` at most :func:`view_limits`) is the 32-bit *view*
  that multiplies coefficients: a plain register on ARM, no shift. The low word
  keeps the increments, so a near-integrator mode (pole 1 - 2.4e-7 at 1 ms)
  still integrates an input of one ``e`` quantum exactly. A free state is stored
  as ``X_i + 2^31`` (``x_rest``, what ``NAME_reset`` writes), so its view is
  ``round(X_i / 2^32)``; a frozen state is stored as ``X_i`` and its view is the
  floor, whose mean error (half a quantum) a constant takes out of its update
  (:func:`view_bias`); its low word also reaches the outputs.

The wide states (the frozen ones: their range is set by the force span over a
small output gain) also enter the outputs through their low word
(:func:`refine_terms`): 16 more bits of the state than the 32-bit view, so
that an integrator holding a large steady value does not put the view's
quantum (1e-6 N) into the force.

Every sum (an output, a state increment, the two sums of the bumpless
``set_output``; built by :mod:`pygen.codegen.q31_sums`) is ``acc = sum m_j var_j + constant`` in int64 with one
accumulator scale ``2^-S``: each coefficient ``c_j`` becomes the int32
mantissa ``m_j = round(c_j 2^(S - f_j))`` (``f_j`` the variable's format) and
``S`` is the largest scale at which every mantissa fits int32 and
``sum |m_j| max|var_j| + |constant| <= 2^62``. Then ``acc`` is shifted (rounding
half up) into the destination format. So: products are 32 x 32 -> 64
(``SMULL``/``SMLAL``), no sum can exceed 2^62 (one bit of headroom below
int64), no view leaves int32 and no stored state exceeds 2^62 (2^63 - 2^32 for a free 1x1
state with a full 32-bit view, whose update contracts).

The bounds come from the realisation: every state of the modal form is in a
1x1 real block or a 2x2 rotation block of ``A = I + F``. A state's reachable
range under every input sequence the guard accepts (``|e_k| <= max_error``),
with the anti-windup's conditional integration (a frozen state keeps its
value), is bounded by

* 1x1 block ``x+ = a x + b.e + w``: ``|x| <= (sum|b| E + w) / (1 - |a|)``, an
  invariant interval whether or not the step freezes it (the leak bound);
* a frozen (integrator-like) 1x1 state also by the anti-windup
  (:func:`saturation_bounds`): it advances only in a step where no output
  saturates, so then ``|C_ki x_i| <= max|u_k - trim_k| + sum_{j != i} |C_kj| R_j
  + |D_k| E`` for every output ``k``, and one step past that is again an
  invariant. For the integral-action (disturbance) design this is 270x
  tighter than the leak bound (8 more bits for the view);
* 2x2 block (never frozen: anti-windup freezes only integrator-like modes):
  the l1 norm of its impulse response, ``sum_n |(A^n [B I])_i| [E; w]``,
  summed to ``N`` terms with the rigorous tail
  ``p / (1 - p) sum_{n<N} ||A^n [B I]||`` (``p = ||A^N||_2 < 1``);

evaluated with the *quantised* coefficients and ``w`` the worst rounding of
one step (view rounding through ``F``, final shift). The state bound used by
the step's corruption check is ``max(reach, set_output reach)`` times
``STATE_HEADROOM`` (1 + 2^-8, covering quantisation and rounding), checked on
the state's high word against a 7-significant-bit constant (two ARM
immediates); the formats are chosen from it. Stored states never leave that
bound (the step resets instead of keeping a state outside it, and
``set_output`` only produces states inside it by the same bounds), which is
the invariant every accumulator bound uses.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pygen.core.errors import BuildError
from pygen.codegen.float32 import f32_bits
from pygen.codegen.realise import Realisation
from pygen.codegen.safety import Safety
from pygen.codegen.q31_sums import (ACC_LIMIT, INT32_MAX, LOW_MAX, LOW_SHIFT, QSum, QTerm, low_offset, make_sum,
                                    mantissa, near_immediate, output_trim_q, refine_terms, round_shift, view_bias)

__all__ = [
    "ACC_LIMIT",
    "LOW_MAX",
    "LOW_SHIFT",
    "STATE_LIMIT",
    "FREE_STATE_REST",
    "FREE_VIEW_LIMIT",
    "view_limits",
    "VIEW_SHIFT",
    "low_offset",
    "near_immediate",
    "refine_terms",
    "output_trim_q",
    "view_bias",
    "VIEW_LIMIT",
    "INT32_MAX",
    "QTerm",
    "QSum",
    "Q31Program",
    "q31_program",
    "block_structure",
    "reach_bounds",
    "saturation_bounds",
    "quantised_realisation",
]

VIEW_SHIFT = 32  # view v_i = X_i >> 32, the high word
VIEW_LIMIT = 2**30 - 1  # a frozen or 2x2-block state's view stays at or below this (so |X_i| < 2^62)
FREE_VIEW_LIMIT = 2**31 - 1  # a free 1x1 state's view: its update contracts, so |X_i| < 2^63 is enough
STATE_LIMIT = VIEW_LIMIT * 2**VIEW_SHIFT  # |X_i| <= this keeps |view| <= VIEW_LIMIT
FREE_STATE_REST = 2**31  # a free state's stored word is X + 2^31: its high word is round(X / 2^32)
STATE_HEADROOM = 1.0 + 2.0**-8  # x_bound = this x the exact-arithmetic reach (covers quantisation and rounding)
_TAIL_TERMS = 20000
MAX_IO_FRAC = 100  # e and u formats: NAME_q_from_bits / NAME_f32_from_q need 0 <= frac and a normal float


@dataclass(frozen=True)
class Q31Program:
    """Everything the q31 templates and the integer twin need (plain data)."""

    e_frac: int
    u_frac: int
    view_frac: tuple[int, ...]  # g_i: view v_i has value v_i 2^-g_i; state X_i is at 2^-(32 + g_i)
    d_frac: tuple[int, ...]  # set_output residual formats
    outputs: tuple[QSum, ...]
    states: tuple[QSum, ...]
    feedthrough: tuple[QSum, ...]  # set_output: d_i = u0_i - trim_i - D e0
    set_state: tuple[QSum, ...]  # set_output: X = P d
    freeze: tuple[int, ...]
    max_error_q: int
    max_error_bits: int  # float32 bits of max_error (the float API's guard)
    u_min_q: tuple[int, ...]
    u_max_q: tuple[int, ...]
    u_safe_q: tuple[int, ...]
    u_abs_bits: int  # float32 bits of the largest |u0| set_output converts (inside the u format)
    x_bound_q: tuple[int, ...]  # int64 bound on |X_i| the proof needs (reach, rounded)
    bound_hi: tuple[int, ...]  # the step resets when the high word of X_i leaves [-B-1, B]
    view_bound: tuple[int, ...]  # max |v_i|
    d_bound_q: tuple[int, ...]
    reach: tuple[float, ...]  # proven reachable |x_i| under the accepted inputs (quantised step)
    set_reach: tuple[float, ...]  # largest |x_i| set_output can produce
    x_bound: tuple[float, ...]
    blocks: tuple[tuple[int, ...], ...]
    proof: dict[str, Any] = field(default_factory=dict)
    x_rest: tuple[int, ...] = ()  # the stored word of a zero state (X_i is stored as X_i + x_rest_i)
    view_limit: tuple[int, ...] = ()  # max |view| per state (VIEW_LIMIT or FREE_VIEW_LIMIT)

    @property
    def state_frac(self) -> tuple[int, ...]:
        """Fraction bits of each state word (its view's plus :data:`VIEW_SHIFT`)."""
        return tuple(VIEW_SHIFT + g for g in self.view_frac)



def _up_to_float32(v: float) -> float:
    """The smallest float32 value >= ``v`` (as a float64)."""
    f = np.float32(v)
    if float(f) < v:
        f = np.nextafter(f, np.float32(np.inf))
    return float(f)

def view_limits(blocks, freeze, F: np.ndarray, B: np.ndarray, e_frac: int, max_error_q: int,
                x_bound: np.ndarray) -> tuple[int, ...]:
    """Each state's view limit: :data:`FREE_VIEW_LIMIT` for a free 1x1 state, whose update
    ``x+ = (1 + f) x + b e + r`` keeps ``|x+| <= max(|x|, leak bound)`` (so it cannot leave the
    stored bound, below 2^63, whatever its view), when its increment still fits one unshifted
    accumulator with such a view (every mantissa int32, the sum's bound 2^62, estimated with
    the bound check's 7-bit rounding); :data:`VIEW_LIMIT` for the others (a frozen state grows
    by ``b e`` from anywhere under its bound; a 2x2 block can grow transiently)."""
    lim = [VIEW_LIMIT] * len(F)
    for blk in blocks:
        i = blk[0]
        if len(blk) != 1 or i in freeze:
            continue
        g = _frac_for(float(x_bound[i]), (FREE_VIEW_LIMIT - 3) * (1.0 - 2.0**-6))
        view_bound = float(x_bound[i]) * 2.0**g * (1.0 + 2.0**-6) + 2.0
        mants = [abs(F[i, i]) * 2.0**32] + [abs(b) * 2.0 ** (32 + g - e_frac) for b in B[i] if b != 0.0]
        bound = mants[0] * view_bound + sum(mants[1:]) * max_error_q
        if max(mants) <= INT32_MAX - 1 and bound <= ACC_LIMIT * (1.0 - 2.0**-10):
            lim[i] = FREE_VIEW_LIMIT
    return tuple(lim)


def block_structure(F: np.ndarray) -> tuple[tuple[int, ...], ...]:
    """The 1x1 and 2x2 diagonal blocks of a modal ``F``; :class:`BuildError` if it is not block diagonal."""
    n = len(F)
    blocks = []
    j = 0
    while j < n:
        width = 2 if j + 1 < n and (F[j, j + 1] != 0.0 or F[j + 1, j] != 0.0) else 1
        blocks.append(tuple(range(j, j + width)))
        j += width
    mask = np.zeros_like(F, dtype=bool)
    for b in blocks:
        mask[np.ix_(b, b)] = True
    if np.any(F[~mask] != 0.0):
        raise BuildError("q31 arithmetic needs a block-diagonal modal realisation")
    return tuple(blocks)


def _frac_for(bound: float, limit: float) -> int:
    """Largest f with ``bound 2^f <= limit``."""
    if not (bound > 0 and math.isfinite(bound)):
        raise BuildError(f"q31 arithmetic: cannot scale a range of {bound!r}")
    f = math.floor(math.log2(limit / bound))
    while bound * 2.0**f > limit:
        f -= 1
    while bound * 2.0 ** (f + 1) <= limit:
        f += 1
    return f


def _seven_bits(n: int) -> int:
    """The smallest integer >= n with at most 7 significant bits."""
    drop = max(0, n.bit_length() - 7)
    return -(-n >> drop) << drop


def quantised_realisation(prog: Q31Program, nx: int, ne: int, nu: int) -> dict[str, np.ndarray]:
    """The coefficients the integer step actually uses, as float64 matrices F, B, C, D."""
    F, B, C, D = np.zeros((nx, nx)), np.zeros((nx, ne)), np.zeros((nu, nx)), np.zeros((nu, ne))
    for s in prog.states:
        for t in s.terms:
            if t.var == "w":
                continue  # a refinement of the view term's own coefficient
            f = prog.view_frac[t.index] if t.var == "v" else prog.e_frac
            (F if t.var == "v" else B)[s.index, t.index] = math.ldexp(t.mantissa, -(s.scale - f))
    for s in prog.outputs:
        for t in s.terms:
            if t.var == "w":
                continue
            f = prog.view_frac[t.index] if t.var == "v" else prog.e_frac
            (C if t.var == "v" else D)[s.index, t.index] = math.ldexp(t.mantissa, -(s.scale - f))
    return {"F": F, "B": B, "C": C, "D": D}


def reach_bounds(F: np.ndarray, B: np.ndarray, blocks, freeze, e_bound: float, w: np.ndarray) -> np.ndarray:
    """Largest |x_i| reachable from x = 0 under ``x+ = x + F x + B e + r`` (``|e_k| <= e_bound``,
    ``|r_i| <= w_i``), states of ``freeze`` optionally held each step (see the module docstring)."""
    n = len(F)
    reach = np.zeros(n)
    for blk in blocks:
        idx = list(blk)
        A = np.eye(len(idx)) + F[np.ix_(idx, idx)]
        Bb = B[idx, :]
        drive = np.abs(Bb).sum(axis=1) * e_bound + w[idx]
        if len(idx) == 1:
            a = abs(A[0, 0])
            if a >= 1.0:
                raise BuildError(f"q31 arithmetic: state {idx[0]} has |pole| {A[0, 0]:.17g} >= 1; its range is unbounded")
            reach[idx[0]] = drive[0] / (1.0 - a)
            continue
        if any(i in freeze for i in idx):
            raise BuildError("q31 arithmetic: anti-windup freezes part of a 2x2 modal block")
        G = np.hstack([Bb, np.diag(w[idx])])
        amp = np.concatenate([np.full(Bb.shape[1], e_bound), np.ones(len(idx))])
        total = np.zeros(len(idx))
        norms = 0.0
        P = np.eye(len(idx))
        for _n in range(_TAIL_TERMS):
            R = P @ G
            total += np.abs(R) @ amp
            norms += float(np.abs(R).sum(axis=0) @ amp)
            P = A @ P
        p = float(np.linalg.norm(P, 2))
        if p >= 1.0:
            raise BuildError(f"q31 arithmetic: states {idx} do not decay fast enough to be bounded")
        reach[idx] = total + p / (1.0 - p) * norms
    return reach


def saturation_bounds(reach: np.ndarray, F: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                      trim: np.ndarray, u_lo: np.ndarray, u_hi: np.ndarray, blocks, freeze,
                      e_bound: float, w: np.ndarray, view_q: np.ndarray, out_round: float) -> np.ndarray:
    """Tighter ranges for the frozen (integrator-like) 1x1 states, from the anti-windup.

    A frozen state ``i`` advances only in a step where no output saturates, so in that step
    every output ``k`` has ``u_lo_k <= C_k v + D_k e + trim_k <= u_hi_k`` (up to the output
    rounding ``out_round``). With every other state inside its bound this gives
    ``|x^_i| <= V_i = (max|u_k - trim_k| + sum_{j != i} |C_kj| (R_j + q_j/2) + |D_k| E) / |C_ki|``
    for its view ``x^_i``, and after the step ``|x_i+| <= |1 + f_i| V_i + q_i/2 + |b_i| E + w_i``.
    A frozen step leaves ``x_i`` as it was. So ``min(R_i, that)`` is again an invariant bound
    (every bound it uses is one), iterated to a fixed point. ``reach`` holds the leak bounds
    of :func:`reach_bounds`; ``view_q`` is each view's quantum (0 for exact arithmetic).
    """
    reach = np.array(reach, dtype=float)
    single = [blk[0] for blk in blocks if len(blk) == 1 and blk[0] in freeze]
    span = np.maximum(np.abs(u_hi + out_round - trim), np.abs(u_lo - out_round - trim))
    for _sweep in range(50):
        changed = False
        for i in single:
            best = reach[i]
            for k in range(C.shape[0]):
                if C[k, i] == 0.0:
                    continue
                rest = sum(abs(C[k, j]) * (reach[j] + 0.5 * view_q[j]) for j in range(len(reach)) if j != i)
                V = (span[k] + rest + np.abs(D[k]).sum() * e_bound) / abs(C[k, i])
                bound = abs(1.0 + F[i, i]) * V + 0.5 * view_q[i] + np.abs(B[i]).sum() * e_bound + w[i]
                best = min(best, bound)
            if best < reach[i] * (1.0 - 1e-12):
                reach[i] = best
                changed = True
        if not changed:
            break
    return reach


# Long: not one job (formats, sums, set_output, proof); its split waits for the q31 MISRA edits in flight.
def q31_program(r: Realisation, safety: Safety) -> Q31Program:
    """Formats, mantissas and the overflow argument for the integer step of ``r``."""
    if r.kind != "modal":
        raise BuildError(f"q31 arithmetic needs realisation 'modal', got {r.kind!r}")
    if safety.unstable:
        raise BuildError("q31 arithmetic needs a stable controller: an unstable or marginal mode has no bounded range")
    if not (np.all(np.isfinite(safety.u_min)) and np.all(np.isfinite(safety.u_max))):
        raise BuildError("q31 arithmetic needs finite output limits: the output format comes from them")
    if safety.anti_windup != "none" and not safety.freeze and np.any(safety.Q):
        raise BuildError("q31 arithmetic supports anti-windup by freezing modal states only")
    n, ne = r.B.shape
    nu = r.C.shape[0]
    blocks = block_structure(r.F)
    freeze = tuple(safety.freeze)
    E = float(np.float32(safety.max_error))  # the largest |e| the float guard accepts
    e_frac = _frac_for(E, INT32_MAX - 1)
    max_error_q = mantissa(E, e_frac)  # what NAME_q_from_bits makes of it
    max_error_bits = f32_bits(E)
    u_abs = float(max(np.max(np.abs(safety.u_min)), np.max(np.abs(safety.u_max))))
    u_frac = _frac_for(u_abs, INT32_MAX)
    for what, frac, value in (("input guard |e| <=", e_frac, E), ("force limit |u| <=", u_frac, u_abs)):
        if not 0 <= frac <= MAX_IO_FRAC:  # the C's bit-level conversions take 0 .. MAX_IO_FRAC
            raise BuildError(f"q31 arithmetic: {what} {value:g} leaves {frac} fraction bits in an int32 "
                             f"(0 to {MAX_IO_FRAC} supported); use arithmetic float32")
    u_min_q = tuple(int(math.ceil(math.ldexp(v, u_frac))) for v in safety.u_min)
    u_max_q = tuple(int(math.floor(math.ldexp(v, u_frac))) for v in safety.u_max)
    u_safe_q = tuple(min(max(mantissa(v, u_frac), lo), hi) for v, lo, hi in zip(safety.u_safe, u_min_q, u_max_q))
    u_abs_f32 = np.float32(u_abs)
    if float(u_abs_f32) > u_abs:
        u_abs_f32 = np.nextafter(u_abs_f32, np.float32(0))
    u_abs_bits = f32_bits(float(u_abs_f32))
    u_q_bound = max(max(abs(v) for v in u_min_q), max(abs(v) for v in u_max_q))

    # set_output: d = u0 - trim - D e0 with u0 inside the limits, then x = P d
    dmax = np.maximum(np.abs(safety.u_min - r.trim), np.abs(safety.u_max - r.trim)) + np.abs(r.D).sum(axis=1) * E
    set_reach = np.abs(safety.P) @ dmax
    # first pass: exact coefficients, no rounding, to size the formats
    reach0 = reach_bounds(r.F, r.B, blocks, freeze, E, np.zeros(n))
    reach0 = saturation_bounds(reach0, r.F, r.B, r.C, r.D, r.trim, safety.u_min, safety.u_max, blocks, freeze,
                               E, np.zeros(n), np.zeros(n), 0.0)
    # set_output's residual sums are bounded by |u0| + |trim| + |D| E (below): size the states for that
    d_range = u_abs + np.abs(r.trim) + np.abs(r.D).sum(axis=1) * E
    x_bound = STATE_HEADROOM * np.maximum(reach0, np.abs(safety.P) @ d_range)
    x_bound = np.where(x_bound > 0, x_bound, 1.0)
    # rounded up to float32 precision: the reach comes out of LAPACK a few ulps apart under different
    # BLAS kernels, and the proof's integer bounds (x_bound_q) must not follow those last bits
    x_bound = np.array([_up_to_float32(float(b)) for b in x_bound])
    # the step checks the high word of a state: |x| is kept inside [-(B+1) 2^32, (B+1) 2^32 - 1]
    view_limit = view_limits(blocks, freeze, r.F, r.B, e_frac, max_error_q, x_bound)
    view_frac = tuple(_frac_for(float(b), (lim - 3) * (1.0 - 2.0**-6)) for b, lim in zip(x_bound, view_limit))
    x_bound_q = tuple(int(math.floor(math.ldexp(float(b), VIEW_SHIFT + g))) for b, g in zip(x_bound, view_frac))
    # C = B + 1 rounded up to 7 significant bits, so C and 2C are ARM / Thumb-2 immediates
    # a free state is stored half a view quantum up, so that its high word is its rounded view
    x_rest = tuple(0 if i in freeze else FREE_STATE_REST for i in range(n))
    bound_hi = tuple(_seven_bits(((xb + rest + 1) >> 32) + 1) - 1 for xb, rest in zip(x_bound_q, x_rest))
    stored_max = tuple((bh + 1) << 32 for bh in bound_hi)
    if any(m > lim * 2**VIEW_SHIFT for m, lim in zip(stored_max, view_limit)):
        raise BuildError("q31 arithmetic: a state bound leaves no room for its view")
    view_bound = tuple((m + 2 ** (VIEW_SHIFT - 1)) >> VIEW_SHIFT for m in stored_max)
    if any(v > lim for v, lim in zip(view_bound, view_limit)):
        raise BuildError("q31 arithmetic: a state view exceeds its bound")

    def var(kind: str, i: int):
        if kind == "v":
            return view_frac[i], view_bound[i]
        return e_frac, max_error_q

    outputs = []
    for i in range(nu):
        coefs = [("v", j, float(r.C[i, j]), *var("v", j)) for j in range(n)]
        coefs += [("e", k, float(r.D[i, k]), *var("e", k)) for k in range(ne)]
        outputs.append(make_sum("u", i, coefs, float(r.trim[i]), u_frac, f"output {i}", min_scale=u_frac,
                                 refine=freeze))
    states = []
    for i in range(n):
        coefs = [("v", j, float(r.F[i, j]), *var("v", j)) for j in range(n)]
        coefs += [("e", k, float(r.B[i, k]), *var("e", k)) for k in range(ne)]
        states.append(make_sum("x", i, coefs, 0.0, VIEW_SHIFT + view_frac[i], f"state {i}", exact_within=4,
                                unbias=i in freeze))
    # the residual's accumulator bound is d_range (looser than dmax); size d from it
    d_frac = tuple(_frac_for(float(b), 2.0**30) for b in d_range)
    feed = []
    d_bound_q = []
    for i in range(nu):
        coefs = [("u", i, 1.0, u_frac, u_q_bound)]
        coefs += [("e", k, -float(r.D[i, k]), e_frac, max_error_q) for k in range(ne)]
        s = make_sum("d", i, coefs, -float(r.trim[i]), d_frac[i], f"set_output residual {i}")
        feed.append(s)
        d_bound_q.append(round_shift(s.bound, s.shift) if s.shift > 0 else s.bound << -s.shift)
        if d_bound_q[-1] > INT32_MAX:
            raise BuildError(f"q31 arithmetic: set_output residual {i} does not fit int32")
    setx = []
    for j in range(n):
        coefs = [("d", i, float(safety.P[j, i]), d_frac[i], d_bound_q[i]) for i in range(nu)]
        s = make_sum("xset", j, coefs, 0.0, VIEW_SHIFT + view_frac[j], f"set_output state {j}",
                     result_limit=view_limit[j] << VIEW_SHIFT)
        reach_q = round_shift(s.bound, s.shift) if s.shift > 0 else s.bound << -s.shift
        if reach_q > x_bound_q[j]:
            raise BuildError(f"q31 arithmetic: set_output could leave the bound of state {j}")
        setx.append(s)

    # second pass, the proof: the quantised step with its worst rounding stays inside x_bound
    nxq = quantised_realisation(
        Q31Program(e_frac, u_frac, view_frac, d_frac, tuple(outputs), tuple(states), (), (), freeze,
                   max_error_q, max_error_bits, u_min_q, u_max_q, u_safe_q, u_abs_bits, x_bound_q, bound_hi, view_bound, tuple(d_bound_q),
                   (), (), (), blocks), n, ne, nu)
    half_view = np.array([math.ldexp(0.5, -g) for g in view_frac])
    # a floor view is up to one quantum below its state (half a quantum either way once unbiased)
    w = np.abs(nxq["F"]) @ (2.0 * half_view)
    for s in states:  # final rounding shift: at most half a state quantum (or none for left shifts)
        if s.shift > 0:
            w[s.index] += math.ldexp(0.5, -(VIEW_SHIFT + view_frac[s.index]))
    e_max = math.ldexp(max_error_q, -e_frac)
    leak = reach_bounds(nxq["F"], nxq["B"], blocks, freeze, e_max, w)
    # the constant without the low-word offset; a refined view is within one quantum of its state
    trim_q = np.array([math.ldexp(output_trim_q(s), -s.scale) for s in outputs])
    u_lo = np.array([math.ldexp(v, -u_frac) for v in u_min_q])
    u_hi = np.array([math.ldexp(v, -u_frac) for v in u_max_q])
    reach = saturation_bounds(leak, nxq["F"], nxq["B"], nxq["C"], nxq["D"], trim_q, u_lo, u_hi, blocks, freeze,
                              e_max, w, 4.0 * half_view, math.ldexp(0.5, -u_frac))
    x_bound_real = np.array([math.ldexp(xb, -(VIEW_SHIFT + g)) for xb, g in zip(x_bound_q, view_frac)])
    if np.any(reach > x_bound_real):
        bad = int(np.argmax(reach / x_bound_real))
        raise BuildError(f"q31 arithmetic: state {bad} can reach {reach[bad]:.6g} beyond its bound {x_bound_real[bad]:.6g}")
    proof = {
        "acc_limit": "2^62",
        "state_headroom": STATE_HEADROOM,
        "input_bound": E,
        "rounding_per_step": [float(v) for v in w],
        "leak_reach": [float(v) for v in leak],
        "reach_from": ["anti-windup: advances only while no output saturates" if r < lk else
                       ("1x1 block: (sum|b| E + w) / (1 - |a|)" if len(next(b for b in blocks if i in b)) == 1
                        else "2x2 block: l1 norm of the impulse response")
                       for i, (r, lk) in enumerate(zip(reach, leak))],
        "argument": "states stay within x_bound (checked before storing); every sum's bound is "
                    "sum |mantissa| * max|var| + |constant| <= 2^62 with |view| <= view_limit and |e_q| <= max_error_q; "
                    "a free 1x1 state (view up to 2^31 - 1) contracts: |x+| <= max(|x|, its leak bound <= x_bound), "
                    "so x + increment stays inside its stored bound (< 2^63); every other stored state is below 2^62",
        "view_limit": list(view_limit),
    }
    return Q31Program(
        e_frac=e_frac, u_frac=u_frac, view_frac=view_frac, d_frac=d_frac,
        outputs=tuple(outputs), states=tuple(states), feedthrough=tuple(feed), set_state=tuple(setx),
        freeze=freeze, max_error_q=max_error_q, max_error_bits=max_error_bits, u_min_q=u_min_q, u_max_q=u_max_q, u_safe_q=u_safe_q, u_abs_bits=u_abs_bits,
        x_bound_q=x_bound_q, bound_hi=bound_hi, view_bound=view_bound, d_bound_q=tuple(d_bound_q),
        reach=tuple(float(v) for v in reach), set_reach=tuple(float(v) for v in set_reach),
        x_bound=tuple(float(v) for v in x_bound_real), blocks=blocks, proof=proof, x_rest=x_rest, view_limit=view_limit,
    )
