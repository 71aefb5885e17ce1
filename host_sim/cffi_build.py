"""Compile the generated ``NAME.c`` for the host with cffi (API mode) and load it.

The cdef is the ``NAME.cdef.h`` that the code generator renders from the same
context as the header, so it cannot drift from the C. Builds are cached by the
SHA-256 of the sources and flags (:mod:`pygen.toolchain.cache`), so repeated tests
do not recompile.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pygen.toolchain.cache import cache_dir, compile_cached, content_key
from pygen.toolchain.targets import HOST_CFLAGS

# HOST_CFLAGS, cache_dir and compile_cached are re-exported: host builds import them from here.
__all__ = ["HOST_CFLAGS", "HostController", "build_host_module", "cache_dir", "compile_cached"]


@dataclass
class HostController:
    """A loaded cffi module with convenience wrappers around ``NAME_step``.

    Attributes
    ----------
    name : str
        Controller name.
    ffi, lib : object
        The cffi module's ``ffi`` and ``lib`` (``lib.NAME_run_batch`` steps over arrays).
    nx, ne, nu : int
        States, inputs and outputs.
    """

    name: str
    ffi: Any
    lib: Any
    nx: int
    ne: int
    nu: int

    def new_state(self):
        """A new, initialised state (``NAME_init``).

        Returns
        -------
        cffi pointer
            ``NAME_state_t *`` owned by Python.
        """
        s = self.ffi.new(f"{self.name}_state_t *")
        getattr(self.lib, f"{self.name}_init")(s)
        return s

    def step(self, state, e) -> tuple[list[float], int]:
        """One ``NAME_step`` call.

        Parameters
        ----------
        state : cffi pointer
            From :meth:`new_state`.
        e : sequence of float
            The NE inputs.

        Returns
        -------
        u : list of float
            The NU outputs.
        status : int
            The step's status.
        """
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
    """Build (or reuse) the cffi module for the generated files and import it.

    Parameters
    ----------
    files : dict of str to str
        The generated files; ``NAME.h``, ``NAME.c`` and ``NAME.cdef.h`` are used.
    name : str
        Controller name.
    nx, ne, nu : int
        States, inputs and outputs.

    Returns
    -------
    HostController

    Raises
    ------
    BuildError
        If ``NAME.c`` does not compile clean under the strict host flags.
    """
    header, source, cdef = files[f"{name}.h"], files[f"{name}.c"], files[f"{name}.cdef.h"]
    key = content_key([header, source, cdef, " ".join(HOST_CFLAGS)])
    module = compile_cached(
        f"_pygen_{name}_{key}",
        cdef + _wrapper_cdef(name),
        _wrapper_source(name, ne, nu),
        files={f"{name}.h": header, f"{name}.c": source},
        strict_sources=[f"{name}.c"],
    )
    return HostController(name=name, ffi=module.ffi, lib=module.lib, nx=nx, ne=ne, nu=nu)
