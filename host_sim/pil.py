"""Processor-in-the-loop: run a target's controller object in the unicorn emulator.

The object the firmware links (``pygen build --out DIR`` leaves it at
``DIR/<target>/obj/controller/NAME.o``, compiled by :func:`pygen.toolchain.firmware.compile_object`)
is linked with a small harness, libgcc and newlib-nano's ``libc_nano`` into an
ELF at the target's own flash and RAM addresses, with no startup code. The ELF's
segments are loaded into unicorn (ARM state on an ARMv4T TI925T core for the
LPC2148's ARM7TDMI-S; Thumb M-class Cortex-M3/M4 with the FPU on for the others)
and functions are called directly: arguments in r0-r2, ``sp`` at the top of RAM,
``lr`` at a sentinel address where emulation stops.

Two ways to run:

:meth:`PilRunner.run`
    Bit-identity runs: the harness's ``pil_run`` loops over input arrays in
    emulator memory, so thousands of steps cost one ``emu_start`` and no hook.
:meth:`PilRunner.run_timed`
    One ``NAME_step`` call per period with a native (C, via cffi) block hook
    that counts instructions from capstone-decoded block lengths -- exact,
    including instructions inside Thumb IT blocks, which unicorn 2.1's
    per-instruction hook skips -- and applies the timing tables of
    :mod:`host_sim.timing` to the exact trace.

Example
-------
>>> img = build_image("cortex-m4f", obj, include_dir, "hinf", out)   # doctest: +SKIP
>>> run = PilRunner(img, timing=True)                                # doctest: +SKIP
>>> times = run.run_timed(e)                                         # doctest: +SKIP
>>> times.summary()["cycles"]                                        # doctest: +SKIP
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import struct
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from host_sim.cffi_build import compile_cached
from host_sim.plant_fast import nonlinear_plant
from host_sim.scenarios import get_scenario
from host_sim.simulate import CController, simulate
from host_sim.timing import COND_ALWAYS, InsnTiming, TIMING_MODELS, TimingModel, time_instructions
from pygen.core.errors import PygenError
from pygen.toolchain.firmware import compile_object, cross_compiler, load_target


__all__ = [
    "PilError",
    "ObjectSizes",
    "PilImage",
    "StepTimes",
    "RecordedInputs",
    "PilRunner",
    "ElfSection",
    "ElfFile",
    "read_elf",
    "object_sizes",
    "step_stack_bytes",
    "compile_controller",
    "build_image",
    "paper_inputs",
    "first_difference",
]

_IO_BASE = 0x60000000  # emulator-only region for the batch input/output arrays
_IO_SIZE = 0x100000
_STACK_PAINT = 0xA5
_STACK_PAINT_BYTES = 8192
_EMU_TIMEOUT_US = 20_000_000


class PilError(PygenError, RuntimeError):
    """The emulated controller could not be built, loaded or run."""


# --------------------------------------------------------------------------- ELF


@dataclass(frozen=True)
class ElfSection:
    """One section header of an ELF file, with its bytes (empty for NOBITS)."""

    name: str
    type: int
    flags: int
    addr: int
    size: int
    data: bytes


@dataclass(frozen=True)
class ElfFile:
    """What the PIL needs from an ELF32 little-endian file (no pyelftools dependency)."""

    sections: tuple[ElfSection, ...]
    segments: tuple[tuple[int, bytes, int], ...]  # (vaddr, file bytes, memsz) of PT_LOAD
    symbols: dict[str, tuple[int, int]]  # name -> (value, size)
    mapping: tuple[tuple[int, str], ...]  # ARM mapping symbols ($a, $t, $d), sorted


_SHF_WRITE, _SHF_ALLOC, _SHF_EXEC = 0x1, 0x2, 0x4
_SHT_NOBITS, _SHT_SYMTAB = 8, 2


def read_elf(path: Path) -> ElfFile:
    """Sections, PT_LOAD segments, symbols and ARM mapping symbols of an ELF32 file."""
    blob = Path(path).read_bytes()
    if blob[:4] != b"\x7fELF" or blob[4] != 1 or blob[5] != 1:
        raise PilError(f"{path}: not a little-endian ELF32 file")
    phoff, shoff = struct.unpack_from("<II", blob, 28)
    phentsize, phnum, shentsize, shnum, shstrndx = struct.unpack_from("<HHHHH", blob, 42)
    raw = [struct.unpack_from("<10I", blob, shoff + i * shentsize) for i in range(shnum)]
    names = raw[shstrndx] if shnum else None

    def cstr(table_off: int, off: int) -> str:
        end = blob.index(b"\0", table_off + off)
        return blob[table_off + off:end].decode()

    sections = []
    for sh in raw:
        name = cstr(names[4], sh[0]) if names else ""
        data = b"" if sh[1] == _SHT_NOBITS else blob[sh[4]:sh[4] + sh[5]]
        sections.append(ElfSection(name, sh[1], sh[2], sh[3], sh[5], data))
    segments = []
    for i in range(phnum):
        p_type, p_off, p_vaddr, _, p_filesz, p_memsz, _, _ = struct.unpack_from("<8I", blob, phoff + i * phentsize)
        if p_type == 1 and p_memsz:
            segments.append((p_vaddr, blob[p_off:p_off + p_filesz], p_memsz))
    symbols: dict[str, tuple[int, int]] = {}
    mapping = []
    for sh in raw:
        if sh[1] != _SHT_SYMTAB:
            continue
        strtab = raw[sh[6]][4]
        for j in range(sh[5] // 16):
            st_name, value, size, _info, _other, shndx = struct.unpack_from("<IIIBBH", blob, sh[4] + j * 16)
            name = cstr(strtab, st_name) if st_name else ""
            if name[:2] in ("$a", "$t", "$d") and (len(name) == 2 or name[2] == "."):
                if shndx and shndx < len(sections) and sections[shndx].flags & _SHF_EXEC:
                    mapping.append((value, name[1]))
            elif name and shndx:
                symbols.setdefault(name, (value, size))
    return ElfFile(tuple(sections), tuple(segments), symbols, tuple(sorted(set(mapping))))


@dataclass(frozen=True)
class ObjectSizes:
    """Section sizes of one relocatable object, in bytes."""

    text: int
    rodata: int
    data: int
    bss: int
    step_text: int  # the step function's own section

    @property
    def flash(self) -> int:
        """Code plus constants: ``text + rodata`` (``.data`` initialisers excluded; 0 here)."""
        return self.text + self.rodata


def object_sizes(obj: Path, name: str = "hinf") -> ObjectSizes:
    """Allocated section sizes of ``obj`` (an ``arm-none-eabi-gcc -c`` output)."""
    text = rodata = data = bss = step = 0
    for s in read_elf(obj).sections:
        if not s.flags & _SHF_ALLOC:
            continue
        if s.flags & _SHF_EXEC:
            text += s.size
        elif s.type == _SHT_NOBITS:
            bss += s.size
        elif s.flags & _SHF_WRITE:
            data += s.size
        else:
            rodata += s.size
        if s.name == f".text.{name}_step":
            step = s.size
    return ObjectSizes(text, rodata, data, bss, step)


def step_stack_bytes(obj: Path, name: str = "hinf") -> int | None:
    """Stack frame of ``NAME_step`` from GCC's ``-fstack-usage`` file next to ``obj``
    (``None`` for an object without one, e.g. from assembly)."""
    su = Path(obj).with_suffix(".su")
    if not su.exists():
        return None
    try:
        lines = su.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise PilError(f"cannot read {su}: {exc.strerror}") from None
    for line in lines:
        parts = line.split("\t")
        if len(parts) >= 2 and parts[0].rsplit(":", 1)[-1] == f"{name}_step":
            return int(parts[1])
    raise PilError(f"{su}: no entry for {name}_step")


# --------------------------------------------------------------------------- build

_HARNESS = """\
/* PIL harness (host_sim.pil): steps {name}_step over arrays in emulator memory. */
#include "{name}.h"

