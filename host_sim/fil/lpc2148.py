"""The LPC2148 image in unicorn, with register models of the parts it touches.

No QEMU machine models an LPC21xx, so the unmodified image (ARM7TDMI-S, ARM state;
unicorn's TI925T core is ARMv4T too) runs in unicorn with small models of:

``SCB``     0xE01FC000  PLL feed sequence and lock (PLLSTAT.PLOCK once PLLE is fed;
                        ``pll_locks=False`` never locks, to exercise the fallback), the
                        rest (MAM, VPBDIV, MEMMAP, PCONP) as plain registers
``Timer0``  0xE0004000  TC counts one per executed instruction from the TCR enable;
                        match 0 sets IR and resets TC (MCR MR0I | MR0R)
``VIC``     0xFFFFF000  IntEnable / IntEnClr, VectAddr of the lowest active enabled slot
                        (else DefVectAddr); channel 4 Timer0, channel 6 UART0 (RDA, THRE)
``UART0``   0xE000C000  THR writes go to the host at once, received bytes wait in RBR
                        (unbounded FIFO), LSR.THRE always set; IIR reports RDA (IER bit 0,
                        bytes waiting) before THRE (IER bit 1): the THRE interrupt is set
                        by each THR write (the FIFO empties at once) and cleared by a THR
                        write or by the IIR read that reports it (UM10139 10.4.5)
``PINSEL``  0xE002C000  plain registers

Time is the executed instruction count (one timer count per instruction: a CPI-1 model,
not cycle-accurate). A native block hook counts instructions and, inside
``pygen_port_wait`` (the idle poll), jumps to the next timer event; IRQs are injected
between blocks (IRQ mode, SPSR_irq, LR_irq = PC + 4, PC = 0x18) whenever one is pending
and CPSR.I is clear. Register models never stop the emulator themselves (unicorn would
re-execute the access on resume): they ask the block hook to stop at the next block.
Semihosting (``svc 0x123456``) is answered in an interrupt hook. Nothing depends on the
host's speed, so both transports are deterministic here.
"""
from __future__ import annotations

import ctypes
import struct
import time
from collections import deque
from pathlib import Path
from typing import Any

from host_sim.pil import read_elf
from host_sim.fil.plant import HostLoop
from host_sim.fil.protocol import BootFrame, ForceFrame
from host_sim.fil.qemu import EmulatorRun, FilRunError
from pygen.toolchain.cache import native_module

__all__ = ["run_unicorn"]

_NEVER = (1 << 63)
_SCB, _TIMER0, _UART0, _PINSEL, _VIC = 0xE01FC000, 0xE0004000, 0xE000C000, 0xE002C000, 0xFFFFF000
_STOP_ADDRESS = 0x3FFFFFF0  # never executed: emu_start's "until"
_SEMIHOST_SWI = 0x123456
_HERE = Path(__file__).resolve().parent


def _clock_module():
    """The cffi module of ``fil_clock.c`` (built once, cached like the host builds)."""
    return native_module("_pygen_fil_clock", _HERE / "fil_clock.h", _HERE / "fil_clock.c")


