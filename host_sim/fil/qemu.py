"""cortex-m4f and cortex-m3 images in ``qemu-system-arm``, the loop closed through FIFOs.

``cortex-m4f``  ``-M netduinoplus2`` (STM32F405: same core, flash, SRAM and USART1 as the
                STM32F407VG; RCC, PWR and the flash interface read as zero, so the image
                takes its bounded-wait fallback and reports ``PYGEN_CLOCK_FAULT_OSC``).
``cortex-m3``   ``-M mps2-an385`` (Cortex-M3, CMSDK UART, SysTick at 25 MHz), the LPC1768
                objects relinked with RAM at 0x20000000 (:mod:`host_sim.fil.images`).

Both run with ``-icount shift=3``: one instruction is 8 ns of emulated time. With
semihosting (``sleep=off``) an idle CPU jumps straight to the next timer event and the CPU
stops inside each call until the host has answered, so runs are bit-identical. Over the
UART (``-serial pipe:``, ``sleep=on``) an idle CPU waits in real time, so a run takes
about the scenario's duration, and when the setpoint arrives depends on the host: the data
are still compared bit for bit, but tick timing, latencies and missing frames may vary.
"""
from __future__ import annotations

import os
import select
import shutil
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pygen.core.errors import BuildError

from host_sim.fil.plant import HostLoop
from host_sim.fil.protocol import BootFrame, ForceFrame, FrameParser

__all__ = ["QEMU_MACHINES", "ICOUNT_SHIFT", "TIMER_HZ", "EmulatorRun", "run_qemu", "FilRunError"]

QEMU_MACHINES = {"cortex-m4f": "netduinoplus2", "cortex-m3": "mps2-an385"}
ICOUNT_SHIFT = 3
#: SysTick input clock of each machine's model (emulated Hz), for counts -> instructions.
TIMER_HZ = {"cortex-m4f": 168_000_000, "cortex-m3": 25_000_000}
_SILENCE_S = 60.0


class FilRunError(BuildError):
    """The emulated firmware did not run the loop (no frames, emulator exit, ...)."""


@dataclass(frozen=True)
class EmulatorRun:
    """What a runner measured besides the loop record."""

    command: str
    boot_wall_s: float
    wall_s: float
    boot_instructions: int | None  # emulated instructions to the boot frame, when known
    counts_per_instruction: float  # tick timer counts per emulated instruction
    host_bad_frames: int
    tx_interrupt_bytes: int | None = None  # UART bytes the firmware wrote from its interrupt, when known


def _fifo(path: Path) -> int:
    if path.exists():
        path.unlink()
    os.mkfifo(path)
    return os.open(path, os.O_RDWR | os.O_NONBLOCK)


def _command(program: str, target: str, elf: Path, transport: str, workdir: Path) -> tuple[list[str], int, int]:
    """QEMU's command line and the (to-firmware, from-firmware) FIFO descriptors."""
    # semihosting: time stands still while the host answers, so an idle CPU may jump
    # to the next tick at once (sleep=off). UART: an idle CPU sleeps in real time
    # (sleep=on), which gives the host and QEMU's one-byte USART model the idle part of
    # each period to deliver the next setpoint, as a companion computer would.
    sleep = "off" if transport == "semihosting" else "on"
    cmd = [program, "-M", QEMU_MACHINES[target], "-nographic", "-monitor", "none",
           "-icount", f"shift={ICOUNT_SHIFT},sleep={sleep}", "-kernel", str(elf)]
    if transport == "semihosting":
        rx, tx = _fifo(workdir / "fil_rx"), _fifo(workdir / "fil_tx")
        cmd += ["-serial", "none", "-semihosting-config", "enable=on,target=native"]
    else:
        rx, tx = _fifo(workdir / "serial.in"), _fifo(workdir / "serial.out")
        cmd += ["-serial", f"pipe:{workdir / 'serial'}"]
    return cmd, rx, tx


def _serve(proc: subprocess.Popen, tx: int, parser: FrameParser, loop: HostLoop, send: Callable,
           target: str, workdir: Path, start: float) -> float | None:
    """Answer the firmware's frames until ``loop.done``; the wall time to the boot frame."""
    boot_wall = None
    while not loop.done:
        ready, _, _ = select.select([tx], [], [], _SILENCE_S)
        if not ready:
            raise FilRunError(f"{target}: no frame from the firmware for {_SILENCE_S:.0f} s "
                              f"({len(loop.frames)} steps done)")
        data = os.read(tx, 65536)
        for frame in parser.feed(data):
            if isinstance(frame, BootFrame):
                boot_wall = time.perf_counter() - start
                send(loop.first_setpoint(frame.clock_fault))
            elif isinstance(frame, ForceFrame):
                reply = loop.on_force(frame)
                if loop.done:
                    break
                send(reply)
        if proc.poll() is not None and not loop.done:
            raise FilRunError(f"{target}: qemu-system-arm exited with status {proc.returncode} "
                              f"after {len(loop.frames)} steps (see {workdir / 'qemu.log'})")
    return boot_wall


def run_qemu(target: str, elf: Path, transport: str, loop: HostLoop, workdir: Path) -> EmulatorRun:
    """Boot ``elf`` in QEMU and serve its frames with ``loop`` until ``loop.done``.

    Parameters
    ----------
    target : str
        ``cortex-m4f`` or ``cortex-m3`` (:data:`QEMU_MACHINES`).
    elf : pathlib.Path
        The FIL image.
    transport : str
        ``semihosting`` (FIFOs ``fil_rx`` / ``fil_tx`` in ``workdir``) or ``mavlink``
        (``-serial pipe:``, FIFOs ``serial.in`` / ``serial.out``).
    loop : HostLoop
        The host side; it answers each frame.
    workdir : pathlib.Path
        QEMU's working folder (FIFOs and ``qemu.log``).

    Returns
    -------
    EmulatorRun

    Raises
    ------
    FilRunError
        If QEMU is missing, exits early or the firmware stops sending frames.
    """
    program = shutil.which("qemu-system-arm")
    if program is None:
        raise FilRunError("qemu-system-arm not found on PATH; run scripts/setup")
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    cmd, rx, tx = _command(program, target, elf, transport, workdir)

    def send(data: bytes | None) -> None:
        if transport == "semihosting":
            data = bytes([len(data)]) + data if data else b"\0"
        if data:
            os.set_blocking(rx, True)
            os.write(rx, data)

    parser = loop.parser()
    log = (workdir / "qemu.log").open("wb")
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=workdir, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
    try:
        boot_wall = _serve(proc, tx, parser, loop, send, target, workdir, start)
    finally:
        wall = time.perf_counter() - start
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        log.close()
        os.close(rx)
        os.close(tx)
    counts_per_insn = TIMER_HZ[target] * (1 << ICOUNT_SHIFT) * 1e-9
    return EmulatorRun(" ".join([Path(cmd[0]).name, *cmd[1:]]), boot_wall or 0.0, wall, None,
                       counts_per_insn, parser.bad)