const uint32_t pil_info[4] = {{ {NAME}_NX, {NAME}_NE, {NAME}_NU, (uint32_t)sizeof({name}_state_t) }};
{name}_state_t pil_state;

int32_t pil_run(const {io} *e, {io} *u, int32_t *status, int32_t n);

int32_t pil_run(const {io} *e, {io} *u, int32_t *status, int32_t n)
{{
    int32_t k;
    for (k = 0; k < n; ++k) {{
        status[k] = (int32_t){name}_{entry}(&pil_state, e + {NAME}_NE * k, u + {NAME}_NU * k);
    }}
    return n;
}}
"""

_LINKER_SCRIPT = """\
/* PIL image (host_sim.pil): controller + harness + libgcc/libc_nano, no startup code. */
ENTRY(pil_run)
MEMORY
{{
    FLASH (rx)  : ORIGIN = {flash:#x}, LENGTH = {flash_len:#x}
    RAM   (rwx) : ORIGIN = {ram:#x}, LENGTH = {ram_len:#x}
}}
SECTIONS
{{
    .text : {{ *(.text*) *(.rodata*) . = ALIGN(4); }} > FLASH
    .data : {{ *(.data*) . = ALIGN(4); }} > RAM
    .bss (NOLOAD) : {{ *(.bss*) *(COMMON) . = ALIGN(4); }} > RAM
    /DISCARD/ : {{ *(.ARM.exidx*) *(.ARM.extab*) }}
}}
"""


@dataclass(frozen=True)
class PilImage:
    """A linked PIL ELF and what the runner and the reports need from it."""

    target: str
    name: str
    elf: Path
    controller_object: Path
    flash_origin: int
    ram_origin: int
    ram_bytes: int
    segments: tuple[tuple[int, bytes, int], ...]
    symbols: dict[str, int]
    code: tuple[tuple[int, bytes], ...]  # (address, instruction bytes) from the mapping symbols
    nx: int
    ne: int
    nu: int
    state_bytes: int
    sizes: ObjectSizes
    step_stack: int | None  # from the .su file; None for objects without one
    helper_flash: int  # libgcc/libc code the controller pulls in (soft-float, memcpy)
    harness_code: tuple[tuple[int, int], ...]  # [lo, hi) of the harness's own code (not counted)
    functions: tuple[tuple[int, str], ...]  # (entry address, name) of every function, sorted
    entry: str = "step"  # the step the harness calls: NAME_step (float) or NAME_step_q31 (int32)

    @property
    def io_dtype(self) -> type:
        """Element type of the step's e and u arrays."""
        return np.int32 if self.entry == "step_q31" else np.float32

    @property
    def model(self) -> TimingModel:
        return TIMING_MODELS[self.target]

    @property
    def thumb(self) -> bool:
        return self.model.thumb

    @property
    def ram(self) -> int:
        """Controller RAM: the state struct plus the object's ``.data``/``.bss``."""
        return self.state_bytes + self.sizes.data + self.sizes.bss


def compile_controller(target: str, controller_dir: Path, name: str, out_dir: Path) -> Path:
    """Compile ``controller_dir/NAME.c`` exactly as :func:`pygen.toolchain.firmware.build_firmware` does."""

    controller_dir = Path(controller_dir)
    return compile_object(target, controller_dir / f"{name}.c", Path(out_dir), [controller_dir])


def _code_regions(elf: ElfFile, thumb: bool) -> tuple[tuple[int, bytes], ...]:
    want = "t" if thumb else "a"
    regions = []
    for sec in elf.sections:
        if not (sec.flags & _SHF_ALLOC and sec.flags & _SHF_EXEC) or not sec.size:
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
    """

    spec = load_target(target)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    controller_object = Path(controller_object)
    if not controller_object.is_file():
        raise PilError(f"{target}: controller object {controller_object} does not exist")
    harness_c = out_dir / "pil_harness.c"
    if entry not in ("step", "step_q31"):
        raise PilError(f"unknown PIL entry {entry!r}; choose step or step_q31")
    io = "int32_t" if entry == "step_q31" else "float"
    harness_c.write_text(_HARNESS.format(name=name, NAME=name.upper(), entry=entry, io=io), encoding="utf-8")
    harness_o = compile_object(spec, harness_c, out_dir / "obj", [Path(include_dir)])
    ld = out_dir / "pil.ld"
    ld.write_text(_LINKER_SCRIPT.format(
        flash=spec.flash_origin, flash_len=spec.flash_bytes, ram=spec.ram_origin, ram_len=spec.ram_bytes,
    ), encoding="utf-8")
    elf_path = out_dir / f"{name}_{target}_pil.elf"
    keep = [f"-Wl,-u,{s}" for s in (f"{name}_init", f"{name}_reset", f"{name}_{entry}", "pil_info", "pil_state")]
    cmd = [
        cross_compiler(), *spec.cpu_flags, "-nostartfiles", "-nostdlib", "-T", str(ld),
        "-Wl,--gc-sections", "-Wl,--build-id=none", *keep, str(controller_object), str(harness_o),
        "-Wl,--start-group", "-lgcc", "-lc_nano", "-Wl,--end-group", "-o", str(elf_path),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, LC_ALL="C"))
    if proc.returncode != 0:
        detail = next((l for l in proc.stderr.splitlines() if "error" in l.lower() or "undefined" in l), proc.stderr.strip())
        raise PilError(f"{target}: linking the PIL image failed: {detail}")
    elf = read_elf(elf_path)
    thumb = TIMING_MODELS[target].thumb
    symbols = {k: v for k, (v, _s) in elf.symbols.items()}
    for needed in (f"{name}_{entry}", f"{name}_init", "pil_run", "pil_info", "pil_state"):
        if needed not in symbols:
            raise PilError(f"{target}: symbol {needed} missing from the PIL image")
    info_addr = symbols["pil_info"]
    info = None
    for vaddr, data, _m in elf.segments:
        if vaddr <= info_addr and info_addr + 16 <= vaddr + len(data):
            info = struct.unpack_from("<4I", data, info_addr - vaddr)
    if info is None:
        raise PilError(f"{target}: cannot read pil_info from the PIL image")
    own = set(read_elf(controller_object).symbols) | set(read_elf(harness_o).symbols)
    flash_hi = spec.flash_origin + spec.flash_bytes
    helpers = {v & ~1: size for k, (v, size) in elf.symbols.items()
               if k not in own and size and spec.flash_origin <= v < flash_hi}
    return PilImage(
        target=target, name=name, elf=elf_path, controller_object=controller_object,
        flash_origin=spec.flash_origin, ram_origin=spec.ram_origin, ram_bytes=spec.ram_bytes,
        segments=elf.segments, symbols=symbols, code=_code_regions(elf, thumb),
        nx=info[0], ne=info[1], nu=info[2], state_bytes=info[3],
        sizes=object_sizes(controller_object, name), step_stack=step_stack_bytes(controller_object, name),
        helper_flash=sum(helpers.values()),
        harness_code=tuple((v & ~1, (v & ~1) + size) for k, (v, size) in elf.symbols.items() if k == "pil_run"),
        functions=_function_entries(elf, spec.flash_origin, flash_hi), entry=entry,
    )


# --------------------------------------------------------------------------- native block counter

_COUNTER_CDEF = """
typedef struct {
    uint64_t base;
    uint32_t nslots;
    uint32_t *ord;
    uint32_t *pre;
    int32_t *first_adj;
    uint32_t *taken_end;
    uint8_t *start;
    uint16_t *func_of;
    uint64_t *func_insns;
    uint64_t *func_cycles;
    uint64_t insns, cycles, blocks, outside, approx;
    uint64_t prev_end;
    uint32_t prev_taken;
    uint32_t prev_func;
    void *reg_read;
    int32_t flags_reg;
    uint64_t step_entry;
    uint64_t *mark_insns;
    uint64_t *mark_cycles;
    uint32_t mark_cap;
    uint32_t nmarks;
} pil_acc_t;
typedef struct {
    pil_acc_t *acc;
    int32_t kind;
    int32_t cond;
    uint32_t add;
    int32_t rs_reg;
    int32_t mul_signed;
    int32_t nslots;
    int32_t slot_cond[4];
    uint32_t slot_add[4];
    uint32_t approx;
    uint32_t func;
} pil_dyn_t;
void pil_block_hook(void *uc, uint64_t address, uint32_t size, void *user_data);
void pil_dyn_hook(void *uc, uint64_t address, uint32_t size, void *user_data);
void pil_clear(pil_acc_t *a);
void pil_finish(pil_acc_t *a, uint64_t pc);
"""

_COUNTER_SOURCE = r"""
#include <stdint.h>
""" + _COUNTER_CDEF + r"""
typedef int (*pil_reg_read_t)(void *uc, int regid, void *value);

/* ARM condition field (0..14) against NZCV in bits 31..28 of the PSR. */
static int pil_cond(int32_t cond, uint32_t psr)
{
    int n = (int)((psr >> 31) & 1u), z = (int)((psr >> 30) & 1u);
    int c = (int)((psr >> 29) & 1u), v = (int)((psr >> 28) & 1u);
    int r;
    switch (cond >> 1) {
    case 0: r = z; break;
    case 1: r = c; break;
    case 2: r = n; break;
    case 3: r = v; break;
    case 4: r = c && !z; break;
    case 5: r = n == v; break;
    case 6: r = !z && n == v; break;
    default: return 1;
    }
    return (cond & 1) ? !r : r;
}

/* ARM7TDMI multiplier early termination: m = 1..4 from the multiplier operand. */
static uint32_t pil_mul_m(uint32_t rs, int32_t is_signed)
{
    uint32_t m, shift;
    for (m = 1, shift = 8; m <= 3; ++m, shift += 8) {
        uint32_t top = rs >> shift;
        if (top == 0u || (is_signed && top == (0xFFFFFFFFu >> shift))) {
            return m;
        }
    }
    return 4u;
}

static void pil_add(pil_acc_t *a, uint32_t func, uint64_t insns, uint64_t cycles)
{
    a->insns += insns;
    a->cycles += cycles;
    if (a->func_cycles) {
        a->func_insns[func] += insns;
        a->func_cycles[func] += cycles;
    }
}

void pil_block_hook(void *uc, uint64_t address, uint32_t size, void *user_data)
{
    pil_acc_t *a = (pil_acc_t *)user_data;
    uint64_t s, e;
    (void)uc;
    if (a->prev_end != 0u && address != a->prev_end) {
        pil_add(a, a->prev_func, 0u, a->prev_taken);   /* the previous block's exit was taken */
    }
    if (address == a->step_entry && a->nmarks < a->mark_cap) {
        a->mark_insns[a->nmarks] = a->insns;   /* totals before step number nmarks */
        a->mark_cycles[a->nmarks] = a->cycles;
        a->nmarks++;
    }
    if (address < a->base || (size & 1u) != 0u) {
        a->outside++;
        a->prev_end = 0u;
        return;
    }
    s = (address - a->base) >> 1;
    e = s + (size >> 1);
    if (e > a->nslots || !a->start[s]) {
        a->outside++;
        a->prev_end = 0u;
        return;
    }
    pil_add(a, a->func_of[s], a->ord[e] - a->ord[s],
            (uint64_t)((int64_t)(a->pre[e] - a->pre[s]) + a->first_adj[s]));
    a->blocks++;
    a->prev_end = address + size;
    a->prev_taken = a->taken_end[e];
    a->prev_func = a->func_of[s];
}

void pil_dyn_hook(void *uc, uint64_t address, uint32_t size, void *user_data)
{
    pil_dyn_t *d = (pil_dyn_t *)user_data;
    pil_acc_t *a = d->acc;
    pil_reg_read_t rd = (pil_reg_read_t)a->reg_read;
    uint32_t psr = 0u, rs = 0u;
    uint64_t extra = 0u;
    int32_t i;
    (void)address; (void)size;
    rd(uc, a->flags_reg, &psr);
    if (d->kind == 0) {                       /* conditional and/or multiply */
        if (pil_cond(d->cond, psr)) {
            extra = d->add;
            if (d->rs_reg >= 0) {
                rd(uc, d->rs_reg, &rs);
                extra += pil_mul_m(rs, d->mul_signed);
            }
        }
    } else {                                  /* IT instruction: its slots' conditions */
        for (i = 0; i < d->nslots; ++i) {
            if (pil_cond(d->slot_cond[i], psr)) {
                extra += d->slot_add[i];
            }
        }
        a->approx += d->approx;
    }
    pil_add(a, d->func, 0u, extra);
}

void pil_clear(pil_acc_t *a)
{
    a->insns = a->cycles = a->blocks = a->outside = a->approx = 0u;
    a->prev_end = 0u;
    a->prev_taken = 0u;
    a->nmarks = 0u;
}

void pil_finish(pil_acc_t *a, uint64_t pc)
{
    if (a->prev_end != 0u && pc != a->prev_end) {
        pil_add(a, a->prev_func, 0u, a->prev_taken);
    }
    a->prev_end = 0u;
}
"""

_COUNTER_MODULE: Any = None


def _counter_module():
    """The cffi module with the block counter (built once, cached like the host builds)."""
    global _COUNTER_MODULE
    if _COUNTER_MODULE is None:
        key = hashlib.sha256((_COUNTER_SOURCE + sys.version).encode()).hexdigest()[:16]
        _COUNTER_MODULE = compile_cached(f"_pygen_pil_counter_{key}", _COUNTER_CDEF, _COUNTER_SOURCE, files={})
    return _COUNTER_MODULE


def _uc_reg_ids():
    from unicorn import arm_const as a

    ids = {f"r{i}": getattr(a, f"UC_ARM_REG_R{i}") for i in range(13)}
    ids.update(sb=a.UC_ARM_REG_R9, sl=a.UC_ARM_REG_R10, fp=a.UC_ARM_REG_R11, ip=a.UC_ARM_REG_R12,
               sp=a.UC_ARM_REG_SP, lr=a.UC_ARM_REG_LR, pc=a.UC_ARM_REG_PC)
    return ids


@dataclass
class _Counter:
    """Tables and hooks of the native counter for one emulator instance."""

    ffi: Any
    lib: Any
    acc: Any
    keep: list = field(default_factory=list)


def _install_counter(uc, image: PilImage, thumb: bool) -> _Counter:
    """Time every instruction of the image, build the counter's tables and register the
    native hooks. The hooks are C functions, registered through the unicorn binding's
    own ctypes handles (``uclib.uc_hook_add`` on ``Uc._uch``; unicorn is pinned to 2.1),
    so no Python runs per block."""
    from unicorn import UC_HOOK_BLOCK, UC_HOOK_CODE
    from unicorn import arm_const as a
    from unicorn.unicorn_py3 import unicorn as ucmod

    mod = _counter_module()
    ffi, lib = mod.ffi, mod.lib
    timings: list[InsnTiming] = []
    for addr, data in image.code:
        timings += time_instructions(image.model, data, addr)
    # the harness loop is not part of a step: its blocks count as "outside"
    timings = [t for t in timings if not any(lo <= t.address < hi for lo, hi in image.harness_code)]
    base = min(t.address for t in timings)
    end = max(t.address + t.size for t in timings)
    nslots = (end - base) // 2
    cnt = np.zeros(nslots + 1, dtype=np.uint32)
    inc = np.zeros(nslots + 1, dtype=np.int64)
    first_adj = np.zeros(nslots, dtype=np.int32)
    taken_end = np.zeros(nslots + 1, dtype=np.uint32)
    start = np.zeros(nslots, dtype=np.uint8)
    entries = [a_ for a_, _n in image.functions]
    func_of = np.zeros(nslots, dtype=np.uint16)
    regs = _uc_reg_ids()

    def func_index(address: int) -> int:
        return max(0, int(np.searchsorted(entries, address, side="right")) - 1)

    dyn: list[dict] = []
    it_rec: dict | None = None
    it_flags_set = False
    for t in timings:
        s = (t.address - base) // 2
        e = s + t.size // 2
        start[s] = 1
        cnt[s] = 1
        func_of[s] = func_index(t.address)
        first, seq = t.pass_first, t.pass_seq
        taken = 0
        if t.is_it:
            it_rec = {"kind": 1, "address": t.address, "slots": [], "approx": 0}
            it_flags_set = False
        in_it = t.in_it and it_rec is not None
        if t.writes_pc:
            # not-taken cost in the block sum; the rest when the block exits elsewhere
            first = seq = t.fail
            taken = t.pass_seq - t.fail
        elif t.mul_rs is not None:
            dyn.append({"kind": 0, "address": t.address, "cond": t.cond, "add": t.pass_seq - t.fail,
                        "rs": regs[t.mul_rs], "signed": t.mul_signed})
            first = seq = t.fail
        elif t.cond != COND_ALWAYS and (t.pass_seq != t.fail or t.pass_first != t.fail):
            if not thumb:
                dyn.append({"kind": 0, "address": t.address, "cond": t.cond, "add": t.pass_seq - t.fail,
                            "rs": -1, "signed": False})
                first = seq = t.fail
            elif not in_it:
                raise PilError(f"conditional instruction outside an IT block at {t.address:#x}: {t.text}")
            elif not it_flags_set:
                it_rec["slots"].append((t.cond, t.pass_seq - t.fail))
                first = seq = t.fail
            else:  # flags changed earlier in the IT block: charge the executed cost, count it
                it_rec["approx"] += 1
        if in_it and t.sets_flags:
            it_flags_set = True
        if it_rec is not None and t.is_it:
            dyn.append(it_rec)
        inc[s] = seq
        first_adj[s] = first - seq
        taken_end[e] = taken
    ord_ = np.concatenate([[0], np.cumsum(cnt[:-1])]).astype(np.uint32)
    pre = np.concatenate([[0], np.cumsum(inc[:-1])]).astype(np.int64)
    if pre.max(initial=0) >= 2**32:
        raise PilError("timing tables overflow")
    arrays = {
        "ord": ffi.new("uint32_t[]", [int(v) for v in ord_]),
        "pre": ffi.new("uint32_t[]", [int(v) for v in pre]),
        "first_adj": ffi.new("int32_t[]", [int(v) for v in first_adj]),
        "taken_end": ffi.new("uint32_t[]", [int(v) for v in taken_end]),
        "start": ffi.new("uint8_t[]", bytes(start)),
        "func_of": ffi.new("uint16_t[]", [int(v) for v in func_of]),
        "func_insns": ffi.new("uint64_t[]", max(1, len(entries))),
        "func_cycles": ffi.new("uint64_t[]", max(1, len(entries))),
    }
    acc = ffi.new("pil_acc_t *")
    acc.base, acc.nslots = base, nslots
    for k, v in arrays.items():
        setattr(acc, k, v)
    acc.reg_read = ffi.cast("void *", ctypes.cast(ucmod.uclib.uc_reg_read, ctypes.c_void_p).value)
    acc.flags_reg = a.UC_ARM_REG_XPSR if thumb else a.UC_ARM_REG_CPSR
    acc.step_entry = image.symbols[f"{image.name}_{image.entry}"] & ~1
    counter = _Counter(ffi, lib, acc, keep=list(arrays.values()))

    def hook(kind: int, fn: str, user: Any, begin: int, end: int) -> None:
        h = ucmod.uc_hook_h()
        fp = int(ffi.cast("uintptr_t", ffi.addressof(lib, fn)))
        ud = int(ffi.cast("uintptr_t", user))
        err = ucmod.uclib.uc_hook_add(uc._uch, ctypes.byref(h), kind, fp, ud, ctypes.c_uint64(begin), ctypes.c_uint64(end))
        if err:
            raise PilError(f"uc_hook_add failed with error {err}")
        counter.keep.append(h)

    hook(UC_HOOK_BLOCK, "pil_block_hook", acc, 1, 0)
    recs = ffi.new("pil_dyn_t[]", max(1, len(dyn)))
    counter.keep.append(recs)
    for i, d in enumerate(dyn):
        r = recs[i]
        r.acc = acc
        r.kind = d["kind"]
        r.func = func_index(d["address"])
        if d["kind"] == 0:
            r.cond, r.add, r.rs_reg, r.mul_signed = d["cond"], d["add"], d["rs"], int(d["signed"])
        else:
            if not d["slots"] and not d["approx"]:
                continue
            r.nslots = len(d["slots"])
            for j, (c, add) in enumerate(d["slots"]):
                r.slot_cond[j], r.slot_add[j] = c, add
            r.approx = d["approx"]
        hook(UC_HOOK_CODE, "pil_dyn_hook", recs + i, d["address"], d["address"])
    return counter


# --------------------------------------------------------------------------- runner


@dataclass(frozen=True)
class StepTimes:
    """Per-step instruction counts (exact) and cycle estimates of ``NAME_step``."""

    instructions: np.ndarray
    cycles: np.ndarray
    outputs: np.ndarray
    status: np.ndarray
    approx: int  # IT-slot costs charged as executed because flags changed inside the block
    functions: dict[str, tuple[int, int]] = field(default_factory=dict)  # name: (insns, cycles) over the run

    def summary(self) -> dict[str, dict[str, float]]:
        """``{"instructions": {min, median, max}, "cycles": {...}}``."""
        return {
            key: {"min": int(v.min()), "median": float(np.median(v)), "max": int(v.max())}
            for key, v in (("instructions", self.instructions), ("cycles", self.cycles))
        }


class PilRunner:
    """A loaded PIL image in its own unicorn instance; state lives in emulated RAM.

    Parameters
    ----------
    image : PilImage
        From :func:`build_image`.
    timing : bool
        Install the native block counter (needed by :meth:`run_timed`).
    """

    def __init__(self, image: PilImage, *, timing: bool = False) -> None:
        from unicorn import UC_ARCH_ARM, UC_MODE_ARM, UC_MODE_MCLASS, UC_MODE_THUMB, Uc
        from unicorn import arm_const as a

        self.image = image
        self.thumb = image.thumb
        uc = Uc(UC_ARCH_ARM, (UC_MODE_THUMB | UC_MODE_MCLASS) if self.thumb else UC_MODE_ARM)
        if self.thumb:
            uc.ctl_set_cpu_model(a.UC_CPU_ARM_CORTEX_M4 if image.target == "cortex-m4f" else a.UC_CPU_ARM_CORTEX_M3)
        else:
            uc.ctl_set_cpu_model(a.UC_CPU_ARM_TI925T)  # ARMv4T, as the ARM7TDMI-S
        code_end = max(v + m for v, _d, m in image.segments if v < image.ram_origin) if image.segments else image.flash_origin
        self._sentinel = (code_end + 15) & ~15
        flash_len = ((self._sentinel + 16 - image.flash_origin) + 0xFFFF) & ~0xFFFF
        uc.mem_map(image.flash_origin, flash_len)
        uc.mem_map(image.ram_origin, (image.ram_bytes + 0xFFFF) & ~0xFFFF)
        uc.mem_map(_IO_BASE, _IO_SIZE)
        for vaddr, data, memsz in image.segments:
            uc.mem_write(vaddr, data + bytes(memsz - len(data)))
        uc.mem_write(self._sentinel, b"\xfe\xe7\x00\xbf" if self.thumb else struct.pack("<I", 0xEAFFFFFE))
        self._stack_top = (image.ram_origin + image.ram_bytes) & ~7
        bss_end = max((v + m for v, _d, m in image.segments if v >= image.ram_origin), default=image.ram_origin)
        self._paint_lo = max(bss_end, self._stack_top - _STACK_PAINT_BYTES)
        uc.mem_write(self._paint_lo, bytes([_STACK_PAINT]) * (self._stack_top - self._paint_lo))
        if image.target == "cortex-m4f":
            uc.reg_write(a.UC_ARM_REG_C1_C0_2, uc.reg_read(a.UC_ARM_REG_C1_C0_2) | (0xF << 20))  # CPACR CP10/CP11
            uc.reg_write(a.UC_ARM_REG_FPSCR, 0)  # round to nearest, no flush-to-zero, no default NaN
        self.uc = uc
        self._a = a
        self.counter = _install_counter(uc, image, self.thumb) if timing else None
        self.state = image.symbols["pil_state"]
        self._u_addr = _IO_BASE + ((4 * image.ne + 15) & ~15)
        self.init()

    # -- calls -------------------------------------------------------------
    def call(self, function: str, *args: int) -> int:
        """Call ``function`` (a symbol of the image) with integer arguments; returns r0."""
        a = self._a
        regs = (a.UC_ARM_REG_R0, a.UC_ARM_REG_R1, a.UC_ARM_REG_R2, a.UC_ARM_REG_R3)
        for reg, value in zip(regs, args):
            self.uc.reg_write(reg, value & 0xFFFFFFFF)
        self.uc.reg_write(a.UC_ARM_REG_SP, self._stack_top)
        self.uc.reg_write(a.UC_ARM_REG_LR, self._sentinel | int(self.thumb))
        entry = self.image.symbols[function] | int(self.thumb)
        self.uc.emu_start(entry, self._sentinel, timeout=_EMU_TIMEOUT_US)
        pc = self.uc.reg_read(a.UC_ARM_REG_PC) & ~1
        if pc != self._sentinel:
            raise PilError(f"{self.image.target}: {function} did not return (pc {pc:#x})")
        return self.uc.reg_read(a.UC_ARM_REG_R0)

    def init(self) -> None:
        self.call(f"{self.image.name}_init", self.state)

    def reset(self) -> None:
        self.call(f"{self.image.name}_reset", self.state)

    def step(self, e) -> tuple[np.ndarray, int]:
        """One ``NAME_step``: returns (u as float32, status)."""
        img = self.image
        self.uc.mem_write(_IO_BASE, np.ascontiguousarray(e, dtype=np.float32).tobytes())
        status = self.call(f"{img.name}_step", self.state, _IO_BASE, self._u_addr)
        u = np.frombuffer(bytes(self.uc.mem_read(self._u_addr, 4 * img.nu)), dtype=np.float32).copy()
        return u, _signed(status)

    def run(self, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step through every row of ``e`` (n, NE) inside the emulator; returns (u (n, NU), status (n,))."""
        img = self.image
        e = np.ascontiguousarray(e, dtype=img.io_dtype).reshape(-1, img.ne)
        n = len(e)
        per = 4 * (img.ne + img.nu + 1)
        chunk = _IO_SIZE // per
        u = np.empty((n, img.nu), dtype=img.io_dtype)
        st = np.empty(n, dtype=np.int32)
        for k0 in range(0, n, chunk):
            block = e[k0:k0 + chunk]
            m = len(block)
            eu, uu, su = _IO_BASE, _IO_BASE + 4 * img.ne * m, _IO_BASE + 4 * (img.ne + img.nu) * m
            self.uc.mem_write(eu, block.tobytes())
            self.call("pil_run", eu, uu, su, m)
            u[k0:k0 + m] = np.frombuffer(bytes(self.uc.mem_read(uu, 4 * img.nu * m)), dtype=img.io_dtype).reshape(m, img.nu)
            st[k0:k0 + m] = np.frombuffer(bytes(self.uc.mem_read(su, 4 * m)), dtype=np.int32)
        return u, st

    def run_timed(self, e: np.ndarray) -> StepTimes:
        """Like :meth:`run`, counting the instructions and estimating the cycles of every step.

        The harness loop runs inside the emulator; the native block hook notes
        the running totals each time ``NAME_step`` is entered, and the harness's
        own blocks are not counted, so each step's figures cover exactly
        ``NAME_step`` and the helpers it calls, its return included.
        """
        if self.counter is None:
            raise PilError("run_timed needs PilRunner(image, timing=True)")
        img = self.image
        e = np.ascontiguousarray(e, dtype=img.io_dtype).reshape(-1, img.ne)
        n = len(e)
        ffi, lib, acc = self.counter.ffi, self.counter.lib, self.counter.acc
        per = 4 * (img.ne + img.nu + 1)
        chunk = _IO_SIZE // per
        insns = np.empty(n, dtype=np.int64)
        cycles = np.empty(n, dtype=np.int64)
        u = np.empty((n, img.nu), dtype=img.io_dtype)
        st = np.empty(n, dtype=np.int32)
        approx = 0
        nf = max(1, len(img.functions))
        ffi.memmove(acc.func_insns, bytes(8 * nf), 8 * nf)
        ffi.memmove(acc.func_cycles, bytes(8 * nf), 8 * nf)
        for k0 in range(0, n, chunk):
            block = e[k0:k0 + chunk]
            m = len(block)
            marks_i = ffi.new("uint64_t[]", m + 1)
            marks_c = ffi.new("uint64_t[]", m + 1)
            lib.pil_clear(acc)
            acc.mark_insns, acc.mark_cycles, acc.mark_cap = marks_i, marks_c, m
            eu, uu, su = _IO_BASE, _IO_BASE + 4 * img.ne * m, _IO_BASE + 4 * (img.ne + img.nu) * m
            self.uc.mem_write(eu, block.tobytes())
            try:
                self.call("pil_run", eu, uu, su, m)
            finally:
                acc.mark_cap = 0
            lib.pil_finish(acc, self._sentinel)
            if acc.nmarks != m:
                raise PilError(f"{img.target}: saw {acc.nmarks} entries into {img.name}_step for {m} steps")
            mi = np.frombuffer(ffi.buffer(marks_i), dtype=np.uint64).astype(np.int64)
            mc = np.frombuffer(ffi.buffer(marks_c), dtype=np.uint64).astype(np.int64)
            mi[m], mc[m] = acc.insns, acc.cycles
            insns[k0:k0 + m] = np.diff(mi)
            cycles[k0:k0 + m] = np.diff(mc)
            approx += acc.approx
            u[k0:k0 + m] = np.frombuffer(bytes(self.uc.mem_read(uu, 4 * img.nu * m)), dtype=img.io_dtype).reshape(m, img.nu)
            st[k0:k0 + m] = np.frombuffer(bytes(self.uc.mem_read(su, 4 * m)), dtype=np.int32)
        fi = np.frombuffer(ffi.buffer(acc.func_insns, 8 * nf), dtype=np.uint64)
        fc = np.frombuffer(ffi.buffer(acc.func_cycles, 8 * nf), dtype=np.uint64)
        functions = {name: (int(fi[i]), int(fc[i])) for i, (_a, name) in enumerate(img.functions) if fi[i] or fc[i]}
        return StepTimes(insns, cycles, u, st, approx, functions)

    def stack_used(self) -> int:
        """Deepest stack use seen so far (bytes below the initial ``sp``), from the painted stack."""
        data = bytes(self.uc.mem_read(self._paint_lo, self._stack_top - self._paint_lo))
        untouched = len(data) - len(data.lstrip(bytes([_STACK_PAINT])))
        return len(data) - untouched


def _signed(r0: int) -> int:
    return r0 - (1 << 32) if r0 & 0x80000000 else r0


# --------------------------------------------------------------------------- inputs and comparison


@dataclass(frozen=True)
class RecordedInputs:
    """Controller inputs of one closed-loop run, exactly as fed (float32), and the
    host C controller's outputs and statuses in that run."""

    e: np.ndarray
    u: np.ndarray
    status: np.ndarray | None
    source: str


def paper_inputs(design: Any, code: Any, scenario: str = "paper") -> RecordedInputs:
    """Run ``scenario`` in closed loop (:func:`host_sim.simulate.simulate`, nonlinear
    plant, host C build of ``code``) and record what the controller was fed."""

    res = simulate(CController.from_code(code), nonlinear_plant(design.config.plant), get_scenario(scenario))
    status = None if res.status is None else np.asarray(res.status, dtype=np.int32)
    return RecordedInputs(np.asarray(res.e, dtype=np.float32), res.force.astype(np.float32), status,
                          f"host_sim.simulate: nonlinear plant, '{scenario}' scenario, host C controller")


def first_difference(e: np.ndarray, a: np.ndarray, b: np.ndarray, labels=("a", "b")) -> str | None:
    """``None`` if ``a`` and ``b`` are bitwise equal (uint32 view), else a message naming
    the first differing step, its input and both outputs (values and hex)."""
    a32 = np.ascontiguousarray(a, dtype=np.float32)
    b32 = np.ascontiguousarray(b, dtype=np.float32)
    if a32.shape != b32.shape:
        return f"shape {a32.shape} != {b32.shape}"
    diff = np.flatnonzero((a32.view(np.uint32) != b32.view(np.uint32)).reshape(len(a32), -1).any(axis=1))
    if not len(diff):
        return None
    k = int(diff[0])

    def fmt(v) -> str:
        v = np.atleast_1d(np.asarray(v, dtype=np.float32))
        return "[" + ", ".join(f"{x:.9g} ({x.view(np.uint32):08x})" for x in v) + "]"

    return (f"first differing step {k} of {len(a32)}: e = {fmt(e[k])}; "
            f"{labels[0]} = {fmt(a32[k])}; {labels[1]} = {fmt(b32[k])}")
