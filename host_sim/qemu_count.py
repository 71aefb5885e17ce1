"""Second opinion on the PIL instruction counts: the same controller object under QEMU.

The controller object is linked with a small harness that steps it over inputs
compiled into the image, calling a ``pil_mark`` function before every step:

``lpc2148``
    newlib/rdimon user-mode program, ``qemu-arm -cpu ti925t`` (ARMv4T).
``cortex-m3`` / ``cortex-m4f``
    bare-metal image with its own vector table on the ``mps2-an385`` /
    ``mps2-an386`` machine of ``qemu-system-arm``, semihosting for output.

QEMU runs one instruction per translation block (``-singlestep``, or
``-one-insn-per-tb`` on newer QEMU) with ``-d nochain,exec``, so every executed
instruction -- condition-failed ones and IT-block slots included -- logs one
``Trace`` line with its PC. A step's count is the number of lines between two
``pil_mark`` entries whose PC is outside the harness's own functions. The
outputs are printed too, so the two emulators are also compared bit for bit.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from host_sim.pil import PilError, read_elf
from pygen.core.errors import BuildError
from pygen.toolchain.firmware import cross_compiler, load_target


__all__ = ["QemuCounts", "QEMU_MACHINES", "qemu_available", "qemu_instruction_counts"]

#: How each target is run: (program, machine or CPU option).
QEMU_MACHINES = {
    "lpc2148": ("qemu-arm", ["-cpu", "ti925t"]),
    "cortex-m3": ("qemu-system-arm", ["-M", "mps2-an385"]),
    "cortex-m4f": ("qemu-system-arm", ["-M", "mps2-an386"]),
}

_HARNESS_HEAD = """\
/* QEMU instruction-count harness (host_sim.qemu_count). */
#include <stdint.h>
#include "{name}.h"

#define PIL_N {n}
static const uint32_t pil_e[PIL_N * {NAME}_NE] = {{
{e_words}
}};
static uint32_t pil_u[PIL_N * {NAME}_NU];
static int32_t pil_status[PIL_N];
static {name}_state_t pil_state;

void __attribute__((noinline)) pil_mark(int32_t k);
void __attribute__((noinline)) pil_mark(int32_t k)
{{
    __asm__ volatile("" : : "r"(k) : "memory");
}}

static void pil_run_all(void)
{{
    int32_t k, i;
    union {{ uint32_t w; float f; }} c;
    float e[{NAME}_NE], u[{NAME}_NU];
    {name}_init(&pil_state);
    for (k = 0; k < PIL_N; ++k) {{
        for (i = 0; i < {NAME}_NE; ++i) {{
            c.w = pil_e[k * {NAME}_NE + i];
            e[i] = c.f;
        }}
        pil_mark(k);
        pil_status[k] = (int32_t){name}_step(&pil_state, e, u);
        for (i = 0; i < {NAME}_NU; ++i) {{
            c.f = u[i];
            pil_u[k * {NAME}_NU + i] = c.w;
        }}
    }}
    pil_mark(-1);
}}