class _Board:
    """Register models and the link to the host loop."""

    def __init__(self, loop: HostLoop, transport: str, clock: Any, pll_locks: bool) -> None:
        self.loop = loop
        self.transport = transport
        self.clock = clock
        self.pll_locks = pll_locks
        self.parser = loop.parser()
        self.regs: dict[int, int] = {}
        self.pll_fed = {"con": 0, "cfg": 0}
        self.feed_state = 0
        self.rx: deque[int] = deque()  # UART0 received bytes
        self.thre = False  # UART0 THRE interrupt set (THR emptied, not yet acknowledged)
        self.tx_irq_bytes = 0  # THR writes made inside the UART0 interrupt handler
        self.cpsr_reg = 0  # unicorn's CPSR register id (set by run_unicorn)
        self.chunks: deque[bytes] = deque()  # semihosting answers
        self.timer_start = None
        self.t0_ir = 0
        self.next_match = _NEVER
        self.boot_insns = None
        self.boot_wall = None
        self.started = time.perf_counter()
        self.last_frame_insns = 0
        self.files: dict[int, str] = {}

    # -- host side -------------------------------------------------------------------
    def from_board(self, data: bytes) -> None:
        for frame in self.parser.feed(data):
            self.last_frame_insns = self.clock.insns
            if isinstance(frame, BootFrame):
                self.boot_insns = self.clock.insns
                self.boot_wall = time.perf_counter() - self.started
                self.to_board(self.loop.first_setpoint(frame.clock_fault))
            elif isinstance(frame, ForceFrame) and not self.loop.done:
                reply = self.loop.on_force(frame)
                if not self.loop.done:
                    self.to_board(reply)
        self.clock.deadline = min(self.clock.deadline, self.clock.insns)  # re-evaluate events

    def to_board(self, data: bytes | None) -> None:
        if self.transport == "semihosting":
            self.chunks.append(bytes([len(data)]) + data if data else b"\0")
        elif data:
            self.rx.extend(data)

    # -- timer -----------------------------------------------------------------------
    def period(self) -> int:
        return self.regs.get(_TIMER0 + 0x18, 0) + 1

    def update_timer(self) -> None:
        while self.clock.insns >= self.next_match:
            if self.regs.get(_TIMER0 + 0x14, 0) & 1:
                self.t0_ir |= 1
            self.timer_start = self.next_match
            self.next_match += self.period()

    def timer_count(self) -> int:
        return 0 if self.timer_start is None else max(0, self.clock.insns - self.timer_start)

    # -- VIC -------------------------------------------------------------------------
    def raw_irqs(self) -> int:
        raw = 0
        if self.t0_ir:
            raw |= 1 << 4
        ier = self.regs.get(_UART0 + 0x04, 0)
        if (ier & 1 and self.rx) or (ier & 2 and self.thre):
            raw |= 1 << 6
        return raw

    def pending(self) -> int:
        return self.raw_irqs() & self.regs.get(_VIC + 0x10, 0) & ~self.regs.get(_VIC + 0x0C, 0)

    def vect_addr(self) -> int:
        active = self.pending()
        for slot in range(16):
            cntl = self.regs.get(_VIC + 0x200 + 4 * slot, 0)
            if cntl & 0x20 and active & (1 << (cntl & 0x1F)):
                return self.regs.get(_VIC + 0x100 + 4 * slot, 0)
        return self.regs.get(_VIC + 0x34, 0)

    # -- register models -------------------------------------------------------------
    def read(self, uc, base: int, offset: int) -> int:
        addr = base + offset
        if base == _SCB and offset == 0x088:  # PLLSTAT
            con, cfg = self.pll_fed["con"], self.pll_fed["cfg"]
            lock = (1 << 10) if (con & 1 and self.pll_locks) else 0
            return (cfg & 0x7F) | ((con & 3) << 8) | lock
        if base == _TIMER0:
            if offset == 0x00:
                return self.t0_ir
            if offset == 0x08:
                return self.timer_count()
        if base == _UART0 and not self.regs.get(_UART0 + 0x0C, 0) & 0x80:
            if offset == 0x00:
                return self.rx.popleft() if self.rx else 0
            if offset == 0x14:
                return 0x60 | (1 if self.rx else 0)
            if offset == 0x08:  # IIR: RDA, else THRE (reading it acknowledges), else none
                ier = self.regs.get(_UART0 + 0x04, 0)
                if self.rx and ier & 1:
                    return 0x04
                if self.thre and ier & 2:
                    self.thre = False
                    return 0x02
                return 0x01
        if base == _VIC:
            if offset == 0x30:
                return self.vect_addr()
            if offset == 0x00:
                return self.pending()
            if offset == 0x08:
                return self.raw_irqs()
        return self.regs.get(addr, 0)

    def write(self, uc, base: int, offset: int, value: int) -> None:
        addr = base + offset
        if base == _SCB and offset == 0x08C:  # PLLFEED
            if value == 0xAA:
                self.feed_state = 1
            elif value == 0x55 and self.feed_state == 1:
                self.pll_fed = {"con": self.regs.get(_SCB + 0x80, 0), "cfg": self.regs.get(_SCB + 0x84, 0)}
                self.feed_state = 0
            else:
                self.feed_state = 0
            return
        if base == _TIMER0:
            if offset == 0x00:
                self.t0_ir &= ~value
                self.clock.deadline = min(self.clock.deadline, self.clock.insns)
                return
            if offset == 0x04:
                if value & 2:
                    self.timer_start, self.next_match = None, _NEVER
                elif value & 1 and self.timer_start is None:
                    self.timer_start = self.clock.insns
                    self.next_match = self.clock.insns + self.period()
                    self.clock.deadline = min(self.clock.deadline, self.clock.insns)
        if base == _UART0 and offset == 0x00 and not self.regs.get(_UART0 + 0x0C, 0) & 0x80:
            if uc.reg_read(self.cpsr_reg) & 0x1F == 0x12:  # IRQ mode
                self.tx_irq_bytes += 1
            self.thre = True  # written and sent at once: THR empty again
            self.from_board(bytes([value & 0xFF]))
            return
        if base == _UART0 and offset == 0x04 and not self.regs.get(_UART0 + 0x0C, 0) & 0x80:
            self.clock.deadline = min(self.clock.deadline, self.clock.insns)  # IER: re-evaluate
        if base == _VIC:
            if offset == 0x10:
                self.regs[addr] = self.regs.get(addr, 0) | value
                return
            if offset == 0x14:
                self.regs[_VIC + 0x10] = self.regs.get(_VIC + 0x10, 0) & ~value
                return
            if offset == 0x30:
                self.clock.deadline = min(self.clock.deadline, self.clock.insns)
                return
        self.regs[addr] = value & 0xFFFFFFFF

    # -- semihosting -----------------------------------------------------------------
    def semihost(self, uc, a) -> None:
        op = uc.reg_read(a.UC_ARM_REG_R0)
        args = uc.reg_read(a.UC_ARM_REG_R1)
        words = struct.unpack("<3I", uc.mem_read(args, 12))
        result = 0xFFFFFFFF
        if op == 0x01:  # SYS_OPEN
            name = bytes(uc.mem_read(words[0], words[2])).decode()
            handle = len(self.files) + 1
            self.files[handle] = name
            result = handle
        elif op == 0x05:  # SYS_WRITE
            self.from_board(bytes(uc.mem_read(words[1], words[2])))
            result = 0
        elif op == 0x06:  # SYS_READ
            want = words[2]
            if not self.chunks:
                raise FilRunError("lpc2148: the firmware read a setpoint the host has not sent")
            chunk = self.chunks[0]
            part, rest = chunk[:want], chunk[want:]
            if rest:
                self.chunks[0] = rest
            else:
                self.chunks.popleft()
            uc.mem_write(words[1], part)
            result = want - len(part)
        uc.reg_write(a.UC_ARM_REG_R0, result)


