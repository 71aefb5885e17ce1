"""Command-line entry point: ``pygen design | build | sim | report | bench | fil``.

Each sub-command lives in its own ``pygen.cli.<name>`` module exposing
``add_arguments(parser)`` and ``run(args) -> int``. Only the module of the
command asked for is imported (by name, with :func:`importlib.import_module`),
so ``pygen --version``, ``pygen --help`` and a mistyped command never load
numpy, scipy, python-control or matplotlib. Any :class:`PygenError`,
and any argument argparse refuses, becomes one line on stderr (cut to a
readable length) and exit code 2. SIGINT, SIGTERM and SIGHUP, at any point
(imports included), end the run with one line ``interrupted`` and exit code
128 + the signal's number (130, 143, 129), after the command's cleanup ran.
Nothing else is caught, so real bugs still show a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import signal
import sys
import warnings

from pygen import __version__

from pygen.core import interrupts
from pygen.core.errors import Interrupted, PygenError, one_line

__all__ = ["main", "COMMANDS"]

#: Every sub-command and its one-line description (``pygen --help`` lists them in this order).
COMMANDS = {
    "design": "design the controller and print a summary (or --json)",
    "build": "design, emit C and cross-compile firmware per target",
    "sim": "fly the generated C in closed loop with the nonlinear plant",
    "report": "the paper's figures and tables, LQR comparison, robustness",
    "bench": "realisation table: instructions, cycles, flash, error per target",
    "fil": "firmware in the loop: boot the images in emulators and fly them",
    "tune": "search weights and shaper budgets that meet the config's [specs]",
}

_DESCRIPTION = ("pygen designs an H-infinity velocity controller for a UAV with a cable-suspended\n"
                "payload and emits C for ARM microcontrollers.")


class _OneLineParser(argparse.ArgumentParser):
    """argparse, but a refused argument is one line (``PROG: error: ...``), not usage plus error."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


def _help_text() -> str:
    """The body of ``pygen --help`` after its usage line: plain text, one line per command."""
    width = max(map(len, COMMANDS))
    rows = "\n".join(f"  {name:<{width}}  {text}" for name, text in COMMANDS.items())
    return f"{_DESCRIPTION}\n\ncommands:\n{rows}"


def _chosen(argv: list[str]) -> str | None:
    """The sub-command ``argv`` names: its first word that is not an option (pygen's own options take
    no value), when that is a command."""
    first = next((w for w in argv if not w.startswith("-")), None)
    return first if first in COMMANDS else None


def _parser(chosen: str | None) -> argparse.ArgumentParser:
    """The parser, with the flags of the ``chosen`` command only: only its module is imported."""
    parser = _OneLineParser(prog="pygen", usage="pygen [-h] [--version] COMMAND ...", description=_help_text(),
                            epilog="Run 'pygen COMMAND --help' for the flags of one command.",
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"pygen {__version__}")
    # the list of commands is in the description (one line each, never wrapped); argparse's own is hidden
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_OneLineParser,
                                prog="pygen", help=argparse.SUPPRESS)
    for name, text in COMMANDS.items():
        p = sub.add_parser(name, description=text)
        if name == chosen:
            module = importlib.import_module(f"pygen.cli.{name}")
            module.add_arguments(p)
            p.set_defaults(_run=module.run, _parser=p)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``pygen`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit code.

    0 on success, 1 when a check found a difference (``pygen fil``), 2 for
    bad input (one line on stderr), 128 + the signal's number when interrupted.
    """
    with interrupts.handled():
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    # python-control emits FutureWarnings about its own API; users cannot act on them.
    warnings.filterwarnings("ignore", category=FutureWarning)
    words = sys.argv[1:] if argv is None else argv
    chosen = _chosen(words)
    command = "pygen" if chosen is None else f"pygen {chosen}"
    try:
        with interrupts.held():  # the imports: a signal there would surface as an ImportError
            parser = _parser(chosen)
        args, unknown = parser.parse_known_args(argv)
        if unknown:  # named by the sub-command, like every other refused argument
            args._parser.error(f"unrecognized arguments: {' '.join(unknown)}")
        command = f"pygen {args.command}"
        interrupts.check()
        code = int(args._run(args) or 0)
        interrupts.check()
        return code
    except PygenError as exc:
        print(one_line(f"{command}: error: {exc}"), file=sys.stderr)
        return 2
    except (Interrupted, KeyboardInterrupt) as exc:
        print(f"{command}: interrupted", file=sys.stderr)
        return 128 + getattr(exc, "signum", signal.SIGINT)
    except Exception as exc:
        cause = _interruption_inside(exc)
        signum = cause.signum if cause is not None else interrupts.pending()
        if signum is None:
            raise  # a real bug: keep its traceback
        print(f"{command}: interrupted", file=sys.stderr)
        return 128 + signum


def _interruption_inside(exc: BaseException) -> Interrupted | None:
    """The Interrupted that some code wrapped in another exception (Python 3.11 turns one
    raised during class creation into 'RuntimeError: Error calling __set_name__')."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, Interrupted):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


if __name__ == "__main__":
    sys.exit(main())
