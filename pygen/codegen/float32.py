"""Float32 literals that round-trip exactly, and their bit patterns."""
from __future__ import annotations

import struct

import numpy as np

from pygen.core.errors import BuildError

__all__ = ["CoefficientError", "to_f32", "f32_hex", "f32_bits", "f32_key", "parse_c_literal"]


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
    for 9-digit literals (checked by the round-trip assertion in :func:`pygen.codegen.c_printer.float_literal`).

    Parameters
    ----------
    text : str

    Returns
    -------
    numpy.float32
    """
    return np.float32(float(text.rstrip("fF")))