static void pil_hex(char *out, uint32_t w)
{{
    int i;
    for (i = 0; i < 8; ++i) {{
        out[i] = "0123456789abcdef"[(w >> (28 - 4 * i)) & 0xFu];
    }}
}}
"""

_MAIN_HOSTED = """
#include <stdio.h>
int main(void)
{
    int32_t k, i;
    char line[9];
    pil_run_all();
    line[8] = 0;
    for (k = 0; k < PIL_N; ++k) {
        printf("S %ld\\n", (long)pil_status[k]);
        for (i = 0; i < @NU@; ++i) {
            pil_hex(line, pil_u[k * @NU@ + i]);
            printf("U %s\\n", line);
        }
    }
    return 0;
}
"""

_MAIN_BARE = """
static uint32_t pil_semihost(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

static void pil_puts(const char *s)
{
    pil_semihost(0x04u, s); /* SYS_WRITE0 */
}

int main(void);
int main(void)
{
    int32_t k, i;
    char line[12];
    static const uint32_t exit_block[2] = { 0x20026u, 0u }; /* ADP_Stopped_ApplicationExit */
    pil_run_all();
    for (k = 0; k < PIL_N; ++k) {
        line[0] = 'S'; line[1] = ' ';
        pil_hex(line + 2, (uint32_t)pil_status[k]);
        line[10] = '\\n'; line[11] = 0;
        pil_puts(line);
        for (i = 0; i < @NU@; ++i) {
            line[0] = 'U';
            pil_hex(line + 2, pil_u[k * @NU@ + i]);
            pil_puts(line);
        }
    }
    pil_semihost(0x18u, (const void *)exit_block[0]); /* SYS_EXIT */
    for (;;) {
    }
}

extern uint32_t _sbss, _ebss, _estack;
void pil_reset(void);
void pil_reset(void)
{
    uint32_t *p;
    for (p = &_sbss; p < &_ebss; ++p) {
        *p = 0u;
    }
#if defined(__ARM_FP)
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20; /* CPACR: CP10, CP11 full access */
    __asm__ volatile("dsb\\n\\tisb" : : : "memory");
#endif
    (void)main();
}

__attribute__((section(".vectors"), used)) static const void *const pil_vectors[2] = {
    &_estack, (const void *)pil_reset,
};
"""

_BARE_LD = """\
MEMORY { CODE (rx) : ORIGIN = 0x00000000, LENGTH = 4M  RAM (rwx) : ORIGIN = 0x20000000, LENGTH = 256K }
SECTIONS {
    .text : { KEEP(*(.vectors)) *(.text*) *(.rodata*) . = ALIGN(4); } > CODE
    .bss (NOLOAD) : { _sbss = .; *(.bss*) *(COMMON) *(.data*) . = ALIGN(4); _ebss = .; } > RAM
    /DISCARD/ : { *(.ARM.exidx*) *(.ARM.extab*) }
    _estack = ORIGIN(RAM) + LENGTH(RAM);
}
"""


@dataclass(frozen=True)
class QemuCounts:
    """Per-step instruction counts and outputs of ``NAME_step`` under QEMU."""

    target: str
    instructions: np.ndarray
    outputs: np.ndarray  # float32 (n, NU)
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
    """Whether the QEMU program for ``target`` is on PATH."""
    return shutil.which(QEMU_MACHINES[target][0]) is not None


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
    """

    program, machine = QEMU_MACHINES[target]
    if shutil.which(program) is None:
        raise BuildError(f"{program} not found on PATH; install qemu-user / qemu-system-arm")
    spec = load_target(target)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    e32 = np.ascontiguousarray(e, dtype=np.float32)
    n, ne = e32.shape
    words = ",\n".join("    " + ", ".join(f"0x{w:08x}u" for w in row) for row in e32.view(np.uint32))
    hosted = target == "lpc2148"
    nu_text = f"{name.upper()}_NU"
    source = _HARNESS_HEAD.format(name=name, NAME=name.upper(), n=n, e_words=words)
    source += (_MAIN_HOSTED if hosted else _MAIN_BARE).replace("@NU@", nu_text)
    harness = out_dir / "qemu_harness.c"
    harness.write_text(source, encoding="utf-8")
    elf = out_dir / f"{name}_{target}_qemu.elf"
    cmd = [cross_compiler(), *spec.cpu_flags, "-std=c99", "-O2", "-ffp-contract=off", f"-I{include_dir}",
           str(harness), str(controller_object), "--specs=nano.specs", "-o", str(elf)]
    if hosted:
        cmd += ["--specs=rdimon.specs"]
    else:
        ld = out_dir / "qemu_bare.ld"
        ld.write_text(_BARE_LD, encoding="utf-8")
        cmd += ["-nostartfiles", "-T", str(ld), "-Wl,--start-group", "-lgcc", "-lc_nano", "-Wl,--end-group"]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, LC_ALL="C"))
    if proc.returncode != 0:
        raise PilError(f"{target}: building the QEMU harness failed: {proc.stderr.strip().splitlines()[-1:]}")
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
    status, outs = [], []
    for line in (proc.stdout + "\n" + proc.stderr).splitlines():  # semihosting writes to stderr
        if line.startswith("S "):
            v = int(line[2:], 16) if not hosted else int(line[2:])
            status.append(v - (1 << 32) if v >= 1 << 31 else v)
        elif line.startswith("U "):
            outs.append(int(line[2:], 16))
    nu = len(outs) // max(1, len(status))
    if len(status) != n or len(outs) != n * nu:
        raise PilError(f"{target}: QEMU harness printed {len(status)} of {n} steps")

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
    if len(counts) != n:
        raise PilError(f"{target}: found {len(counts)} steps in the QEMU trace, expected {n}")
    outputs = np.array(outs, dtype=np.uint32).view(np.float32).reshape(n, nu)
    return QemuCounts(target, np.array(counts, dtype=np.int64), outputs, np.array(status, dtype=np.int32),
                      " ".join(Path(run[0]).name if i == 0 else a for i, a in enumerate(run)))
