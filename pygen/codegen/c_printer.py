"""Every piece of C syntax the float32 generator prints from Python.

The templates lay out the file; the text of each literal, symbol, sum and
statement they drop into it is formed here, so a change of C spelling (a
suffix, a sign, a spacing) is made once. A float literal (:func:`float_literal`)
round-trips float32 exactly.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from pygen.codegen.float32 import CoefficientError, f32_hex
from pygen.codegen.program import StepProgram
from pygen.codegen.realise import Term

__all__ = [
    "StepStatements",
    "float_literal",
    "float_literals",
    "bits_literal",
    "symbol",
    "macro",
    "signed_sum",
    "horner",
    "sum_expr",
    "step_statements",
]

_ZERO = "0.0f"


def float_literal(value: float) -> str:
    """A C99 ``float`` literal of ``value`` rounded to float32, exact on parsing.

    Nine significant digits always identify a float32 uniquely; the shortest
    representation that still round-trips is used when it is shorter.

    Parameters
    ----------
    value : float
        Any number float32 holds as a finite value.

    Returns
    -------
    str
        E.g. ``"0.5f"``, ``"-2.5e-05f"``, ``"-0.0f"``; parsing it gives back the float32 value exactly.

    Raises
    ------
    CoefficientError
        When ``value`` is not finite once rounded to float32.
    """
    value = float(value)
    f = np.float32(value)
    if not np.isfinite(f):
        raise CoefficientError(f"cannot emit coefficient {value!r}: it is not finite in float32")
    if f == 0:
        return "-0.0f" if math.copysign(1.0, float(f)) < 0 else "0.0f"
    text = np.format_float_scientific(f, unique=True, trim="0", exp_digits=2)
    mantissa, exponent = text.split("e")
    exp = int(exponent)
    if -4 <= exp < 8:
        text = np.format_float_positional(f, unique=True, trim="0")
        if text.endswith("."):
            text += "0"
    else:
        if mantissa.endswith("."):
            mantissa += "0"
        text = f"{mantissa}e{exp}"
    assert np.float32(float(text)) == f
    return text + "f"


def float_literals(values: Iterable[float]) -> list[str]:
    """:func:`float_literal` of every entry of ``values``, in order.

    Parameters
    ----------
    values : iterable of float

    Returns
    -------
    list of str
    """
    return [float_literal(v) for v in values]


def bits_literal(value: float) -> str:
    """The float32 bit pattern of ``value`` as an unsigned C literal, e.g. ``0x3f800000u``.

    Parameters
    ----------
    value : float

    Returns
    -------
    str
    """
    return f32_hex(value) + "u"


def symbol(name: str, key: str) -> str:
    """The C symbol ``name_key`` of controller ``name`` (e.g. ``hinf_trim``).

    Parameters
    ----------
    name : str
        The controller name.
    key : str
        The symbol's own part.

    Returns
    -------
    str
    """
    return f"{name}_{key}"


def macro(name: str, key: str) -> str:
    """The C macro ``NAME_KEY`` of controller ``name`` (e.g. ``HINF_NX``).

    Parameters
    ----------
    name : str
        The controller name (upper-cased here).
    key : str
        The macro's own part, already upper case.

    Returns
    -------
    str
    """
    return f"{name.upper()}_{key}"


def signed_sum(parts: Iterable[tuple[bool, str]]) -> str:
    """``a - b + c`` from ``(negative, magnitude text)`` pairs, left to right.

    Parameters
    ----------
    parts : iterable of (bool, str)
        Each term's sign (True: negative) and its text without the sign.

    Returns
    -------
    str
        The first term carries a bare ``-``, later ones `` - `` or `` + ``; no
        terms give ``""`` (the caller decides what an empty sum is).
    """
    out: list[str] = []
    for negative, text in parts:
        if not out:
            out.append(("-" if negative else "") + text)
        else:
            out.append(("- " if negative else "+ ") + text)
    return " ".join(out)


def horner(var: str, coefs: Sequence[float]) -> str:
    """A polynomial in ``var`` in Horner form, every coefficient a float32 literal.

    Parameters
    ----------
    var : str
        The C variable.
    coefs : sequence of float
        Coefficients, constant term first (at least one).

    Returns
    -------
    str
        ``(c0 + (var * (c1 + (var * c2))))`` for three coefficients; one gives ``c0``.
    """
    expr = float_literal(coefs[-1])
    for c in reversed(coefs[:-1]):
        expr = f"({float_literal(c)} + ({var} * {expr}))"
    return expr


def sum_expr(terms: Sequence[Term], tables: Mapping[str, np.ndarray], rename: Mapping[str, str] | None = None) -> str:
    """The C sum of ``terms``: ``c0 * x[0] + c1 * e[2] ...``, coefficients as literals.

    Parameters
    ----------
    terms : sequence of Term
        The products in evaluation order.
    tables : mapping
        Table name -> float64 matrix the coefficients are read from.
    rename : mapping, optional
        C name of a term variable where it differs (``{"e": "e0"}``).

    Returns
    -------
    str
        The expression; ``""`` for no terms.
    """
    def part(t: Term) -> tuple[bool, str]:
        lit = float_literal(tables[t.table][t.row, t.col])
        var = (rename or {}).get(t.var, t.var)
        return lit.startswith("-"), f"{lit.lstrip('-')} * {var}[{t.col}]"

    return signed_sum(part(t) for t in terms)


@dataclass(frozen=True)
class StepStatements:
    """The straight-line statements of the step and of ``NAME_set_output``, one C line each."""

    outputs: list[str]  # uc[i] = C x + D e + trim
    states: list[str]  # xn[i] = ...
    antiwindup: list[str]  # while saturated: freeze or project the integrator-like modes
    feedthrough: list[str]  # d[i] = (ut - trim) - D e0
    set_state: list[str]  # xs[i] = P d


def _state_statements(prog: StepProgram, tables: Mapping[str, np.ndarray]) -> list[str]:
    lines = []
    for a in prog.states:
        expr = sum_expr(a.terms, tables)
        if prog.incremental:
            rhs = f"x[{a.index}] + ({expr})" if expr else f"x[{a.index}]"
        else:
            rhs = expr or _ZERO
        lines.append(f"xn[{a.index}] = {rhs};")
    return lines


def _antiwindup_statements(prog: StepProgram, tables: Mapping[str, np.ndarray], n: int) -> list[str]:
    sprog = prog.safety
    if sprog.limits.freeze:
        return [f"xn[{i}] = x[{i}];" for i in sprog.limits.freeze]
    lines = [f"dx[{i}] = xn[{i}] - x[{i}];" for i in range(n)] if sprog.antiwindup else []
    lines += [
        f"xn[{a.index}] = xn[{a.index}] - ({sum_expr(a.terms, tables)});"
        for a in sprog.antiwindup if a.terms
    ]
    return lines


def _set_output_statements(prog: StepProgram, tables: Mapping[str, np.ndarray], name: str) -> tuple[list[str], list[str]]:
    sprog = prog.safety
    trim = symbol(name, "trim")
    feedthrough = []
    for a in sprog.feedthrough:
        expr = sum_expr(a.terms, tables, {"e": "e0"})
        base = f"ut[{a.index}] - {trim}[{a.index}]"
        feedthrough.append(f"d[{a.index}] = " + (f"({base}) - ({expr})" if expr else base) + ";")
    set_state = [f"xs[{a.index}] = {sum_expr(a.terms, tables) or _ZERO};" for a in sprog.set_state]
    if not any(a.terms for a in sprog.set_state):
        set_state.append("(void)d;  /* pinv(C) = 0: no state depends on the target */")
    return feedthrough, set_state


def step_statements(prog: StepProgram, tables: Mapping[str, np.ndarray], name: str) -> StepStatements:
    """Print every straight-line statement of the step program ``prog``.

    Parameters
    ----------
    prog : StepProgram
        The sums, in evaluation order.
    tables : mapping
        ``F``, ``B``, ``C``, ``D`` of the realisation and ``Q``, ``P`` of its safety data.
    name : str
        The controller name (prefix of the ``NAME_trim`` table).

    Returns
    -------
    StepStatements
    """
    trim = symbol(name, "trim")
    outputs = []
    for a in prog.outputs:
        expr = sum_expr(a.terms, tables)
        rhs = f"{expr} + {trim}[{a.index}]" if expr else f"{trim}[{a.index}]"
        outputs.append(f"uc[{a.index}] = {rhs};")
    n = len(prog.states)
    feedthrough, set_state = _set_output_statements(prog, tables, name)
    return StepStatements(outputs=outputs, states=_state_statements(prog, tables),
                          antiwindup=_antiwindup_statements(prog, tables, n),
                          feedthrough=feedthrough, set_state=set_state)
