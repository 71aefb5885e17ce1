"""The PIL image: the controller object linked with a small harness at the target's addresses.

The object the firmware links (``pygen build --out DIR`` leaves it at
``DIR/<target>/obj/controller/NAME.o``, compiled by
:func:`pygen.toolchain.compile.compile_object`) is linked with ``pil_harness.c``,
libgcc and newlib-nano's ``libc_nano`` into an ELF at the target's own flash and RAM
addresses (``pil.ld.in``), with no startup code.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from string import Template
from typing import Any

import numpy as np

from host_sim.pil.elf import SHF_ALLOC, SHF_EXEC, ElfFile, ObjectSizes, object_sizes, read_elf
from host_sim.pil.error import PilError
from host_sim.timing import TIMING_MODELS, TimingModel
from pygen.core.errors import BuildError
from pygen.toolchain.compile import compile_object
from pygen.toolchain.link import link_image
from pygen.toolchain.measure import stack_usage
from pygen.toolchain.targets import BARE_LDFLAGS, BARE_LIBS, load_target

__all__ = ["ENTRIES", "PilImage", "compile_controller", "step_stack_bytes", "build_image"]

_HERE = Path(__file__).resolve().parent
#: The steps the harness can call: ``NAME_step`` (float arrays) or ``NAME_step_q31`` (int32 arrays).
ENTRIES = ("step", "step_q31")


@dataclass(frozen=True)
class PilImage:
    """A linked PIL ELF and what the runner and the reports need from it.

    Attributes
    ----------
    target, name : str
        Target and controller name.
    elf, controller_object : pathlib.Path
        The image and the controller object linked into it.
    flash_origin, ram_origin, ram_bytes : int
        The target's memory map.
    segments : tuple of (int, bytes, int)
        Loadable segments ``(vaddr, bytes, memsz)``.
    symbols : dict of str to int
        Symbol addresses.
    code : tuple of (int, bytes)
        ``(address, instruction bytes)`` of the code regions, from the mapping symbols.
    nx, ne, nu, state_bytes : int
        The controller's dimensions and state size, read back from the image.
    sizes : ObjectSizes
        Sections of the controller object.
    step_stack : int or None
        ``NAME_step``'s frame from the ``.su`` file; ``None`` for objects without one.
    helper_flash : int
        libgcc/libc code the controller pulls in (soft-float, memcpy).
    harness_code : tuple of (int, int)
        ``[lo, hi)`` of the harness's own code (not counted).
    functions : tuple of (int, str)
        ``(entry address, name)`` of every function, sorted.
    entry : str
        The step the harness calls, one of :data:`ENTRIES`.
    """

    target: str
    name: str
    elf: Path
    controller_object: Path
    flash_origin: int
    ram_origin: int
    ram_bytes: int
    segments: tuple[tuple[int, bytes, int], ...]
    symbols: dict[str, int]
    code: tuple[tuple[int, bytes], ...]
    nx: int
    ne: int
    nu: int
    state_bytes: int
    sizes: ObjectSizes
    step_stack: int | None
    helper_flash: int
    harness_code: tuple[tuple[int, int], ...]
    functions: tuple[tuple[int, str], ...]
    entry: str = "step"

    @property
    def io_dtype(self) -> type:
        """type : Element type of the step's e and u arrays."""
        return np.int32 if self.entry == "step_q31" else np.float32

    @property
    def model(self) -> TimingModel:
        """TimingModel : The target's instruction timing tables."""
        return TIMING_MODELS[self.target]

    @property
    def thumb(self) -> bool:
        """bool : Whether the target runs Thumb code (the Cortex-M parts)."""
        return self.model.thumb

    @property
    def ram(self) -> int:
        """int : Controller RAM, the state struct plus the object's ``.data``/``.bss``."""
        return self.state_bytes + self.sizes.data + self.sizes.bss


