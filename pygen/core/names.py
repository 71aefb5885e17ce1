"""The controller name: which C identifiers it produces and which names are refused.

A name ``N`` becomes the file names ``N.h``/``N.c``/``N.json``, lower-case
identifiers ``N_step``, ``N_state_t``, ... and macros ``NUPPER_NX``, ... in the
generated C, and is compiled together with the firmware's ``main.c`` and
port files. :func:`name_problem` refuses, before any work, every name that
would give a C file that does not build, links the wrong symbol, or uses an
identifier the C standard reserves:

* not a lower-case ASCII identifier, or longer than :data:`MAX_NAME_LENGTH`
  (C99 guarantees 31 significant characters in an external identifier and
  ``N_set_output`` is the longest one);
* a leading underscore (reserved at file scope; ``_N_NX`` everywhere), a
  double underscore or a trailing one (``N__step``: reserved in C++, which
  includes the header);
* a C or C++ keyword;
* a name in the firmware's own namespaces (``pygen``, ``board`` and their
  ``_`` extensions), or any generated identifier that the firmware sources
  also define;
* a file name that shadows a firmware header or a C standard header (the
  controller's folder is on the firmware's include path);
* a prefix the C library always reserves for external names (``str``,
  ``mem``, ``wcs``, ``is``, ``to`` + a lower-case letter: C99 7.26). The
  macro prefixes it reserves (``E``, ``SIG``, ``LC_``, ``PRI``) apply only
  where ``errno.h``, ``signal.h``, ``locale.h`` or ``inttypes.h`` is
  included, which neither the generated C nor the firmware does.
"""
from __future__ import annotations

import functools
import re
from pathlib import Path

__all__ = [
    "METHOD_NAME",
    "MAX_NAME_LENGTH",
    "FUNCTION_SUFFIXES",
    "MACRO_SUFFIXES",
    "generated_identifiers",
    "firmware_identifiers",
    "name_problem",
]

#: A discretisation method's name as a controller file or a lock may give it: it is printed into
#: the C preamble, so nothing that could end a comment or start a directive.
METHOD_NAME = re.compile(r"[A-Za-z0-9_-]{1,32}\Z")

# N_set_output and N_status_str (11 characters) must fit C99's 31 significant characters.
MAX_NAME_LENGTH = 20

# Every identifier the templates form from the name (tests/test_names.py checks this
# list against the rendered files): N + suffix and NUPPER + suffix.
FUNCTION_SUFFIXES = (
    "_B", "_C", "_D", "_F", "_P", "_Q", "_bits", "_clamp", "_init", "_key", "_reject", "_reset",
    "_set_output", "_state_t", "_status_str", "_status_t", "_step", "_trim", "_u_max",
    "_u_max_key", "_u_min", "_u_min_key", "_u_safe", "_valid", "_x_bound_bits",
    # the q31 step (templates/controller_q31.c.j2)
    "_asr64", "_f32_from_q", "_float", "_q_from_bits", "_s32", "_s64", "_step_q31", "_view", "_u_max_q", "_u_min_q", "_u_safe_q", "_x_rest",
)
MACRO_SUFFIXES = (
    "_DT", "_FAULT", "_FAULT_AFTER", "_H", "_INVALID_INPUT", "_MAX_ERROR_BITS",
    "_MAX_OUTPUT_BITS", "_NE", "_NU", "_NX", "_OK", "_SATURATED", "_STATE_RESET", "_UNKNOWN",
    "_E_FRAC_BITS", "_E_SCALE", "_MAX_ERROR_Q", "_U_ABS_BITS", "_U_FRAC_BITS", "_U_SCALE",
)

_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if "
    "inline int long register restrict return short signed sizeof static struct switch typedef "
    "union unsigned void volatile while _Bool _Complex _Imaginary _Alignas _Alignof _Atomic "
    "_Generic _Noreturn _Static_assert _Thread_local".split()
)
_CPP_KEYWORDS = frozenset(
    "alignas alignof and and_eq asm bitand bitor bool catch char16_t char32_t class compl "
    "constexpr const_cast decltype delete dynamic_cast explicit export false friend mutable "
    "namespace new noexcept not not_eq nullptr operator or or_eq private protected public "
    "reinterpret_cast static_assert static_cast template this thread_local throw true try "
    "typeid typename using virtual wchar_t xor xor_eq".split()
)
# C99/C11 standard headers: N.h in the controller folder would shadow <N.h>.
_STANDARD_HEADERS = frozenset(
    "assert complex ctype errno fenv float inttypes iso646 limits locale math setjmp signal "
    "stdalign stdarg stdatomic stdbool stddef stdint stdio stdlib stdnoreturn string tgmath "
    "threads time uchar wchar wctype".split()
)
_FIRMWARE_NAMESPACES = ("pygen", "board")
_RESERVED_FUNCTION_PREFIX = re.compile(r"(str|mem|wcs|is|to)[a-z]")
_IDENTIFIER = re.compile(r"[a-z][a-z0-9_]*\Z")
_COMMENT_OR_STRING = re.compile(r'/\*.*?\*/|//[^\n]*|@[^\n]*|"(?:\\.|[^"\\\n])*"', re.S)
_TOKEN = re.compile(r"\b[A-Za-z_][A-Za-z0-9_]*\b")


