"""Error types, and the helpers that keep every error message one readable line.

The CLI turns each :class:`PygenError` into one line and exit code 2.
"""
from __future__ import annotations

from typing import Any

__all__ = ["PygenError", "ConfigError", "DesignError", "BuildError", "one_line", "shown", "MESSAGE_LIMIT",
           "Interrupted", "choice"]

# An error line longer than this is cut: a 50 MB value must not become a 50 MB line.
MESSAGE_LIMIT = 400


class PygenError(Exception):
    """Base of every error a user can act on."""


class ConfigError(PygenError, ValueError):
    """A configuration value is missing, malformed or out of range."""


class DesignError(PygenError, ValueError):
    """The control design cannot be completed as configured."""


class BuildError(PygenError, RuntimeError):
    """Code generation or the firmware build failed."""


class Interrupted(BaseException):
    """SIGINT, SIGTERM or SIGHUP arrived; raised like KeyboardInterrupt so every cleanup runs.

    A BaseException, as KeyboardInterrupt is, so that no ``except Exception``
    on the way swallows it.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(f"signal {signum}")
        self.signum = signum


def one_line(text: str, limit: int = MESSAGE_LIMIT) -> str:
    """``text`` with every run of whitespace (newlines included) made one space, cut to ``limit`` characters.

    Parameters
    ----------
    text : str
        Any message, possibly multi-line or huge.
    limit : int
        Longest result; a cut message ends in ``...``.

    Returns
    -------
    str
        One line of at most ``limit`` characters.
    """
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


def shown(value: Any, limit: int = 60) -> str:
    """``repr(value)`` for an error message, cut to ``limit`` characters.

    Large values are summarised before ``repr`` is formed, so showing a
    million-element list costs nothing.

    Parameters
    ----------
    value : Any
        What the user gave.
    limit : int
        Longest text returned.

    Returns
    -------
    str
    """
    if isinstance(value, (list, tuple, dict)) and len(value) > 8:
        kind = type(value).__name__
        return f"<{kind} of {len(value)} items>"
    if isinstance(value, (str, bytes)) and len(value) > limit:
        return repr(value[:limit]) + f"... ({len(value)} characters)"
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 64:
        return f"<integer of {len(str(value)) if value.bit_length() < 10000 else 'many'} digits>"
    return one_line(repr(value), limit)


def choice(value: str, choices: tuple[str, ...] | list[str], noun: str = "value", *, flag: str | None = None,
           also: tuple[str, ...] = (), error: type[PygenError] = ConfigError) -> str:
    """``value`` when it is one of ``choices`` (or of ``also``, e.g. ``all``).

    Parameters
    ----------
    value : str
        What the user gave.
    choices : sequence of str
        The allowed values.
    noun : str
        What a value is (``target``, ``realisation``): the message says
        ``unknown <noun> 'x'; choose one of ...``.
    flag : str, optional
        The flag, printed first when given.
    also : tuple of str
        Further allowed values, listed after ``choices``.
    error : type
        The :class:`~pygen.core.errors.PygenError` subclass to raise.

    Raises
    ------
    PygenError
        ``error`` when ``value`` is not allowed.
    """
    if value in choices or value in also:
        return value
    head = f"{flag}: " if flag else ""
    raise error(f"{head}unknown {noun} {shown(value)}; choose one of {', '.join([*choices, *also])}")