def compile_controller(target: str, controller_dir: Path, name: str, out_dir: Path) -> Path:
    """Compile ``controller_dir/NAME.c`` exactly as the firmware build does.

    Parameters
    ----------
    target : str
        Target name.
    controller_dir : pathlib.Path
        Folder with the generated ``NAME.h`` / ``NAME.c``.
    name : str
        Controller name.
    out_dir : pathlib.Path
        Folder for ``NAME.o`` and ``NAME.su``.

    Returns
    -------
    pathlib.Path
        The object.
    """
    controller_dir = Path(controller_dir)
    return compile_object(target, controller_dir / f"{name}.c", Path(out_dir), [controller_dir])


def step_stack_bytes(obj: Path, name: str = "hinf") -> int | None:
    """Stack frame of ``NAME_step`` from GCC's ``-fstack-usage`` file next to an object.

    Parameters
    ----------
    obj : pathlib.Path
        The controller object.
    name : str, optional
        Controller name.

    Returns
    -------
    int or None
        The frame in bytes; ``None`` for an object without a ``.su`` file (e.g. from assembly).

    Raises
    ------
    PilError
        If the ``.su`` file cannot be read or has no entry for ``NAME_step``.
    """
    su = Path(obj).with_suffix(".su")
    if not su.exists():
        return None
    try:
        frame = stack_usage(su, f"{name}_step")
    except BuildError as exc:
        raise PilError(str(exc)) from None
    if frame is None:
        raise PilError(f"{su}: no entry for {name}_step")
    return frame


def _code_regions(elf: ElfFile, thumb: bool) -> tuple[tuple[int, bytes], ...]:
    want = "t" if thumb else "a"
    regions = []
    for sec in elf.sections:
        if not (sec.flags & SHF_ALLOC and sec.flags & SHF_EXEC) or not sec.size:
            continue
        lo, hi = sec.addr, sec.addr + sec.size
        marks = [(a, k) for a, k in elf.mapping if lo <= a < hi]
        for i, (a, kind) in enumerate(marks):
            end = marks[i + 1][0] if i + 1 < len(marks) else hi
            if kind == want and end > a:
                regions.append((a, sec.data[a - lo:end - lo]))
            elif kind in ("a", "t") and kind != want and end > a:
                raise PilError(f"{'ARM' if thumb else 'Thumb'} code at {a:#x} in a {'Thumb' if thumb else 'ARM'} image")
    merged: list[list[Any]] = []
    for a, data in sorted(regions):
        if merged and merged[-1][0] + len(merged[-1][1]) == a:
            merged[-1][1] += data
        else:
            merged.append([a, bytearray(data)])
    return tuple((a, bytes(d)) for a, d in merged)


def _function_entries(elf: ElfFile, lo: int, hi: int) -> tuple[tuple[int, str], ...]:
    """One name per code address that starts a sized symbol (``__aeabi_*`` preferred among aliases)."""
    names: dict[int, list[str]] = {}
    for name, (value, size) in elf.symbols.items():
        if size and lo <= value < hi and not name.startswith("$"):
            names.setdefault(value & ~1, []).append(name)
    pick = lambda ns: sorted(ns, key=lambda n: (not n.startswith("__aeabi"), len(n), n))[0]  # noqa: E731
    return tuple(sorted((addr, pick(ns)) for addr, ns in names.items()))


def _harness_defines(name: str, entry: str) -> dict[str, str]:
    upper = name.upper()
    return {
        "PIL_HEADER": f'"{name}.h"', "PIL_STATE_T": f"{name}_state_t", "PIL_STEP": f"{name}_{entry}",
        "PIL_IO": "int32_t" if entry == "step_q31" else "float",
        "PIL_NX": f"{upper}_NX", "PIL_NE": f"{upper}_NE", "PIL_NU": f"{upper}_NU",
    }


def _pil_info(elf: ElfFile, address: int, target: str) -> tuple[int, ...]:
    """The harness's ``pil_info`` words (NX, NE, NU, state bytes), read from the image."""
    for vaddr, data, _m in elf.segments:
        if vaddr <= address and address + 16 <= vaddr + len(data):
            return struct.unpack_from("<4I", data, address - vaddr)
    raise PilError(f"{target}: cannot read pil_info from the PIL image")


