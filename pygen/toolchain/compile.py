"""Compiling one C or assembly file: for an ARM target, or for the host.

:func:`compile_object` is the one ARM compile (the firmware, the PIL harness, the
QEMU harness); :func:`compile_host_object` is the one host compile (``pygen build
--target host`` and the strict part of every cffi build). Both take their flags
from :mod:`pygen.toolchain.targets` and fail with a one-line
:class:`~pygen.core.errors.BuildError`.
"""
from __future__ import annotations

import os
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from pygen.core.errors import BuildError, ConfigError
from pygen.toolchain.compiler import cross_compiler, host_compiler, run_tool
from pygen.toolchain.targets import (ARM_ASFLAGS, ARM_CFLAGS, HOST_CFLAGS, STRICT_WARNINGS, BoardSpec,
                                     board_of, firmware_root)

__all__ = ["IDENTIFIER", "compile_object", "compile_host_object", "define_flags"]

#: A C identifier (macro and controller names).
IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def _prefix_map_flags(prefix_map: Mapping[Path, str], assembler: bool) -> list[str]:
    # GCC and GNU as both use the last matching option, so the longest
    # (most specific) prefixes go last; ties are broken by the text for a
    # stable order.  GCC does not forward -ffile-prefix-map to the
    # assembler, so .S files also get the assembler's own option.
    items = sorted(
        ((str(Path(p).resolve()), label) for p, label in prefix_map.items()),
        key=lambda item: (len(item[0]), item[0]),
    )
    flags = [f"-ffile-prefix-map={path}={label}" for path, label in items]
    if assembler:
        flags += [f"-Wa,--debug-prefix-map={path}={label}" for path, label in items]
    return flags


def define_flags(defines: Mapping[str, str | int | None] | None) -> list[str]:
    """``-D`` options for preprocessor macros.

    Parameters
    ----------
    defines : mapping of str to str, int or None, or None
        Macro name to value; ``None`` defines the macro without a value.

    Returns
    -------
    list of str

    Raises
    ------
    ConfigError
        If a name is not a C identifier.
    """
    flags = []
    for key, value in (defines or {}).items():
        if not IDENTIFIER.match(key):
            raise ConfigError(f"invalid preprocessor macro name {key!r}")
        flags.append(f"-D{key}" if value is None else f"-D{key}={value}")
    return flags


def _default_prefix_map(source: Path, out_dir: Path, includes: Sequence[Path]) -> dict[Path, str]:
    root = firmware_root().resolve()
    prefix_map = {root: "firmware", out_dir: "build"}
    if not source.parent.is_relative_to(root):
        prefix_map[source.parent] = "src"
    for i, inc in enumerate(includes):
        if not inc.is_relative_to(root) and inc not in prefix_map:
            prefix_map[inc] = f"include{i}"
    return prefix_map


