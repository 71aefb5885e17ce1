"""Float32 literals that round-trip exactly, and their bit patterns."""
from __future__ import annotations

import math
import struct

import numpy as np

from pygen.core.errors import BuildError

__all__ = ["CoefficientError", "to_f32", "c_literal", "f32_hex", "f32_bits", "f32_key", "parse_c_literal"]


class CoefficientError(BuildError, ValueError):
    """A coefficient that float32 C cannot hold (non-finite once rounded to float32)."""


def to_f32(value: float) -> float:
    """Round a float64 to the nearest float32 (returned as a Python float).

    Parameters
    ----------
    value : float

    Returns
    -------
    float
    """
    return float(np.float32(value))


def c_literal(value: float) -> str:
    """C99 ``float`` literal for ``value`` rounded to float32, exact on parsing.

    Nine significant digits always identify a float32 uniquely; the shortest
    representation that still round-trips is used when it is shorter.

    Parameters
    ----------
    value : float

    Returns
    -------
    str
        E.g. ``"0.5f"``, ``"-2.5e-5f"``, ``"-0.0f"``.

    Raises
    ------
    CoefficientError
        When ``value`` is not finite once rounded to float32.
    """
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


def f32_bits(value: float) -> int:
    """The IEEE-754 bit pattern of ``value`` rounded to float32.

    Parameters
    ----------
    value : float

    Returns
    -------
    int
        Unsigned, 0 .. 2**32 - 1.
    """
    return struct.unpack("<I", struct.pack("<f", np.float32(value)))[0]


def f32_key(value: float) -> int:
    """Signed integer with the same order as the float32 value (``NAME_key`` in the C).

    Parameters
    ----------
    value : float

    Returns
    -------
    int
        ``-0.0`` and ``+0.0`` both give 0; a NaN lies beyond the infinities.
    """
    b = f32_bits(value)
    return -(b & 0x7FFFFFFF) if b & 0x80000000 else b


def f32_hex(value: float) -> str:
    """IEEE-754 bit pattern of ``value`` as float32, e.g. ``0x3f800000``.

    Parameters
    ----------
    value : float

    Returns
    -------
    str
    """
    return f"0x{f32_bits(value):08x}"


def parse_c_literal(text: str) -> np.float32:
    """Parse a C float literal (``1.5f``, ``-2e-05f``) the way a C compiler rounds it.

    Decimal -> nearest float64 -> nearest float32 agrees with direct rounding
    for 9-digit literals (checked by the round-trip assertion in :func:`c_literal`).

    Parameters
    ----------
    text : str

    Returns
    -------
    numpy.float32
    """
    return np.float32(float(text.rstrip("fF")))