def build_image(target: str, controller_object: Path, include_dir: Path, name: str, out_dir: Path,
                entry: str = "step") -> PilImage:
    """Link ``controller_object`` with the PIL harness into ``out_dir/NAME_TARGET_pil.elf``.

    Parameters
    ----------
    target : str
        ``lpc2148``, ``cortex-m3`` or ``cortex-m4f``.
    controller_object : pathlib.Path
        The controller's ``NAME.o`` for that target (the firmware's object).
    include_dir : pathlib.Path
        Folder holding ``NAME.h`` (the harness includes it).
    name : str
        Controller name prefix.
    out_dir : pathlib.Path
        Where the harness object, linker script and ELF go.
    entry : str
        ``"step"`` (``NAME_step``, float arrays) or ``"step_q31"`` (the q31 build's
        integer entry, int32 arrays): the function the harness calls and times.

    Returns
    -------
    PilImage

    Raises
    ------
    PilError
        If the object is missing, `entry` is unknown or the image lacks a symbol.
    BuildError
        If the harness does not compile or the link fails.
    """
    spec = load_target(target)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    controller_object = Path(controller_object)
    if not controller_object.is_file():
        raise PilError(f"{target}: controller object {controller_object} does not exist")
    if entry not in ENTRIES:
        raise PilError(f"unknown PIL entry {entry!r}; choose step or step_q31")
    harness_o = compile_object(spec, _HERE / "pil_harness.c", out_dir / "obj", [Path(include_dir)],
                               _harness_defines(name, entry))
    ld = out_dir / "pil.ld"
    ld.write_text(Template((_HERE / "pil.ld.in").read_text(encoding="utf-8")).substitute(
        flash=f"{spec.flash_origin:#x}", flash_len=f"{spec.flash_bytes:#x}",
        ram=f"{spec.ram_origin:#x}", ram_len=f"{spec.ram_bytes:#x}"), encoding="utf-8")
    elf_path = out_dir / f"{name}_{target}_pil.elf"
    keep = [f"-Wl,-u,{s}" for s in (f"{name}_init", f"{name}_reset", f"{name}_{entry}", "pil_info", "pil_state")]
    link_image(spec, elf_path, [controller_object, harness_o], options=[*BARE_LDFLAGS, "-T", ld.name, *keep],
               libs=BARE_LIBS)
    elf = read_elf(elf_path)
    symbols = {k: v for k, (v, _s) in elf.symbols.items()}
    for needed in (f"{name}_{entry}", f"{name}_init", "pil_run", "pil_info", "pil_state"):
        if needed not in symbols:
            raise PilError(f"{target}: symbol {needed} missing from the PIL image")
    info = _pil_info(elf, symbols["pil_info"], target)
    own = set(read_elf(controller_object).symbols) | set(read_elf(harness_o).symbols)
    flash_hi = spec.flash_origin + spec.flash_bytes
    helpers = {v & ~1: size for k, (v, size) in elf.symbols.items()
               if k not in own and size and spec.flash_origin <= v < flash_hi}
    return PilImage(
        target=target, name=name, elf=elf_path, controller_object=controller_object,
        flash_origin=spec.flash_origin, ram_origin=spec.ram_origin, ram_bytes=spec.ram_bytes,
        segments=elf.segments, symbols=symbols, code=_code_regions(elf, TIMING_MODELS[target].thumb),
        nx=info[0], ne=info[1], nu=info[2], state_bytes=info[3],
        sizes=object_sizes(controller_object, name), step_stack=step_stack_bytes(controller_object, name),
        helper_flash=sum(helpers.values()),
        harness_code=tuple((v & ~1, (v & ~1) + size) for k, (v, size) in elf.symbols.items() if k == "pil_run"),
        functions=_function_entries(elf, spec.flash_origin, flash_hi), entry=entry,
    )
