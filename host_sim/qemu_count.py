"""Second opinion on the PIL instruction counts: the same controller object under QEMU.

The controller object is linked with a small harness (``qemu_harness.c``) that steps it
over inputs compiled into the image, calling a ``pil_mark`` function before every step:

``lpc2148``
    newlib/rdimon user-mode program, ``qemu-arm -cpu ti925t`` (ARMv4T).
``cortex-m3`` / ``cortex-m4f``
    bare-metal image with its own vector table (``qemu_bare.ld``) on the ``mps2-an385`` /
    ``mps2-an386`` machine of ``qemu-system-arm``, semihosting for output.

QEMU runs one instruction per translation block (``-singlestep``, or
``-one-insn-per-tb`` on newer QEMU) with ``-d nochain,exec``, so every executed
instruction -- condition-failed ones and IT-block slots included -- logs one
``Trace`` line with its PC. A step's count is the number of lines between two
``pil_mark`` entries whose PC is outside the harness's own functions. The
outputs are printed too, so the two emulators are also compared bit for bit.
"""
from __future__ import annotations

import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from host_sim.pil import PilError, read_elf
from pygen.core.errors import BuildError
from pygen.toolchain.compile import compile_object
from pygen.toolchain.link import link_image
from pygen.toolchain.targets import BARE_LIBS, HOSTED_LDFLAGS, SEMIHOSTED_BARE_LDFLAGS, load_target


__all__ = ["QemuCounts", "QEMU_MACHINES", "qemu_available", "qemu_instruction_counts"]

#: How each target is run: (program, machine or CPU option).
QEMU_MACHINES = {
    "lpc2148": ("qemu-arm", ["-cpu", "ti925t"]),
    "cortex-m3": ("qemu-system-arm", ["-M", "mps2-an385"]),
    "cortex-m4f": ("qemu-system-arm", ["-M", "mps2-an386"]),
}
_HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class QemuCounts:
    """Per-step instruction counts and outputs of ``NAME_step`` under QEMU.

    Attributes
    ----------
    target : str
        Target name.
    instructions : numpy.ndarray
        Instructions of each step, (n,) int64.
    outputs : numpy.ndarray
        The step's outputs, (n, NU) float32.
    status : numpy.ndarray
        The step's statuses, (n,) int32.
    command : str
        The QEMU command line (program name without its folder).
    """

    target: str
    instructions: np.ndarray
    outputs: np.ndarray
    status: np.ndarray
    command: str


def _singlestep_flags(program: str) -> list[str]:
    out = subprocess.run([program, "--version"], capture_output=True, text=True).stdout
    m = re.search(r"version (\d+)\.(\d+)", out)
    major, minor = (int(m.group(1)), int(m.group(2))) if m else (0, 0)
    if (major, minor) >= (8, 1):
        return ["-one-insn-per-tb"] if program == "qemu-arm" else ["-accel", "tcg,one-insn-per-tb=on"]
    return ["-singlestep"]


def qemu_available(target: str) -> bool:
    """Whether the QEMU program for a target is on ``PATH``.

    Parameters
    ----------
    target : str
        One of the keys of :data:`QEMU_MACHINES`.

    Returns
    -------
    bool
    """
    return shutil.which(QEMU_MACHINES[target][0]) is not None


def _build_harness(target: str, controller_object: Path, include_dir: Path, name: str, e32: np.ndarray,
                   out_dir: Path) -> Path:
    """Compile ``qemu_harness.c`` with the inputs and link it with the controller object."""
    spec = load_target(target)
    hosted = target == "lpc2148"
    rows = ",\n".join("    " + ", ".join(f"0x{w:08x}u" for w in row) for row in e32.view(np.uint32))
    (out_dir / "qemu_inputs.h").write_text(
        "/* Inputs of the QEMU harness (host_sim.qemu_count): float32 bit patterns, one row per step. */\n"
        f"#define PIL_N {len(e32)}\nstatic const uint32_t pil_e[PIL_N * PIL_NE] = {{\n{rows}\n}};\n",
        encoding="utf-8")
    upper = name.upper()
    defines: dict[str, str | None] = {
        "PIL_HEADER": f'"{name}.h"', "PIL_STATE_T": f"{name}_state_t", "PIL_INIT": f"{name}_init",
        "PIL_STEP": f"{name}_step", "PIL_NE": f"{upper}_NE", "PIL_NU": f"{upper}_NU",
    }
    if hosted:
        defines["PIL_HOSTED"] = None
    harness = compile_object(spec, _HERE / "qemu_harness.c", out_dir / "obj", [Path(include_dir), out_dir], defines)
    options = list(HOSTED_LDFLAGS) if hosted else [*SEMIHOSTED_BARE_LDFLAGS, "-T", str(_HERE / "qemu_bare.ld")]
    return link_image(spec, out_dir / f"{name}_{target}_qemu.elf", [harness, Path(controller_object)],
                      options=options, libs=() if hosted else BARE_LIBS)


