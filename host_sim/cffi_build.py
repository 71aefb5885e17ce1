"""Compile the generated ``NAME.c`` for the host with cffi (API mode) and load it.

The cdef is the ``NAME.cdef.h`` that the code generator renders from the same
context as the header, so it cannot drift from the C. Builds are cached by the
SHA-256 of the sources and flags, so repeated tests do not recompile.
"""
from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from pygen.codegen.render import HOST_CFLAGS
from pygen.core.errors import BuildError

# HOST_CFLAGS is re-exported: the strict flags every host build of generated C uses.
__all__ = ["HOST_CFLAGS", "HostController", "build_host_module", "cache_dir", "compile_cached"]


def cache_dir() -> Path:
    """Where built modules are kept: ``$PYGEN_CACHE`` or ``~/.cache/pygen/host``."""
    root = os.environ.get("PYGEN_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "pygen")
    path = Path(root) / "host"
    path.mkdir(parents=True, exist_ok=True)
    return path


@dataclass
class HostController:
    """A loaded cffi module with convenience wrappers around ``NAME_step``."""

    name: str
    ffi: Any
    lib: Any
    nx: int
    ne: int
    nu: int

    def new_state(self):
        s = self.ffi.new(f"{self.name}_state_t *")
        getattr(self.lib, f"{self.name}_init")(s)
        return s

    def step(self, state, e) -> tuple[list[float], int]:
        e_buf = self.ffi.new("float[]", [float(v) for v in e])
        u_buf = self.ffi.new("float[]", self.nu)
        status = getattr(self.lib, f"{self.name}_step")(state, e_buf, u_buf)
        return list(u_buf), int(status)


def _wrapper_cdef(name: str) -> str:
    # A batch runner in C: steps over an array without a Python call per step.
    return (
        f"int {name}_run_batch({name}_state_t *s, const float *e, float *u, int *status, int n);\n"
    )


def _wrapper_source(name: str, ne: int, nu: int) -> str:
    return (
        f'#include "{name}.h"\n'
        f"int {name}_run_batch({name}_state_t *s, const float *e, float *u, int *status, int n)\n"
        "{\n    int k;\n"
        f"    for (k = 0; k < n; ++k) {{\n"
        f"        status[k] = (int){name}_step(s, e + {ne} * k, u + {nu} * k);\n"
        "    }\n    return n;\n}\n"
    )


def build_host_module(files: dict[str, str], name: str, nx: int, ne: int, nu: int) -> HostController:
    """Build (or reuse) the cffi module for the generated ``files`` and import it."""
    header, source, cdef = files[f"{name}.h"], files[f"{name}.c"], files[f"{name}.cdef.h"]
    key = hashlib.sha256(
        "\0".join([header, source, cdef, " ".join(HOST_CFLAGS), sys.version]).encode()
    ).hexdigest()[:20]
    module = compile_cached(
        f"_pygen_{name}_{key}",
        cdef + _wrapper_cdef(name),
        _wrapper_source(name, ne, nu),
        files={f"{name}.h": header, f"{name}.c": source},
        strict_sources=[f"{name}.c"],
    )
    return HostController(name=name, ffi=module.ffi, lib=module.lib, nx=nx, ne=ne, nu=nu)


def compile_cached(
    module_name: str,
    cdef: str,
    source: str,
    *,
    files: dict[str, str],
    strict_sources: Sequence[str] = (),
    libraries: Sequence[str] = (),
) -> ModuleType:
    """Import the cffi module ``module_name`` from ``cache_dir() / module_name``,
    building it there first if it is not built yet.

    ``module_name`` must already carry the content hash of everything that goes
    into the build. A build writes ``files`` (name -> text) into a fresh temporary
    directory, compiles each of ``strict_sources`` (names among ``files``) on its
    own with :data:`HOST_CFLAGS` (cffi's glue code is not pedantic-clean, so it
    only gets ``-O2 -ffp-contract=off``), links the objects into the cffi module
    made from ``cdef`` and ``source`` and renames the directory into place; if a
    concurrent builder wins the rename, its build is used.
    """
    build_dir = cache_dir() / module_name
    existing = list(build_dir.glob(f"{module_name}*.so")) if build_dir.is_dir() else []
    if not existing:
        import cffi

        tmp = Path(tempfile.mkdtemp(prefix=module_name + ".", dir=cache_dir()))
        for fname, text in files.items():
            (tmp / fname).write_text(text)
        cc = os.environ.get("CC", "cc")
        objects = []
        for src_name in strict_sources:
            src = tmp / src_name
            obj = src.with_suffix(".o")
            proc = subprocess.run(
                [cc, *HOST_CFLAGS, "-fPIC", "-I", str(tmp), "-c", str(src), "-o", str(obj)],
                capture_output=True, text=True,
            )
            if proc.returncode != 0:
                first = next((l for l in proc.stderr.splitlines() if "error" in l), proc.stderr.strip())
                raise BuildError(f"host compile of {src.name} failed: {first}")
            objects.append(str(obj))
        ffi = cffi.FFI()
        ffi.cdef(cdef)
        ffi.set_source(
            module_name,
            source,
            include_dirs=[str(tmp)],
            extra_objects=objects,
            extra_compile_args=["-O2", "-ffp-contract=off"],
            libraries=list(libraries),
        )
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
