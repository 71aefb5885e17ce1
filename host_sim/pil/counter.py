"""The native block counter of :meth:`host_sim.pil.PilRunner.run_timed`.

Every instruction of the image is timed once (:func:`host_sim.timing.time_instructions`);
the per-block sums go into tables that ``pil_counter.c`` (a cffi module, built once per
content by :func:`pygen.toolchain.cache.native_module`) reads from unicorn's block hook.
Instructions whose cost depends on flags or operands (conditional ones, ARM7TDMI
multiplies, IT blocks) get a code hook that adds the difference. The hooks are C
functions, registered through the unicorn binding's own ctypes handles
(``uclib.uc_hook_add`` on ``Uc._uch``; unicorn is pinned to 2.1), so no Python runs per
block.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from host_sim.pil.error import PilError
from host_sim.pil.image import PilImage
from host_sim.timing import COND_ALWAYS, InsnTiming, time_instructions
from pygen.toolchain.cache import native_module

__all__ = ["Counter", "install_counter"]

_HERE = Path(__file__).resolve().parent


def _counter_module():
    """The cffi module of ``pil_counter.c`` (built once, cached like the host builds)."""
    return native_module("_pygen_pil_counter", _HERE / "pil_counter.h", _HERE / "pil_counter.c")


def _uc_reg_ids() -> dict[str, int]:
    """Unicorn register ids by the names capstone prints (``r0``.., ``sb``, ``fp``, ``sp``...)."""
    from unicorn import arm_const as a

    ids = {f"r{i}": getattr(a, f"UC_ARM_REG_R{i}") for i in range(13)}
    ids.update(sb=a.UC_ARM_REG_R9, sl=a.UC_ARM_REG_R10, fp=a.UC_ARM_REG_R11, ip=a.UC_ARM_REG_R12,
               sp=a.UC_ARM_REG_SP, lr=a.UC_ARM_REG_LR, pc=a.UC_ARM_REG_PC)
    return ids


@dataclass
class Counter:
    """Tables and hooks of the native counter for one emulator instance.

    Attributes
    ----------
    ffi, lib : object
        The cffi module's ``ffi`` and ``lib``.
    acc : object
        The ``pil_acc_t *`` the hooks accumulate into.
    keep : list
        cffi buffers and hook handles that must live as long as the emulator.
    """

    ffi: Any
    lib: Any
    acc: Any
    keep: list = field(default_factory=list)


@dataclass
class _Tables:
    """Per half-word slot tables of the code (numpy) and the dynamic-cost records."""

    base: int
    nslots: int
    ord: np.ndarray
    pre: np.ndarray
    first_adj: np.ndarray
    taken_end: np.ndarray
    start: np.ndarray
    func_of: np.ndarray
    dyn: list


def _step_timings(image: PilImage) -> list[InsnTiming]:
    """Every instruction of the image, timed, without the harness loop (its blocks count as outside)."""
    timings: list[InsnTiming] = []
    for addr, data in image.code:
        timings += time_instructions(image.model, data, addr)
    return [t for t in timings if not any(lo <= t.address < hi for lo, hi in image.harness_code)]


def _timing_tables(image: PilImage, thumb: bool) -> _Tables:
    """Prefix sums of the fixed costs per slot, and a record per instruction whose cost is dynamic.

    Why one long loop: an IT block's slots are collected across the instructions that
    follow the IT, with the state (open record, flags changed) carried between them.
    """
    timings = _step_timings(image)
    base = min(t.address for t in timings)
    nslots = (max(t.address + t.size for t in timings) - base) // 2
    cnt = np.zeros(nslots + 1, dtype=np.uint32)
    inc = np.zeros(nslots + 1, dtype=np.int64)
    first_adj = np.zeros(nslots, dtype=np.int32)
    taken_end = np.zeros(nslots + 1, dtype=np.uint32)
    start = np.zeros(nslots, dtype=np.uint8)
    entries = [a_ for a_, _n in image.functions]
    func_of = np.zeros(nslots, dtype=np.uint16)
    regs = _uc_reg_ids()
    dyn: list[dict] = []
    it_rec: dict | None = None
    it_flags_set = False
    for t in timings:
        s = (t.address - base) // 2
        start[s] = cnt[s] = 1
        func_of[s] = _function_index(entries, t.address)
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
        taken_end[s + t.size // 2] = taken
    ord_ = np.concatenate([[0], np.cumsum(cnt[:-1])]).astype(np.uint32)
    pre = np.concatenate([[0], np.cumsum(inc[:-1])]).astype(np.int64)
    if pre.max(initial=0) >= 2**32:
        raise PilError("timing tables overflow")
    return _Tables(base, nslots, ord_, pre, first_adj, taken_end, start, func_of, dyn)


def _function_index(entries: list[int], address: int) -> int:
    return max(0, int(np.searchsorted(entries, address, side="right")) - 1)


def install_counter(uc: Any, image: PilImage, thumb: bool) -> Counter:
    """Time every instruction of the image, build the counter's tables and register the native hooks.

    Parameters
    ----------
    uc : unicorn.Uc
        The emulator the image is loaded in.
    image : PilImage
        The image.
    thumb : bool
        Whether the image is Thumb code.

    Returns
    -------
    Counter
        The accumulator and everything the hooks point into.

    Raises
    ------
    PilError
        If a conditional Thumb instruction sits outside an IT block, the tables
        overflow or unicorn refuses a hook.
    """
    from unicorn import UC_HOOK_BLOCK, UC_HOOK_CODE
    from unicorn import arm_const as a
    from unicorn.unicorn_py3 import unicorn as ucmod

    mod = _counter_module()
    ffi, lib = mod.ffi, mod.lib
    tables = _timing_tables(image, thumb)
    nfunc = max(1, len(image.functions))
    arrays = {
        "ord": ffi.new("uint32_t[]", [int(v) for v in tables.ord]),
        "pre": ffi.new("uint32_t[]", [int(v) for v in tables.pre]),
        "first_adj": ffi.new("int32_t[]", [int(v) for v in tables.first_adj]),
        "taken_end": ffi.new("uint32_t[]", [int(v) for v in tables.taken_end]),
        "start": ffi.new("uint8_t[]", bytes(tables.start)),
        "func_of": ffi.new("uint16_t[]", [int(v) for v in tables.func_of]),
        "func_insns": ffi.new("uint64_t[]", nfunc),
        "func_cycles": ffi.new("uint64_t[]", nfunc),
    }
    acc = ffi.new("pil_acc_t *")
    acc.base, acc.nslots = tables.base, tables.nslots
    for k, v in arrays.items():
        setattr(acc, k, v)
    acc.reg_read = ffi.cast("void *", ctypes.cast(ucmod.uclib.uc_reg_read, ctypes.c_void_p).value)
    acc.flags_reg = a.UC_ARM_REG_XPSR if thumb else a.UC_ARM_REG_CPSR
    acc.step_entry = image.symbols[f"{image.name}_{image.entry}"] & ~1
    counter = Counter(ffi, lib, acc, keep=list(arrays.values()))

    def hook(kind: int, fn: str, user: Any, begin: int, end: int) -> None:
        h = ucmod.uc_hook_h()
        fp = int(ffi.cast("uintptr_t", ffi.addressof(lib, fn)))
        ud = int(ffi.cast("uintptr_t", user))
        err = ucmod.uclib.uc_hook_add(uc._uch, ctypes.byref(h), kind, fp, ud, ctypes.c_uint64(begin), ctypes.c_uint64(end))
        if err:
            raise PilError(f"uc_hook_add failed with error {err}")
        counter.keep.append(h)

    hook(UC_HOOK_BLOCK, "pil_block_hook", acc, 1, 0)
    entries = [a_ for a_, _n in image.functions]
    recs = ffi.new("pil_dyn_t[]", max(1, len(tables.dyn)))
    counter.keep.append(recs)
    for i, d in enumerate(tables.dyn):
        r = recs[i]
        r.acc = acc
        r.kind = d["kind"]
        r.func = _function_index(entries, d["address"])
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