def run_unicorn(elf: Path, transport: str, loop: HostLoop, *, pll_locks: bool = True) -> EmulatorRun:
    """Run the LPC2148 image ``elf`` (its ``.bin`` next to it) until ``loop.done``.

    Parameters
    ----------
    elf : pathlib.Path
        The FIL image (``pygen_port_wait`` is looked up in its symbols).
    transport : str
        ``semihosting`` or ``mavlink`` (the UART) (the UART0 model).
    loop : HostLoop
        The host side; it answers each frame.
    pll_locks : bool
        ``False``: the PLL model never locks (clock fallback test).

    Returns
    -------
    EmulatorRun
        ``boot_instructions`` is the instruction count at the boot frame; one timer
        count per instruction.

    Raises
    ------
    FilRunError
        If the emulation faults or the firmware stops sending frames.
    """
    from unicorn import UC_ARCH_ARM, UC_HOOK_BLOCK, UC_HOOK_INTR, UC_MODE_ARM, Uc, UcError
    from unicorn import arm_const as a
    from unicorn.unicorn_py3 import unicorn as ucmod

    elf = Path(elf)
    image = read_elf(elf)
    flash = elf.with_suffix(".bin").read_bytes()
    uc = Uc(UC_ARCH_ARM, UC_MODE_ARM)
    uc.ctl_set_cpu_model(a.UC_CPU_ARM_TI925T)
    uc.mem_map(0x00000000, 512 * 1024)
    uc.mem_write(0, flash)
    uc.mem_map(0x40000000, 32 * 1024)

    mod = _clock_module()
    ffi, lib = mod.ffi, mod.lib
    clock = ffi.new("fil_clock_t *")
    wait_lo, wait_size = image.symbols["pygen_port_wait"]
    clock.idle_lo, clock.idle_hi = wait_lo, wait_lo + max(4, wait_size)
    clock.cpsr_reg = a.UC_ARM_REG_CPSR
    clock.reg_read = ffi.cast("void *", ctypes.cast(ucmod.uclib.uc_reg_read, ctypes.c_void_p).value)
    clock.emu_stop = ffi.cast("void *", ctypes.cast(ucmod.uclib.uc_emu_stop, ctypes.c_void_p).value)
    board = _Board(loop, transport, clock, pll_locks)
    board.cpsr_reg = a.UC_ARM_REG_CPSR

    for base in (_SCB, _TIMER0, _UART0, _PINSEL, _VIC):
        uc.mmio_map(base, 0x1000,
                    lambda u, off, size, user: board.read(u, user, off), base,
                    lambda u, off, size, value, user: board.write(u, user, off, value), base)

    handle = ucmod.uc_hook_h()
    fp = int(ffi.cast("uintptr_t", ffi.addressof(lib, "fil_block_hook")))
    err = ucmod.uclib.uc_hook_add(uc._uch, ctypes.byref(handle), UC_HOOK_BLOCK, fp,
                                  int(ffi.cast("uintptr_t", clock)), ctypes.c_uint64(1), ctypes.c_uint64(0))
    if err:
        raise FilRunError(f"lpc2148: uc_hook_add failed with error {err}")
    errors: list[BaseException] = []

    def on_intr(u, intno, user):
        pc = u.reg_read(a.UC_ARM_REG_PC)
        insn = struct.unpack("<I", u.mem_read(pc - 4, 4))[0]
        if intno == 2 and (insn & 0x00FFFFFF) == _SEMIHOST_SWI:
            try:
                board.semihost(u, a)
            except BaseException as exc:  # re-raised after emu_start returns
                errors.append(exc)
                clock.deadline = clock.insns
            return
        errors.append(FilRunError(f"lpc2148: unexpected exception {intno} at {pc - 4:#x}"))
        u.emu_stop()

    uc.hook_add(UC_HOOK_INTR, on_intr)

    pc = 0
    start = time.perf_counter()
    while not loop.done:
        board.update_timer()
        pending = board.pending() != 0
        cpsr = uc.reg_read(a.UC_ARM_REG_CPSR)
        if pending and not cpsr & 0x80:
            uc.reg_write(a.UC_ARM_REG_CPSR, (cpsr & ~0x3F) | 0x12 | 0x80)  # IRQ mode, ARM, I set
            uc.reg_write(a.UC_ARM_REG_SPSR, cpsr)
            uc.reg_write(a.UC_ARM_REG_LR, pc + 4)
            pc = 0x18
        clock.irq_wait = 1 if board.pending() else 0
        clock.deadline = board.next_match
        if clock.insns > board.last_frame_insns + 50 * max(board.period(), 1) and board.timer_start is not None:
            raise FilRunError(f"lpc2148: the firmware stopped sending frames after {len(loop.frames)} steps "
                              f"(pc {pc:#x})")
        try:
            uc.emu_start(pc, _STOP_ADDRESS)
        except UcError as exc:
            raise FilRunError(f"lpc2148: emulation failed at pc "
                              f"{uc.reg_read(a.UC_ARM_REG_PC):#x}: {exc}") from None
        if errors:
            raise errors[0]
        pc = uc.reg_read(a.UC_ARM_REG_PC)
    wall = time.perf_counter() - start
    return EmulatorRun("unicorn (TI925T, LPC2148 register models)", board.boot_wall or 0.0, wall,
                       board.boot_insns, 1.0, board.parser.bad, board.tx_irq_bytes)
