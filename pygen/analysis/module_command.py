"""The ``python -m pygen.analysis.X [--config F]`` commands: one config in, one printout out.

Each such module's ``main`` is :func:`config_command` with the work it does: the config is
read and checked, the work's text printed; a refused argument, a bad config or a failed stage
(any :class:`pygen.core.errors.PygenError`) is one line on stderr and exit code 2, as the
``pygen`` commands do.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Iterable

from pygen.core.config import DesignConfig, load_config
from pygen.core.errors import PygenError, one_line

__all__ = ["config_command"]


class _OneLineParser(argparse.ArgumentParser):
    """argparse, but a refused argument is one line, not usage plus error (as ``pygen``'s own)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


def config_command(module: str, argv: list[str] | None,
                   work: Callable[[DesignConfig, argparse.Namespace], str | Iterable[str]],
                   description: str | None = None,
                   add_arguments: Callable[[argparse.ArgumentParser], None] | None = None) -> int:
    """Parse ``--config FILE`` (and what ``add_arguments`` adds), print ``work(cfg, args)``.

    ``work`` returns the text, or yields it line by line (each printed as it comes: a long
    computation shows its results so far).

    Returns
    -------
    int
        0, or 2 after one line ``python -m MODULE: error: ...`` on stderr.
    """
    p = _OneLineParser(prog=f"python -m {module}", description=description)
    p.add_argument("--config", metavar="FILE", help="design TOML file (default: the default design)")
    if add_arguments is not None:
        add_arguments(p)
    args = p.parse_args(argv)
    try:
        text = work(load_config(args.config), args)
        for line in [text] if isinstance(text, str) else text:
            print(line, flush=True)
    except PygenError as exc:
        print(f"python -m {module}: error: {exc}", file=sys.stderr)
        return 2
    return 0