def compile_object(
    target: str | BoardSpec,
    source: Path,
    out_dir: Path,
    include_dirs: Iterable[Path] = (),
    defines: Mapping[str, str | int | None] | None = None,
    *,
    prefix_map: Mapping[Path, str] | None = None,
    system_include_dirs: Iterable[Path] = (),
) -> Path:
    """Compile one C or assembly (``.S``) file for a target.

    C files get the target's CPU flags, :data:`~pygen.toolchain.targets.STRICT_WARNINGS`
    (with ``-Werror``) and :data:`~pygen.toolchain.targets.ARM_CFLAGS` (including
    ``-fstack-usage``, so ``<stem>.su`` appears next to the object).  ``.S`` files
    get the CPU flags and :data:`~pygen.toolchain.targets.ARM_ASFLAGS`.

    Parameters
    ----------
    target : str or BoardSpec
        Target name or loaded description.
    source : pathlib.Path
        The ``.c`` or ``.S`` file.
    out_dir : pathlib.Path
        Directory for ``<stem>.o`` (created if needed).  The compiler runs
        with this as its working directory.
    include_dirs : iterable of pathlib.Path, optional
        ``-I`` directories, searched in order.
    defines : mapping of str to str, int or None, optional
        ``-D`` macros; ``None`` defines the macro without a value.
    prefix_map : mapping of pathlib.Path to str, optional
        Directory to label replacements for ``-ffile-prefix-map``, so that
        debug information and ``__FILE__`` hold no absolute paths.  By
        default the firmware tree maps to ``firmware``, `out_dir` to
        ``build``, the source's folder to ``src`` and each include folder
        outside the firmware tree to ``include<i>``.
    system_include_dirs : iterable of pathlib.Path, optional
        ``-isystem`` directories, after the ``-I`` ones: third-party headers (the generated
        MAVLink library) whose own warnings GCC does not report, while pygen's code keeps
        every strict warning as an error.

    Returns
    -------
    pathlib.Path
        The object file.

    Raises
    ------
    BuildError
        If the compiler is missing or reports an error; the message is one
        line naming the target and the first error line of GCC's output.
    """
    spec = board_of(target)
    source = Path(source).resolve()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    out_dir = out_dir.resolve()
    includes = [Path(d).resolve() for d in include_dirs]
    suffix = source.suffix
    if suffix not in (".c", ".S"):
        raise BuildError(f"{spec.name}: cannot compile {source.name}: expected a .c or .S file")
    if not source.is_file():
        raise BuildError(f"{spec.name}: compiling {source.name} failed: {source} does not exist")

    gcc = cross_compiler()
    if prefix_map is None:
        prefix_map = _default_prefix_map(source, out_dir, includes)
    obj = out_dir / f"{source.stem}.o"
    cmd = [gcc, *spec.cpu_flags]
    cmd += [*STRICT_WARNINGS, *ARM_CFLAGS] if suffix == ".c" else list(ARM_ASFLAGS)
    cmd += _prefix_map_flags(prefix_map, assembler=suffix == ".S")
    cmd += [f"-I{inc}" for inc in includes]
    for inc in system_include_dirs:
        cmd += ["-isystem", str(Path(inc).resolve())]
    cmd += define_flags(defines)
    cmd += ["-c", str(source), "-o", str(obj)]
    run_tool(cmd, out_dir, f"{spec.name}: compiling {source.name}")
    _relabel_stack_usage(obj.with_suffix(".su"), prefix_map)
    return obj


def _relabel_stack_usage(su: Path, prefix_map: Mapping[Path, str]) -> None:
    """GCC writes absolute source paths into ``.su`` files and ignores
    -ffile-prefix-map there; apply the same mapping so builds are identical."""
    if not su.is_file():
        return
    text = su.read_text()
    for path, label in sorted(
        ((str(Path(p).resolve()), lbl) for p, lbl in prefix_map.items()), key=lambda i: -len(i[0])
    ):
        text = text.replace(path + "/", label + "/")
    su.write_text(text)


def compile_host_object(source: Path, obj: Path, *, include_dirs: Sequence[Path] = (),
                        extra_flags: Sequence[str] = ()) -> list[str]:
    """Compile one C file for the host with :data:`~pygen.toolchain.targets.HOST_CFLAGS`.

    The compiler runs in the source's folder and is given the source's file name and
    the object's path relative to that folder, so no absolute path reaches the object.

    Parameters
    ----------
    source : pathlib.Path
        The ``.c`` file.
    obj : pathlib.Path
        The object to write (its folder must exist).
    include_dirs : sequence of pathlib.Path, optional
        ``-I`` directories.
    extra_flags : sequence of str, optional
        More options after the strict flags (e.g. ``-fPIC``).

    Returns
    -------
    list of str
        The flags used (``HOST_CFLAGS`` then `extra_flags`), for a build manifest.

    Raises
    ------
    BuildError
        ``"host: compiling NAME.c failed: <first error line>"``, or the compiler is missing.
    """
    source = Path(source)
    cwd = source.parent
    flags = [*HOST_CFLAGS, *extra_flags]
    cmd = [host_compiler(), *flags, *[f"-I{d}" for d in include_dirs],
           "-c", source.name, "-o", os.path.relpath(obj, cwd)]
    run_tool(cmd, cwd, f"host: compiling {source.name}")
    return flags
