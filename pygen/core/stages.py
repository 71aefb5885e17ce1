"""Stage boundaries of the numerical pipeline.

User data (a config, a ``--controller`` file) reaches numpy, scipy,
python-control and SLICOT. When such data makes them fail - a singular matrix,
an overflow, a solver that does not converge - the user must get one line
naming the stage and the input, not a traceback. :func:`numerical_stage`
wraps one stage: inside it floating-point overflow, invalid operations and
division by zero raise instead of warning, and the numerical exceptions that
escape become ``error(...)``. Nothing else is caught: a ``ValueError`` raised
by pygen's own code (not by one of those libraries), a ``TypeError`` or an
``IndexError`` is a bug and keeps its traceback.
"""
from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterator
from typing import Any

import numpy as np

from pygen.core.errors import DesignError, PygenError, one_line

__all__ = ["numerical_stage", "describe"]

_NUMERICAL_LIBRARIES = ("numpy", "scipy", "control", "slycot")


def _raised_by_library(exc: BaseException) -> bool:
    """True when the innermost frame of ``exc``'s traceback is numpy, scipy, control or slycot code."""
    tb = exc.__traceback__
    module = ""
    while tb is not None:
        module = tb.tb_frame.f_globals.get("__name__", "")
        tb = tb.tb_next
    return module.split(".")[0] in _NUMERICAL_LIBRARIES


def describe(section: str, spec: Any) -> str:
    """``"[section] k=v, ..."`` of a config dataclass, for naming a stage's input.

    Parameters
    ----------
    section : str
        The config section's name.
    spec : Any
        Its dataclass (anything else gives just ``"[section]"``).

    Returns
    -------
    str
        One line of at most 200 characters.
    """
    if dataclasses.is_dataclass(spec):
        items = ", ".join(f"{f.name}={getattr(spec, f.name)!r}" for f in dataclasses.fields(spec))
        return one_line(f"[{section}] {items}", 200)
    return f"[{section}]"


@contextlib.contextmanager
def numerical_stage(stage: str, inputs: str, error: type[PygenError] = DesignError) -> Iterator[None]:
    """Turn a numerical failure inside the ``with`` block into ``error``.

    Parameters
    ----------
    stage : str
        What the block computes, e.g. ``"hover linearisation"``.
    inputs : str
        The user input it depends on, e.g. ``describe("plant", cfg.plant)``.
    error : type
        The :class:`PygenError` subclass to raise.

    Raises
    ------
    PygenError
        ``error("<stage> failed for <inputs>: <reason>")`` in place of a
        ``LinAlgError``, ``FloatingPointError``, ``OverflowError``,
        ``ZeroDivisionError``, or a ``ValueError`` or ``RuntimeError`` (SLICOT's
        ``SlycotError``) raised by a numerical library.
    """
    try:
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            yield
    except PygenError:
        raise
    except (np.linalg.LinAlgError, FloatingPointError, OverflowError, ZeroDivisionError) as exc:
        raise error(_message(stage, inputs, exc)) from None
    except (ValueError, RuntimeError) as exc:  # RuntimeError: SLICOT's SlycotError
        if not _raised_by_library(exc):
            raise
        raise error(_message(stage, inputs, exc)) from None


def _message(stage: str, inputs: str, exc: BaseException) -> str:
    reason = one_line(str(exc), 120) or type(exc).__name__
    return f"{stage} failed for {inputs}: {reason} ({type(exc).__name__}); the values are out of the range this stage can handle"
