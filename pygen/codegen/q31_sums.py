"""One int64 accumulator sum of the q31 step: its mantissas, scale, constant and bound.

Every sum of :mod:`pygen.codegen.q31` (an output, a state increment, the two sums of the
bumpless ``set_output``) is ``acc = sum m_j var_j + constant`` in int64 at one scale
``2^-S``: each coefficient ``c_j`` becomes the int32 mantissa ``m_j = round(c_j 2^(S - f_j))``
(``f_j`` the variable's format) and ``S`` is the largest scale at which every mantissa fits
int32 and ``sum |m_j| max|var_j| + |constant| <= 2^62``; then ``acc`` is shifted (rounding
half up) into the destination format. Here too: the low-word terms of the wide states, the
constant that unbiases the floor views, and the choice of constants that are ARM immediates.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from pygen.core.errors import BuildError

__all__ = [
    "ACC_LIMIT", "INT32_MAX", "LOW_MAX", "LOW_SHIFT", "QTerm", "QSum", "mantissa", "round_shift",
    "low_offset", "refine_terms", "near_immediate", "view_bias", "make_sum", "output_trim_q",
]

INT32_MAX = 2**31 - 1
ACC_LIMIT = 2**62  # every int64 accumulator and state magnitude stays at or below this
LOW_SHIFT = 16  # low-word term: w = (low word) >> 16, coefficient round(m / 2^16)
LOW_MAX = 2**16 - 1  # 0 <= w <= LOW_MAX


@dataclass(frozen=True)
class QTerm:
    """One product ``mantissa * var[index]`` of a sum."""

    var: str  # "v" state view, "w" its low-word term, "e" input, "u" set_output target, "d" set_output residual
    index: int
    mantissa: int
    value: float  # the float64 coefficient it stands for


@dataclass(frozen=True)
class QSum:
    """``acc = sum(terms) + constant`` at scale ``2^-scale``; then ``acc`` shifted by ``shift``
    (right with rounding when positive, left when negative) into the destination format."""

    target: str  # "u", "x", "d" or "xset"
    index: int
    scale: int
    terms: tuple[QTerm, ...]
    constant: int
    bound: int  # proven max |acc| (and of every partial sum)
    shift: int


def mantissa(c: float, exponent: int) -> int:
    """``round(c 2^exponent)`` (half away from zero), exact for the float64 ``c``."""
    scaled = math.ldexp(abs(c), exponent)
    m = math.floor(scaled + 0.5)
    return -m if c < 0 else m


def round_shift(value: int, shift: int) -> int:
    """The C's ``(acc + 2^(k-1)) >> k`` for k > 0, ``acc * 2^-k`` for k < 0 (Python ints)."""
    if shift > 0:
        return (value + (1 << (shift - 1))) >> shift
    return value << -shift


def low_offset(a: int) -> int:
    """The constant a low-word term of mantissa ``a`` needs: ``round(a / 2)``, the mean of the
    bits below ``w`` (``w`` is a floor)."""
    return mantissa(0.5 * a, 0)


def refine_terms(mants, live, refine) -> tuple[tuple[QTerm, ...], int]:
    """Low-word terms for the state views of ``refine`` in one sum, and the constant they need.

    A view ``v = X >> 32`` drops ``rho = X - v 2^32`` (``0 <= rho < 2^32``, the low word),
    which multiplied by the view's mantissa ``m`` is ``m rho / 2^32``. The C forms
    ``w = (uint32_t)X >> 16 = floor(rho / 2^16)`` (0..LOW_MAX) and adds ``a w`` with
    ``a = round(m / 2^16)``; the constant takes :func:`low_offset` (``a / 2``, the mean of what
    the floor drops). What is left of ``m rho / 2^32`` is at most ``|a| / 2 + 2^15`` accumulator
    units, against ``|m|`` for the view alone: 16 more bits of the state reach the sum.
    """
    low = []
    offset = 0
    for m, (var, i, _v, _f, _b) in zip(mants, live):
        if var == "v" and i in refine:
            a = mantissa(float(m), -LOW_SHIFT)
            if a:
                low.append(QTerm("w", i, a, 0.0))
                offset += low_offset(a)
    return tuple(low), offset


