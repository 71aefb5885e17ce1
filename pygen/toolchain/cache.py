"""The one compile cache: cffi modules built once per content hash and reused.

A module's name carries the SHA-256 of everything that goes into its build (sources,
flags, Python version), so a cached build is reused only for identical inputs and
repeated test runs do not recompile. :func:`compile_cached` builds or loads one such
module from ``cache_dir()``; :func:`native_module` also keeps it for the rest of the
process (the emulator's native hooks: one build, many runners).
"""
from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import sys
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import ModuleType

import cffi

from pygen.core.resources import cache_root
from pygen.toolchain.compile import compile_host_object

__all__ = ["cache_dir", "content_key", "compile_cached", "native_module", "cdef_of"]

_LOADED: dict[str, ModuleType] = {}


def cache_dir() -> Path:
    """Where built modules are kept.

    Returns
    -------
    pathlib.Path
        ``$PYGEN_CACHE/host`` or ``~/.cache/pygen/host``, created if needed.
    """
    path = cache_root("host")
    path.mkdir(parents=True, exist_ok=True)
    return path


def content_key(parts: Sequence[str], length: int = 20) -> str:
    """Hex SHA-256 prefix of `parts` and the Python version, for a module name.

    Parameters
    ----------
    parts : sequence of str
        Everything that goes into the build.
    length : int, optional
        Hex digits kept.

    Returns
    -------
    str
    """
    return hashlib.sha256("\0".join([*parts, sys.version]).encode()).hexdigest()[:length]


def cdef_of(header: str) -> str:
    """A C header as cffi's ``cdef`` takes it: without preprocessor lines (guards, includes).

    Parameters
    ----------
    header : str
        Header text holding only declarations cffi understands.

    Returns
    -------
    str
    """
    return "\n".join(line for line in header.splitlines() if not line.lstrip().startswith("#")) + "\n"


def compile_cached(
    module_name: str,
    cdef: str,
    source: str,
    *,
    files: Mapping[str, str],
    strict_sources: Sequence[str] = (),
    libraries: Sequence[str] = (),
) -> ModuleType:
    """Import a cffi module from ``cache_dir() / module_name``, building it first if needed.

    A build writes `files` into a fresh temporary directory, compiles each of
    `strict_sources` on its own with :data:`~pygen.toolchain.targets.HOST_CFLAGS`
    (:func:`~pygen.toolchain.compile.compile_host_object`; cffi's glue code is not
    pedantic-clean, so it only gets ``-O2 -ffp-contract=off``), links the objects into
    the cffi module made from `cdef` and `source` and renames the directory into
    place; if a concurrent builder wins the rename, its build is used.

    Parameters
    ----------
    module_name : str
        Module name; it must already carry the content hash of everything that goes
        into the build (:func:`content_key`).
    cdef : str
        Declarations for cffi.
    source : str
        The C source of the module (cffi's ``set_source``).
    files : mapping of str to str
        File name to text, written next to `source` (headers, strict sources).
    strict_sources : sequence of str, optional
        Names among `files` compiled with the strict host flags.
    libraries : sequence of str, optional
        Libraries to link.

    Returns
    -------
    types.ModuleType
        The loaded module (``.ffi``, ``.lib``).

    Raises
    ------
    BuildError
        If a strict source does not compile (one line).
    """
    build_dir = cache_dir() / module_name
    existing = list(build_dir.glob(f"{module_name}*.so")) if build_dir.is_dir() else []
    if not existing:
        tmp = Path(tempfile.mkdtemp(prefix=module_name + ".", dir=cache_dir()))
        for fname, text in files.items():
            (tmp / fname).write_text(text)
        objects = []
        for src_name in strict_sources:
            obj = (tmp / src_name).with_suffix(".o")
            compile_host_object(tmp / src_name, obj, include_dirs=[tmp], extra_flags=["-fPIC"])
            objects.append(str(obj))
        ffi = cffi.FFI()
        ffi.cdef(cdef)
        ffi.set_source(module_name, source, include_dirs=[str(tmp)], extra_objects=objects,
                       extra_compile_args=["-O2", "-ffp-contract=off"], libraries=list(libraries))
        with open(os.devnull, "w") as devnull, contextlib.redirect_stdout(devnull):
            ffi.compile(tmpdir=str(tmp), verbose=False)
        try:
            tmp.rename(build_dir)
        except OSError:  # another process won the race; use its build
            pass
        existing = list(build_dir.glob(f"{module_name}*.so"))
    spec = importlib.util.spec_from_file_location(module_name, existing[0])
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def native_module(stem: str, header: Path, source: Path) -> ModuleType:
    """Build (once per process and content) a cffi module from a ``.h``/``.c`` pair.

    Parameters
    ----------
    stem : str
        Module name prefix; the content hash is appended.
    header : pathlib.Path
        Declarations (its preprocessor lines are dropped for the cdef, :func:`cdef_of`);
        the source includes it by file name.
    source : pathlib.Path
        The C source.

    Returns
    -------
    types.ModuleType
        The loaded module (``.ffi``, ``.lib``).
    """
    header_text = Path(header).read_text(encoding="utf-8")
    source_text = Path(source).read_text(encoding="utf-8")
    name = f"{stem}_{content_key([header_text, source_text], 16)}"
    if name not in _LOADED:
        _LOADED[name] = compile_cached(name, cdef_of(header_text), source_text,
                                       files={Path(header).name: header_text})
    return _LOADED[name]