def _outputs(text: str, hosted: bool, n: int, target: str) -> tuple[list[int], list[int], int]:
    """Statuses and output words the harness printed (semihosting writes to stderr)."""
    status, outs = [], []
    for line in text.splitlines():
        if line.startswith("S "):
            v = int(line[2:], 16) if not hosted else int(line[2:])
            status.append(v - (1 << 32) if v >= 1 << 31 else v)
        elif line.startswith("U "):
            outs.append(int(line[2:], 16))
    nu = len(outs) // max(1, len(status))
    if len(status) != n or len(outs) != n * nu:
        raise PilError(f"{target}: QEMU harness printed {len(status)} of {n} steps")
    return status, outs, nu


def _trace_counts(elf: Path, log: Path) -> list[int]:
    """Instructions between consecutive ``pil_mark`` entries, outside the harness's own functions."""
    image = read_elf(elf)
    own = ("pil_mark", "pil_run_all", "main", "pil_hex", "pil_semihost", "pil_puts", "pil_reset")
    ranges = [(v & ~1, (v & ~1) + size) for k, (v, size) in image.symbols.items() if k in own and size]
    mark = image.symbols["pil_mark"][0] & ~1
    counts: list[int] = []
    current = None
    pc_re = re.compile(r"\[[0-9a-f]+/([0-9a-f]+)/")
    with log.open() as fh:
        for line in fh:
            m = pc_re.search(line)
            if not m:
                continue
            pc = int(m.group(1), 16)
            if pc == mark:
                if current is not None:
                    counts.append(current)
                current = 0
            elif current is not None and not any(lo <= pc < hi for lo, hi in ranges):
                current += 1
    return counts


def qemu_instruction_counts(
    target: str, controller_object: Path, include_dir: Path, name: str, e: np.ndarray, out_dir: Path
) -> QemuCounts:
    """Run ``NAME_step`` over the rows of ``e`` under QEMU and count its instructions.

    Parameters
    ----------
    target : str
        ``lpc2148``, ``cortex-m3`` or ``cortex-m4f``.
    controller_object : pathlib.Path
        The controller's object for that target (the one the PIL runs).
    include_dir : pathlib.Path
        Folder with ``NAME.h``.
    name : str
        Controller name prefix.
    e : numpy.ndarray
        Inputs, (n, NE) float32; keep n small (tens): the trace logs every instruction.
    out_dir : pathlib.Path
        Work folder (harness, image, trace log).

    Returns
    -------
    QemuCounts

    Raises
    ------
    BuildError
        If QEMU or the cross toolchain is missing, or the harness does not build.
    PilError
        If QEMU fails or its output or trace does not hold every step.
    """
    program, machine = QEMU_MACHINES[target]
    if shutil.which(program) is None:
        raise BuildError(f"{program} not found on PATH; install qemu-user / qemu-system-arm")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    e32 = np.ascontiguousarray(e, dtype=np.float32)
    n = len(e32)
    hosted = target == "lpc2148"
    elf = _build_harness(target, controller_object, include_dir, name, e32, out_dir)
    log = out_dir / "qemu_exec.log"
    run = [program, *machine]
    if not hosted:
        run += ["-nographic", "-monitor", "none", "-serial", "none",
                "-semihosting-config", "enable=on,target=native", "-kernel", str(elf)]
    run += [*_singlestep_flags(program), "-d", "nochain,exec", "-D", str(log)]
    if hosted:
        run += [str(elf)]
    proc = subprocess.run(run, capture_output=True, text=True, timeout=300)
    if proc.returncode != 0:
        raise PilError(f"{target}: {' '.join(run[:3])} exited with status {proc.returncode}: {proc.stderr.strip()[:200]}")
    status, outs, nu = _outputs(proc.stdout + "\n" + proc.stderr, hosted, n, target)
    counts = _trace_counts(elf, log)
    if len(counts) != n:
        raise PilError(f"{target}: found {len(counts)} steps in the QEMU trace, expected {n}")
    outputs = np.array(outs, dtype=np.uint32).view(np.float32).reshape(n, nu)
    return QemuCounts(target, np.array(counts, dtype=np.int64), outputs, np.array(status, dtype=np.int32),
                      " ".join(Path(run[0]).name if i == 0 else a for i, a in enumerate(run)))
