"""The one place that defines the targets and the compiler flags.

Every compile and link pygen runs takes its flags from here: the firmware build
(:mod:`pygen.toolchain.firmware`), the host build of the generated C
(:data:`HOST_CFLAGS`, used by ``pygen build``'s host target and the cffi builds), the
PIL image and the QEMU harness (:mod:`host_sim.pil`, :mod:`host_sim.qemu_count`).
What is particular to one part (its CPU flags, memory map, clock, startup files)
is in ``firmware/<target>/target.json``, read by :func:`load_target` into a
:class:`BoardSpec`.

Example
-------
>>> from pygen.toolchain.targets import TARGETS, load_target
>>> TARGETS
('lpc2148', 'cortex-m3', 'cortex-m4f')
>>> load_target("cortex-m4f").cpu_flags                       # doctest: +SKIP
('-mcpu=cortex-m4', '-mthumb', '-mfpu=fpv4-sp-d16', '-mfloat-abi=hard')
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from pygen.core.errors import BuildError, ConfigError, choice
from pygen.core.jsonfile import read_json_object
from pygen.core.resources import data_root
from pygen.core.targets import FIRMWARE_TARGETS

__all__ = [
    "TARGETS",
    "MAX_TARGET_BYTES",
    "STRICT_WARNINGS",
    "ARM_CFLAGS",
    "ARM_ASFLAGS",
    "FIRMWARE_LDFLAGS",
    "FIRMWARE_LIBS",
    "BARE_LDFLAGS",
    "BARE_LIBS",
    "HOSTED_LDFLAGS",
    "SEMIHOSTED_BARE_LDFLAGS",
    "HOST_CFLAGS",
    "BoardSpec",
    "firmware_root",
    "load_target",
    "board_of",
]

#: Names of the supported firmware targets (folders under ``firmware/``).
TARGETS: tuple[str, ...] = FIRMWARE_TARGETS

#: Largest ``target.json`` read (a board description is a few hundred bytes).
MAX_TARGET_BYTES = 1 << 20

#: C standard and warnings every C file pygen compiles gets, on the host and the targets.
STRICT_WARNINGS: tuple[str, ...] = (
    "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion",
    "-Wdouble-promotion", "-Wfloat-conversion", "-Wswitch-default", "-Werror",
)
#: Code generation for ARM C files: ``-ffp-contract=off`` keeps ``a*b+c`` unfused, which
#: bit-identity with the float32 reference depends on; ``-fstack-usage`` writes ``.su`` files.
ARM_CFLAGS: tuple[str, ...] = (
    "-O2", "-g", "-ffp-contract=off", "-ffunction-sections", "-fdata-sections",
    "-fno-common", "-fstack-usage",
)
#: Assembler flags for ``.S`` files.
ARM_ASFLAGS: tuple[str, ...] = ("-g", "-Wa,--fatal-warnings")
#: Linker flags of a firmware image (its startup code is the target's own).
FIRMWARE_LDFLAGS: tuple[str, ...] = (
    "-nostartfiles", "--specs=nano.specs", "--specs=nosys.specs",
    "-Wl,--gc-sections", "-Wl,--build-id=none", "-Wl,--fatal-warnings",
)
#: Libraries of a firmware image.
FIRMWARE_LIBS: tuple[str, ...] = ("-lm",)
#: Linker flags of an image without startup code or C library start files (the PIL image).
BARE_LDFLAGS: tuple[str, ...] = ("-nostartfiles", "-nostdlib", "-Wl,--gc-sections", "-Wl,--build-id=none")
#: The libraries a bare image links: libgcc's soft-float helpers and newlib-nano.
BARE_LIBS: tuple[str, ...] = ("-Wl,--start-group", "-lgcc", "-lc_nano", "-Wl,--end-group")
#: A newlib user-mode program whose I/O goes to the host by semihosting (``qemu-arm``).
HOSTED_LDFLAGS: tuple[str, ...] = ("--specs=nano.specs", "--specs=rdimon.specs")
#: A bare-metal program with its own vector table and linker script, newlib-nano for helpers.
SEMIHOSTED_BARE_LDFLAGS: tuple[str, ...] = ("--specs=nano.specs", "-nostartfiles")
#: Host builds of generated C (``pygen build --target host``, the cffi modules, the benchmarks).
HOST_CFLAGS: tuple[str, ...] = (
    STRICT_WARNINGS[0], "-O2", *STRICT_WARNINGS[1:], "-ffp-contract=off", "-fno-fast-math",
)


@dataclass(frozen=True)
class BoardSpec:
    """One firmware target's board, as described by its ``target.json``.

    Attributes
    ----------
    name : str
        Target name, one of :data:`TARGETS`.
    part : str
        Microcontroller part, e.g. ``"NXP LPC2148"``.
    description : str
        One-line description (core, float ABI, clock, tick source).
    cpu_flags : tuple of str
        Compiler flags selecting the CPU and float ABI, used for compiling
        and linking.
    linker_script : str
        File name of the linker script inside :attr:`directory`.
    startup : tuple of str
        Startup source files inside :attr:`directory`.
    sources : tuple of str
        Other target sources (``port.c``) inside :attr:`directory`.
    clock_hz : int
        CPU clock the startup code configures.
    uart : str
        The board link's UART: ``nxp-16550`` (LPC2148, LPC1768: ``firmware/common/lpc_uart.h``)
        or ``stm32-usart`` (STM32F407 USART1); how its bit-rate divisor is formed.
    uart_clock_hz : int
        The UART's peripheral clock when the clock tree came up as planned.
    timer_clock_hz : int
        Input clock of the tick timer.
    timer_max_counts : int
        Largest tick period the timer can count, in timer clock cycles.
    flash_origin, flash_bytes : int
        Start address and size of the part's flash.
    ram_origin, ram_bytes : int
        Start address and size of the RAM the firmware uses.
    cpu_arch : str
        ``Tag_CPU_arch`` that ``readelf -A`` reports for the image.
    directory : pathlib.Path
        Folder holding the target's files.
    """

    name: str
    part: str
    description: str
    cpu_flags: tuple[str, ...]
    linker_script: str
    startup: tuple[str, ...]
    sources: tuple[str, ...]
    clock_hz: int
    uart: str
    uart_clock_hz: int
    timer_clock_hz: int
    timer_max_counts: int
    flash_origin: int
    flash_bytes: int
    ram_origin: int
    ram_bytes: int
    cpu_arch: str
    directory: Path

    @property
    def linker_script_path(self) -> Path:
        """pathlib.Path : Absolute path of the linker script."""
        return self.directory / self.linker_script

    @property
    def source_paths(self) -> tuple[Path, ...]:
        """tuple of pathlib.Path : Startup files, then the other sources."""
        return tuple(self.directory / f for f in self.startup + self.sources)


def firmware_root() -> Path:
    """Locate the firmware source tree.

    Returns
    -------
    pathlib.Path
        ``pygen/_data/firmware`` if it exists (installed wheel), else the
        repository's top-level ``firmware/`` folder.

    Raises
    ------
    BuildError
        If neither folder exists.
    """
    return data_root("firmware")


def _int_field(data: Mapping, key: str, path: Path) -> int:
    value = data.get(key)
    if isinstance(value, bool):
        raise BuildError(f"{path}: {key} must be an integer")
    if isinstance(value, int):
        return value
    if isinstance(value, str):
        try:
            return int(value, 0)
        except ValueError:
            pass
    raise BuildError(f"{path}: {key} must be an integer or an integer string, got {value!r}")


def _str_list(data: Mapping, key: str, path: Path) -> tuple[str, ...]:
    value = data.get(key)
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise BuildError(f"{path}: {key} must be a list of strings")
    return tuple(value)


def _str_field(data: Mapping, key: str, path: Path) -> str:
    value = data.get(key)
    if not isinstance(value, str) or not value:
        raise BuildError(f"{path}: {key} must be a non-empty string")
    return value


def load_target(name: str) -> BoardSpec:
    """Load a target description from ``firmware/<name>/target.json``.

    Parameters
    ----------
    name : str
        Target name, one of :data:`TARGETS`.

    Returns
    -------
    BoardSpec
        The parsed description.

    Raises
    ------
    ConfigError
        If `name` is not a known target.
    BuildError
        If ``target.json`` is missing or malformed.
    """
    choice(name, TARGETS, "firmware target", error=ConfigError)
    directory = firmware_root() / name
    path = directory / "target.json"
    data = read_json_object(path, MAX_TARGET_BYTES, "firmware target description",
                            f"{MAX_TARGET_BYTES >> 10} kB", BuildError)
    if data.get("name") != name:
        raise BuildError(f"{path}: name is {data.get('name')!r}, expected {name!r}")
    ints = {key: _int_field(data, key, path) for key in (
        "clock_hz", "uart_clock_hz", "timer_clock_hz", "timer_max_counts", "flash_origin", "flash_bytes", "ram_origin", "ram_bytes")}
    spec = BoardSpec(
        name=name,
        part=_str_field(data, "part", path),
        description=_str_field(data, "description", path),
        cpu_flags=_str_list(data, "cpu_flags", path),
        linker_script=_str_field(data, "linker_script", path),
        startup=_str_list(data, "startup", path),
        sources=_str_list(data, "sources", path),
        cpu_arch=_str_field(data, "cpu_arch", path),
        uart=_str_field(data, "uart", path),
        directory=directory,
        **ints,
    )
    for file in (spec.linker_script_path, *spec.source_paths):
        if not file.is_file():
            raise BuildError(f"{path}: listed file {file.name} does not exist in {directory}")
    return spec


def board_of(target: str | BoardSpec) -> BoardSpec:
    """The board of `target`: a :class:`BoardSpec` as it is, a name loaded with :func:`load_target`.

    Parameters
    ----------
    target : str or BoardSpec
        Target name or loaded description.

    Returns
    -------
    BoardSpec
    """
    return target if isinstance(target, BoardSpec) else load_target(target)