def near_immediate(n: int, tolerance: int) -> int:
    """The value nearest ``n`` within ``tolerance`` that is an ARM (and Thumb-2) immediate, an
    8-bit number shifted left by an even amount (``n`` itself when there is none): adding it to
    an int64 accumulator is two instructions, without a literal-pool load."""
    mag = abs(n)
    cands = {min(max(((mag >> shift) + d), 0), 255) << shift for shift in range(0, 32, 2) for d in (0, 1)}
    fits = [c for c in cands if abs(c - mag) <= tolerance]
    if not fits:
        return n
    best = min(fits, key=lambda c: (abs(c - mag), c))
    return best if n > 0 else -best


def view_bias(mants, live) -> int:
    """The constant that takes the floor views' mean error out of a sum: ``round(m / 2)`` per view
    term (a view is ``X / 2^32`` less ``rho / 2^32``, on average half a quantum)."""
    return sum(mantissa(0.5 * m, 0) for m, (var, *_rest) in zip(mants, live) if var == "v")


def make_sum(target: str, index: int, coefs, constant: float, dest_frac: int, name: str,
              min_scale: int | None = None, exact_within: int = 0, refine: tuple[int, ...] = (),
              unbias: bool = False, result_limit: int = ACC_LIMIT) -> QSum:
    """Choose the accumulator scale of one sum (see the module docstring).

    ``coefs`` is a list of (var, index, value, var_frac, var_bound) with var_bound
    the largest |var| in its integer format. With ``exact_within`` > 0 the
    destination's own scale is used (no shift, no rounding) when that costs at
    most ``exact_within`` bits of coefficient precision. Each state of ``refine`` also gets
    its low-word term (:func:`refine_terms`); with ``unbias`` the constant also takes
    :func:`view_bias` (the update of a frozen state). A left-shifted result stays within
    ``result_limit`` (a state ``set_output`` writes may use its whole stored range).
    """
    live = [c for c in coefs if c[2] != 0.0]
    if live:
        hi = min(math.floor(math.log2(INT32_MAX / abs(v))) + f for _var, _i, v, f, _b in live)
    else:
        hi = dest_frac
    for scale in range(hi + 1, hi - 200, -1):
        if exact_within and dest_frac < scale <= dest_frac + exact_within + 1:
            continue
        mants = [mantissa(v, scale - f) for _var, _i, v, f, _b in live]
        if any(abs(m) > INT32_MAX for m in mants):
            continue
        if live and not any(mants):
            break  # every coefficient rounds to zero: no scale below fits either
        const_q = mantissa(constant, scale) if constant else 0
        low, offset = refine_terms(mants, live, refine)
        bias = view_bias(mants, live) if unbias else 0
        const_q += offset + bias
        # a constant (with the shift's rounding) that is an ARM immediate costs no literal load:
        # an output's may move by 1/256 of its quantum, a frozen update's bias by 1/64 of itself
        rounding = 1 << (scale - dest_frac - 1) if scale > dest_frac else 0
        tolerance = (1 << (scale - dest_frac - 8) if scale - dest_frac >= 8 else 0) if target == "u" else abs(bias) >> 6
        const_q = near_immediate(const_q + rounding, tolerance) - rounding
        bound = sum(abs(m) * b for m, (_v, _i, _c, _f, b) in zip(mants, live)) + abs(const_q)
        bound += sum(abs(t.mantissa) * LOW_MAX for t in low)
        if bound > ACC_LIMIT:
            continue
        if min_scale is not None and scale < min_scale:
            break
        shift = scale - dest_frac
        if shift < 0 and (bound << -shift) > result_limit:
            continue
        terms = tuple(QTerm(var, i, m, float(v)) for m, (var, i, v, _f, _b) in zip(mants, live)) + low
        return QSum(target, index, scale, terms, const_q, bound, shift)
    raise BuildError(f"q31 arithmetic: no accumulator scale fits {name} in 64 bits")


def output_trim_q(s: QSum) -> int:
    """An output sum's constant without its low-word offsets: the trim at the sum's scale."""
    return s.constant - sum(low_offset(t.mantissa) for t in s.terms if t.var == "w")
