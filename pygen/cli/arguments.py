"""The arguments several commands share, and the checks of their values.

Commands declare their flags with the ``add_*`` helpers (one wording of each
help text) and check values with :func:`choice`, :func:`whole`,
:func:`seconds` and :func:`seed`, so bad input reads the same in every
command: one line naming the flag and the value, a
:class:`~pygen.core.errors.ConfigError` (or the error class the caller names),
exit code 2. argparse only collects strings; the checks run in each
command's ``run`` so that argparse's usage text never replaces that line.
"""
from __future__ import annotations

import argparse
import math

from pygen.core.errors import ConfigError, choice, shown

__all__ = [
    "MAX_SEED", "add_config", "add_out", "add_work_dir", "add_json",
    "choice", "whole", "whole_number", "seconds", "seed", "bounded_steps",
]

#: numpy seeds (``numpy.random.SeedSequence``) are at most 2**128 - 1.
MAX_SEED = 2**128 - 1


def add_config(p: argparse.ArgumentParser) -> None:
    """``--config FILE``: the design TOML file (default: the paper's design)."""
    p.add_argument("--config", metavar="FILE", help="design TOML file (default: the paper's design)")


def add_out(p: argparse.ArgumentParser, default: str) -> None:
    """``--out DIR`` (default ``default``) and the ``--force`` that goes with it."""
    p.add_argument("--out", default=default, metavar="DIR", help=f"output directory (default: {default})")
    p.add_argument("--force", action="store_true",
                   help="write into an existing directory that is not a pygen output directory, or over "
                        "files edited since pygen wrote them (other files are always kept)")


def add_work_dir(p: argparse.ArgumentParser, flag: str, what: str) -> None:
    """An optional ``flag DIR`` that keeps ``what`` (as ``pygen build --out`` keeps its output),
    and the ``--force`` that lets it be a directory pygen did not write."""
    p.add_argument(flag, metavar="DIR", default=None, help=what)
    p.add_argument("--force", action="store_true",
                   help=f"let {flag} be an existing directory that pygen did not write (other files are kept)")


def add_json(p: argparse.ArgumentParser, instead: str = "the table") -> None:
    """``--json``: print one JSON object instead of ``instead``."""
    p.add_argument("--json", action="store_true", help=f"print one JSON object instead of {instead}")


def whole_number(flag: str, text: str) -> int:
    """``text`` as an int, or ``<flag>: expected a whole number, got ...``."""
    try:
        return int(text)
    except (TypeError, ValueError):
        raise ConfigError(f"{flag}: expected a whole number, got {shown(text)}") from None


def whole(flag: str, text: str, minimum: int, maximum: int) -> int:
    """``text`` as an int in ``[minimum, maximum]`` (a bound above 10**9 is printed as ``2**k - 1``)."""
    value = whole_number(flag, text)
    if not minimum <= value <= maximum:
        top = f"2**{maximum.bit_length()} - 1" if maximum > 10**9 else str(maximum)
        raise ConfigError(f"{flag}: must be in [{minimum}, {top}], got {shown(value)}")
    return value


def seed(flag: str, text: str) -> int:
    """A random seed: a whole number in ``[0, 2**128 - 1]``."""
    return whole(flag, text, 0, MAX_SEED)


def bounded_steps(source: str, dt: float, scenario: str, duration: float, steps: int, limit: int,
                  command: str) -> int:
    """``steps`` (a scenario's ``duration / dt``), or one line naming ``source`` (the flag or key
    that set ``dt``), the steps asked for, the limit and the smallest dt within it."""
    if steps > limit:
        raise ConfigError(f"{source} {dt:g}: the {scenario!r} scenario ({duration:g} s) would be {steps:,} "
                          f"controller steps; {command} runs at most {limit:,} (dt >= {duration / limit:.3g} s "
                          f"for this scenario)")
    return steps


def seconds(flag: str, text: str) -> float:
    """A positive, finite number of seconds (``--dt``)."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise ConfigError(f"{flag}: expected a number of seconds, got {shown(text)}") from None
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{flag}: must be a positive number of seconds, got {shown(text)}")
    return value
