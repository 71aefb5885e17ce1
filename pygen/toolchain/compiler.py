"""Finding the compilers and running a tool with a one-line error.

The ARM cross compiler is ``arm-none-eabi-gcc`` (``PYGEN_ARM_GCC`` overrides the
search), its binutils are looked up next to it, and the host compiler is ``$CC``
(default ``cc``). :func:`run_tool` runs any of them with ``LC_ALL=C`` and turns a
failure into a :class:`~pygen.core.errors.BuildError` whose message is one line:
what failed and the first error line of the tool's output (:func:`first_error_line`).
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

from pygen.core.errors import BuildError

__all__ = ["cross_compiler", "binutil", "host_compiler", "first_error_line", "run_tool"]

_GCC_NAME = "arm-none-eabi-gcc"
_GCC_ENV = "PYGEN_ARM_GCC"
_MISSING_GCC = (
    "arm-none-eabi-gcc not found on PATH; "
    "install gcc-arm-none-eabi and libnewlib-arm-none-eabi"
)
# What a compiler or linker line says when it names the problem.
_ERROR_LINE = re.compile(r"\berror\b|undefined reference|multiple definition", re.IGNORECASE)


def _is_executable(path: Path) -> bool:
    return path.is_file() and os.access(path, os.X_OK)


def cross_compiler() -> str:
    """Find the ARM cross compiler.

    The environment variable ``PYGEN_ARM_GCC`` overrides the search; it may
    be a path or a command name looked up on ``PATH``.

    Returns
    -------
    str
        Path of ``arm-none-eabi-gcc``.

    Raises
    ------
    BuildError
        If the compiler cannot be found (one-line message).
    """
    override = os.environ.get(_GCC_ENV, "").strip()
    if override:
        if os.sep in override or (os.altsep and os.altsep in override):
            if _is_executable(Path(override)):
                return override
        else:
            found = shutil.which(override)
            if found:
                return found
        raise BuildError(
            f"{_GCC_ENV}={override} is not an executable; "
            f"point it at {_GCC_NAME} or unset it to search PATH"
        )
    found = shutil.which(_GCC_NAME)
    if not found:
        raise BuildError(_MISSING_GCC)
    return found


def binutil(gcc: str, tool: str) -> str:
    """Path of a binutils program (``objcopy``, ``size``) matching a cross compiler.

    Parameters
    ----------
    gcc : str
        The cross compiler, from :func:`cross_compiler`.
    tool : str
        Program name without the ``arm-none-eabi-`` prefix.

    Returns
    -------
    str
        The program next to `gcc`, else the one `gcc` reports
        (``-print-prog-name``), else ``arm-none-eabi-<tool>`` on ``PATH``.

    Raises
    ------
    BuildError
        If none is found.
    """
    if gcc.endswith("gcc"):
        sibling = gcc[: -len("gcc")] + tool
        if _is_executable(Path(sibling)):
            return sibling
    try:
        out = subprocess.run(
            [gcc, f"-print-prog-name={tool}"], capture_output=True, text=True, check=False
        ).stdout.strip()
    except OSError:
        out = ""
    if out and os.path.isabs(out) and _is_executable(Path(out)):
        return out
    found = shutil.which(f"arm-none-eabi-{tool}")
    if found:
        return found
    raise BuildError(f"arm-none-eabi-{tool} not found next to {gcc} or on PATH; install binutils-arm-none-eabi")


def host_compiler() -> str:
    """The host C compiler: ``$CC``, default ``cc``.

    Returns
    -------
    str
        The compiler command as given (looked up on ``PATH`` when run).

    Raises
    ------
    BuildError
        If it is not on ``PATH``.
    """
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise BuildError(f"host C compiler {cc!r} not found on PATH; install gcc")
    return cc


def _one_line(text: str) -> str:
    return " ".join(text.split())


def first_error_line(output: str) -> str:
    """The line of a compiler's or linker's output that names the problem.

    Parameters
    ----------
    output : str
        The tool's stderr (or stdout when stderr is empty).

    Returns
    -------
    str
        The first line saying ``error``, ``undefined reference`` or ``multiple
        definition`` (``collect2``'s summary line is skipped), else the first
        line, else ``"no diagnostic output"``.

    Examples
    --------
    >>> first_error_line("a.c: In function 'f':\\na.c:2:9: error: expected ';'\\n")
    "a.c:2:9: error: expected ';'"
    """
    lines = [ln.strip() for ln in output.splitlines() if ln.strip()]
    useful = [ln for ln in lines if not ln.startswith("collect2:")]
    for ln in useful:
        if _ERROR_LINE.search(ln):
            return ln
    if useful:
        return useful[0]
    return lines[0] if lines else "no diagnostic output"


def run_tool(cmd: Sequence[str], cwd: Path | None, what: str) -> subprocess.CompletedProcess:
    """Run a compiler, linker or binutils program; fail with one line.

    Parameters
    ----------
    cmd : sequence of str
        Program and arguments.
    cwd : pathlib.Path or None
        Working directory (``None``: the current one).
    what : str
        What the step does, for the message, e.g. ``"cortex-m3: linking x.elf"``.

    Returns
    -------
    subprocess.CompletedProcess
        The finished process (text output captured).

    Raises
    ------
    BuildError
        ``"<what> failed: <first error line>"`` if the program cannot be started
        or exits with a non-zero status.
    """
    env = dict(os.environ, LC_ALL="C")
    try:
        proc = subprocess.run(list(cmd), cwd=cwd, capture_output=True, text=True, env=env, check=False)
    except OSError as exc:
        raise BuildError(_one_line(f"{what} failed: cannot run {cmd[0]}: {exc.strerror or exc}")) from exc
    if proc.returncode != 0:
        output = proc.stderr or proc.stdout
        detail = first_error_line(output)
        if not output.strip():
            detail = f"{Path(cmd[0]).name} exited with status {proc.returncode}"
        raise BuildError(_one_line(f"{what} failed: {detail}"))
    return proc
