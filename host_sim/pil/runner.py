"""The unicorn runner: a PIL image loaded in its own emulator, its functions called directly.

The ELF's segments are loaded into unicorn (ARM state on an ARMv4T TI925T core for the
LPC2148's ARM7TDMI-S; Thumb M-class Cortex-M3/M4 with the FPU on for the others) and
functions are called directly: arguments in r0-r3, ``sp`` at the top of RAM, ``lr`` at
a sentinel address where emulation stops.

:meth:`PilRunner.run`
    Bit-identity runs: the harness's ``pil_run`` loops over input arrays in
    emulator memory, so thousands of steps cost one ``emu_start`` and no hook.
:meth:`PilRunner.run_timed`
    The same loop with the native block counter (:mod:`host_sim.pil.counter`), which
    counts instructions from capstone-decoded block lengths -- exact, including
    instructions inside Thumb IT blocks, which unicorn 2.1's per-instruction hook
    skips -- and applies the timing tables of :mod:`host_sim.timing`.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np

from host_sim.pil.counter import install_counter
from host_sim.pil.error import PilError
from host_sim.pil.image import PilImage

__all__ = ["StepTimes", "PilRunner"]

_IO_BASE = 0x60000000  # emulator-only region for the batch input/output arrays
_IO_SIZE = 0x100000
_STACK_PAINT = 0xA5
_STACK_PAINT_BYTES = 8192
_EMU_TIMEOUT_US = 20_000_000


@dataclass(frozen=True)
class StepTimes:
    """Per-step instruction counts (exact) and cycle estimates of ``NAME_step``.

    Attributes
    ----------
    instructions, cycles : numpy.ndarray
        Per step, (n,) int64: executed instructions and estimated cycles of the step
        and the helpers it calls.
    outputs : numpy.ndarray
        The step's outputs, (n, NU).
    status : numpy.ndarray
        The step's statuses, (n,) int32.
    approx : int
        IT-slot costs charged as executed because flags changed inside the block.
    functions : dict of str to (int, int)
        Function name to (instructions, cycles) over the whole run.
    """

    instructions: np.ndarray
    cycles: np.ndarray
    outputs: np.ndarray
    status: np.ndarray
    approx: int
    functions: dict[str, tuple[int, int]] = field(default_factory=dict)

    def summary(self) -> dict[str, dict[str, float]]:
        """Minimum, median and maximum of the counts.

        Returns
        -------
        dict
            ``{"instructions": {"min", "median", "max"}, "cycles": {...}}``.
        """
        return {
            key: {"min": int(v.min()), "median": float(np.median(v)), "max": int(v.max())}
            for key, v in (("instructions", self.instructions), ("cycles", self.cycles))
        }


class PilRunner:
    """A loaded PIL image in its own unicorn instance; state lives in emulated RAM.

    Parameters
    ----------
    image : PilImage
        From :func:`~host_sim.pil.image.build_image`.
    timing : bool
        Install the native block counter (needed by :meth:`run_timed`).

    Attributes
    ----------
    image : PilImage
        The loaded image.
    uc : unicorn.Uc
        The emulator.
    counter : Counter or None
        The native counter (``timing=True``).
    state : int
        Address of the controller's state (the harness's ``pil_state``).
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
        self.counter = install_counter(uc, image, self.thumb) if timing else None
        self.state = image.symbols["pil_state"]
        self._u_addr = _IO_BASE + ((4 * image.ne + 15) & ~15)
        self.init()

    # -- calls -------------------------------------------------------------
    def call(self, function: str, *args: int) -> int:
        """Call a function of the image with integer arguments.

        Parameters
        ----------
        function : str
            A symbol of the image.
        *args : int
            Up to four arguments, in r0-r3.

        Returns
        -------
        int
            r0 on return (unsigned 32-bit).

        Raises
        ------
        PilError
            If the function does not return to the sentinel.
        """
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
        """Call ``NAME_init`` on the emulated state."""
        self.call(f"{self.image.name}_init", self.state)

    def reset(self) -> None:
        """Call ``NAME_reset`` on the emulated state."""
        self.call(f"{self.image.name}_reset", self.state)

    def step(self, e) -> tuple[np.ndarray, int]:
        """One ``NAME_step`` call.

        Parameters
        ----------
        e : array_like
            The NE inputs (float32).

        Returns
        -------
        u : numpy.ndarray
            The NU outputs, float32.
        status : int
            The step's status (signed).
        """
        img = self.image
        self.uc.mem_write(_IO_BASE, np.ascontiguousarray(e, dtype=np.float32).tobytes())
        status = self.call(f"{img.name}_step", self.state, _IO_BASE, self._u_addr)
        u = np.frombuffer(bytes(self.uc.mem_read(self._u_addr, 4 * img.nu)), dtype=np.float32).copy()
        return u, _signed(status)

    def _batches(self, e: np.ndarray):
        """``(first row, rows)`` of `e` in blocks that fit the emulator's I/O region."""
        img = self.image
        e = np.ascontiguousarray(e, dtype=img.io_dtype).reshape(-1, img.ne)
        chunk = _IO_SIZE // (4 * (img.ne + img.nu + 1))
        for k0 in range(0, len(e), chunk):
            yield k0, e[k0:k0 + chunk]

    def _run_batch(self, block: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Run the harness's ``pil_run`` over `block`; returns (u (m, NU), status (m,))."""
        img = self.image
        m = len(block)
        eu, uu, su = _IO_BASE, _IO_BASE + 4 * img.ne * m, _IO_BASE + 4 * (img.ne + img.nu) * m
        self.uc.mem_write(eu, block.tobytes())
        self.call("pil_run", eu, uu, su, m)
        u = np.frombuffer(bytes(self.uc.mem_read(uu, 4 * img.nu * m)), dtype=img.io_dtype).reshape(m, img.nu)
        return u, np.frombuffer(bytes(self.uc.mem_read(su, 4 * m)), dtype=np.int32)

    def run(self, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step through every row of `e` inside the emulator.

        Parameters
        ----------
        e : numpy.ndarray
            Inputs, (n, NE), of the image's :attr:`~PilImage.io_dtype`.

        Returns
        -------
        u : numpy.ndarray
            Outputs, (n, NU).
        status : numpy.ndarray
            Statuses, (n,) int32.
        """
        img = self.image
        n = len(np.reshape(e, (-1, img.ne)))
        u = np.empty((n, img.nu), dtype=img.io_dtype)
        st = np.empty(n, dtype=np.int32)
        for k0, block in self._batches(e):
            u[k0:k0 + len(block)], st[k0:k0 + len(block)] = self._run_batch(block)
        return u, st

    def run_timed(self, e: np.ndarray) -> StepTimes:
        """Like :meth:`run`, counting the instructions and estimating the cycles of every step.

        The harness loop runs inside the emulator; the native block hook notes
        the running totals each time ``NAME_step`` is entered, and the harness's
        own blocks are not counted, so each step's figures cover exactly
        ``NAME_step`` and the helpers it calls, its return included.

        Parameters
        ----------
        e : numpy.ndarray
            Inputs, (n, NE), of the image's :attr:`~PilImage.io_dtype`.

        Returns
        -------
        StepTimes

        Raises
        ------
        PilError
            If the runner was made without ``timing=True``, or the counter did not see
            one entry into the step per input row.
        """
        if self.counter is None:
            raise PilError("run_timed needs PilRunner(image, timing=True)")
        img = self.image
        n = len(np.reshape(e, (-1, img.ne)))
        ffi, lib, acc = self.counter.ffi, self.counter.lib, self.counter.acc
        insns = np.empty(n, dtype=np.int64)
        cycles = np.empty(n, dtype=np.int64)
        u = np.empty((n, img.nu), dtype=img.io_dtype)
        st = np.empty(n, dtype=np.int32)
        approx = 0
        nf = max(1, len(img.functions))
        ffi.memmove(acc.func_insns, bytes(8 * nf), 8 * nf)
        ffi.memmove(acc.func_cycles, bytes(8 * nf), 8 * nf)
        for k0, block in self._batches(e):
            m = len(block)
            marks_i = ffi.new("uint64_t[]", m + 1)
            marks_c = ffi.new("uint64_t[]", m + 1)
            lib.pil_clear(acc)
            acc.mark_insns, acc.mark_cycles, acc.mark_cap = marks_i, marks_c, m
            try:
                u[k0:k0 + m], st[k0:k0 + m] = self._run_batch(block)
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
        fi = np.frombuffer(ffi.buffer(acc.func_insns, 8 * nf), dtype=np.uint64)
        fc = np.frombuffer(ffi.buffer(acc.func_cycles, 8 * nf), dtype=np.uint64)
        functions = {name: (int(fi[i]), int(fc[i])) for i, (_a, name) in enumerate(img.functions) if fi[i] or fc[i]}
        return StepTimes(insns, cycles, u, st, approx, functions)

    def stack_used(self) -> int:
        """Deepest stack use seen so far, from the painted stack.

        Returns
        -------
        int
            Bytes below the initial ``sp`` that were written since the runner was made.
        """
        data = bytes(self.uc.mem_read(self._paint_lo, self._stack_top - self._paint_lo))
        untouched = len(data) - len(data.lstrip(bytes([_STACK_PAINT])))
        return len(data) - untouched


def _signed(r0: int) -> int:
    return r0 - (1 << 32) if r0 & 0x80000000 else r0