def generated_identifiers(name: str) -> frozenset[str]:
    """Every C identifier the generated files define for controller ``name``.

    Parameters
    ----------
    name : str
        The controller name.

    Returns
    -------
    frozenset of str
        Its functions and types (``name_step``, ...) and macros (``NAME_NX``, ...).
    """
    upper = name.upper()
    return frozenset([name + s for s in FUNCTION_SUFFIXES] + [upper + s for s in MACRO_SUFFIXES])


@functools.lru_cache(maxsize=4)
def _identifiers_in(root: Path) -> tuple[frozenset[str], frozenset[str]]:
    tokens: set[str] = set()
    headers: set[str] = set()
    for path in sorted(root.rglob("*")):
        if path.suffix in (".h", ".c", ".S", ".ld") and path.is_file():
            text = _COMMENT_OR_STRING.sub(" ", path.read_text(encoding="utf-8", errors="replace"))
            tokens.update(_TOKEN.findall(text))
            if path.suffix == ".h":
                headers.add(path.stem)
    return frozenset(tokens), frozenset(headers)


def firmware_identifiers(root: Path) -> tuple[frozenset[str], frozenset[str]]:
    """The identifiers and header names of the firmware tree at ``root``.

    Parameters
    ----------
    root : Path
        The firmware source folder (cached per resolved path).

    Returns
    -------
    identifiers : frozenset of str
        Every identifier outside comments and strings of its C, assembly and linker files.
    headers : frozenset of str
        The stems of its headers.
    """
    return _identifiers_in(Path(root).resolve())


def name_problem(name: object, firmware_root: Path | None = None) -> str | None:
    """Why ``name`` cannot be a controller name, or ``None`` when it can.

    Parameters
    ----------
    name : object
        The candidate (anything: a value from a config or a command line).
    firmware_root : pathlib.Path, optional
        Firmware source tree whose identifiers and headers the name must not
        collide with; ``None`` skips that check (code generation without firmware).

    Returns
    -------
    str or None
        A reason that completes ``"must ..."``/``"is ..."`` in one line.
    """
    if not isinstance(name, str):
        return f"must be a string, got {type(name).__name__}"
    if not name:
        return "must not be empty"
    if len(name) > MAX_NAME_LENGTH:
        return (f"is {len(name)} characters long; at most {MAX_NAME_LENGTH} (so that NAME_set_output "
                "stays within C99's 31 significant characters of an external name)")
    if name.startswith("_"):
        return "must not start with an underscore (such identifiers are reserved for the C implementation)"
    if not _IDENTIFIER.match(name):
        return "must be a lower-case C identifier: a-z first, then a-z, 0-9 or _"
    if "__" in name or name.endswith("_"):
        return "must not contain '__' or end in '_' (identifiers with a double underscore are reserved in C++, which includes the header)"
    if name in _C_KEYWORDS or name in _CPP_KEYWORDS:
        return "is a C or C++ keyword"
    if name in _STANDARD_HEADERS:
        return f"would make {name}.h shadow the C standard header <{name}.h>"
    for space in _FIRMWARE_NAMESPACES:
        if name == space or name.startswith(space + "_"):
            return f"is in the firmware's own '{space}' namespace ({space}_*, {space.upper()}_*)"
    reserved = _RESERVED_FUNCTION_PREFIX.match(name)
    if reserved:
        return (f"gives {name}_step, and external names beginning '{reserved.group(1)}' and a lower-case letter "
                "are reserved by the C library (C99 7.26)")
    if firmware_root is not None:
        tokens, headers = firmware_identifiers(firmware_root)
        if name in headers:
            return f"would make {name}.h shadow the firmware's own {name}.h"
        clash = sorted(generated_identifiers(name) & tokens)
        if clash:
            return f"gives {clash[0]}, which the firmware sources already define"
    return None
