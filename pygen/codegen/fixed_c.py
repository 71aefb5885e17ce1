"""The fixed C of the generated step: real C files in ``templates/c/``, copied into ``NAME.c``.

What does not vary between controllers (the float bit pattern, the order key and the clamp,
the input check, the q31 word and format conversions) is written once, as C, in
``templates/c/*.c``. Each file compiles on its own (``tests/test_fixed_c.py``): the lines
above its :data:`MARKER` line declare what it needs; the lines below are copied verbatim into
the generated translation unit, with the placeholder prefixes ``ctl_`` and ``CTL_`` replaced
by the controller's (``hinf_``, ``HINF_``). The generated ``NAME.c`` stays one
self-contained file (no extra source to compile or ship with it) and its bytes are the
same as when the templates held this text.
"""
from __future__ import annotations

import functools
import re
from pathlib import Path

from pygen.core.errors import BuildError
from pygen.core.resources import data_root

__all__ = ["MARKER", "PLACEHOLDER", "fixed_c", "fixed_c_root"]

#: The line after which a fixed C file is copied.
MARKER = "/* pygen: copied from the next line */\n"
#: The identifier prefix the fixed C files are written with (``CTL_`` for macros).
PLACEHOLDER = "ctl"

_PREFIX = re.compile(rf"\b({PLACEHOLDER}|{PLACEHOLDER.upper()})_")


def fixed_c_root() -> Path:
    """The folder of the fixed C files (``templates/c`` of the repository or the wheel)."""
    return data_root("templates") / "c"


@functools.lru_cache(maxsize=None)
def _body(path: Path) -> str:
    text = path.read_text(encoding="utf-8")
    head, marker, body = text.partition(MARKER)
    if not marker:
        raise BuildError(f"{path}: no line {MARKER.strip()!r}")
    return body.removesuffix("\n")


def fixed_c(file: str, prefix: str) -> str:
    """The copied part of ``templates/c/FILE`` for the controller prefix ``prefix``.

    Parameters
    ----------
    file : str
        The file name in ``templates/c`` (``"bits.c"``).
    prefix : str
        Replaces ``ctl`` in ``ctl_*`` identifiers; its upper case replaces ``CTL`` in macros.

    Returns
    -------
    str
        The text below the marker line, without its final newline (the template line that
        calls this ends it).
    """
    body = _body(fixed_c_root() / file)
    return _PREFIX.sub(lambda m: (prefix if m.group(1) == PLACEHOLDER else prefix.upper()) + "_", body)
