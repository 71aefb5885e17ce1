"""Build firmware images for the generated controller with arm-none-eabi-gcc.

The firmware sources live in a ``firmware/`` tree (see
:func:`~pygen.toolchain.targets.firmware_root`):

``firmware/common/``
    ``main.c`` (the one main loop shared by every target), ``board.h`` (the
    weak board hooks a user overrides) and ``port.h`` (what each target
    provides).
``firmware/<target>/``
    Startup code, ``port.c`` (clock, tick timer, interrupt masking), a
    linker script and ``target.json`` describing the part: CPU flags, memory
    sizes, clock, file names.

No compiler flag is written in this module: they all come from
:mod:`pygen.toolchain.targets` and ``target.json``.  The module adds only what
depends on the build itself: ``-D`` for the controller name and tick period, ``-I``
and ``-ffile-prefix-map`` options so that absolute paths never reach the
outputs.  The same inputs therefore give byte-identical ``.elf``, ``.bin``
and ``.hex`` files, whatever the output and controller directories are.

Example
-------
>>> from pathlib import Path
>>> from pygen.toolchain.firmware import build_firmware
>>> img = build_firmware("cortex-m4f", Path("out/c"), "hinf", Path("out/fw"),
...                      dt=0.01)                            # doctest: +SKIP
>>> img.flash_bytes, img.ram_bytes, img.step_stack_bytes     # doctest: +SKIP
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pygen.core.config import MavlinkSpec
from pygen.core.errors import BuildError, ConfigError
from pygen.toolchain.compile import IDENTIFIER, compile_object
from pygen.toolchain.compiler import cross_compiler
from pygen.toolchain.link import link_image, objcopy
from pygen.toolchain.mavlink import check_link_budget, mavlink_c_dir
from pygen.toolchain.measure import image_size, stack_usage
from pygen.toolchain.targets import (FIRMWARE_LDFLAGS, FIRMWARE_LIBS, TARGETS, BoardSpec, board_of,
                                     firmware_root, load_target)
from pygen.toolchain.uart import check_uart_baud

# TARGETS, BoardSpec, firmware_root, load_target, compile_object and cross_compiler are
# re-exported: callers of the firmware build import them from here.
__all__ = [
    "TARGETS",
    "BoardSpec",
    "FirmwareImage",
    "firmware_root",
    "load_target",
    "cross_compiler",
    "compile_object",
    "timer_counts",
    "link_defines",
    "build_firmware",
]


@dataclass(frozen=True)
class FirmwareImage:
    """A linked firmware image and its measurements.

    Attributes
    ----------
    target : str
        Target name.
    elf, bin, hex : pathlib.Path
        The linked ELF and its raw-binary and Intel-hex copies.  The raw
        binary starts at the flash origin.  A linker map is written next to
        the ELF with suffix ``.map`` (see :attr:`map`).
    flash_bytes : int
        ``text + data`` (code, constants and ``.data`` initial values).
    ram_bytes : int
        ``data + bss``, where bss includes the stacks that the linker script
        reserves.
    step_stack_bytes : int
        Stack frame of ``NAME_step`` itself, from GCC's ``-fstack-usage``.
        Frames of functions it calls (libgcc soft-float helpers, helper
        functions that were not inlined) are not included.
    objects : tuple of pathlib.Path
        Object files in link order.  ``objects[0]`` is the controller's
        ``NAME.o`` (see :attr:`controller_object`).
    """

    target: str
    elf: Path
    bin: Path
    hex: Path
    flash_bytes: int
    ram_bytes: int
    step_stack_bytes: int
    objects: tuple[Path, ...]

    @property
    def controller_object(self) -> Path:
        """pathlib.Path : The controller's object file, ``NAME.o``."""
        return self.objects[0]

    @property
    def map(self) -> Path:
        """pathlib.Path : The linker map written next to the ELF."""
        return self.elf.with_suffix(".map")

    def manifest_entry(self, base: Path) -> dict[str, object]:
        """Describe the image for a JSON build manifest.

        Parameters
        ----------
        base : pathlib.Path
            Paths inside `base` are written relative to it (POSIX form);
            others stay absolute.

        Returns
        -------
        dict
            ``target``, ``part``, ``description``, ``clock_hz``, ``elf``,
            ``bin``, ``hex``, ``map``, ``controller_object``,
            ``flash_bytes``, ``ram_bytes`` and ``step_stack_bytes``.
        """
        root = Path(base).resolve()

        def rel(path: Path) -> str:
            p = Path(path).resolve()
            return p.relative_to(root).as_posix() if p.is_relative_to(root) else str(p)

        spec = load_target(self.target)
        return {
            "target": self.target,
            "part": spec.part,
            "description": spec.description,
            "clock_hz": spec.clock_hz,
            "elf": rel(self.elf),
            "bin": rel(self.bin),
            "hex": rel(self.hex),
            "map": rel(self.map),
            "controller_object": rel(self.controller_object),
            "flash_bytes": self.flash_bytes,
            "ram_bytes": self.ram_bytes,
            "step_stack_bytes": self.step_stack_bytes,
        }


def timer_counts(board: BoardSpec, dt: float) -> int:
    """Tick timer period, in timer clock cycles, for a controller sample time.

    Parameters
    ----------
    board : BoardSpec
        The target; its tick timer runs from ``timer_clock_hz`` and counts at most
        ``timer_max_counts``.
    dt : float
        Controller sample time in seconds; the tick rate is ``1 / dt``.

    Returns
    -------
    int
        ``round(timer_clock_hz * dt)``, between 2 and ``timer_max_counts``.

    Raises
    ------
    ConfigError
        If `dt` is not a positive finite number, or the tick rate is outside what
        the timer can produce or not reachable within 0.01 %.
    """
    try:
        tick_hz = 1.0 / float(dt)
    except (TypeError, ValueError, ZeroDivisionError, OverflowError):
        raise ConfigError(f"the controller sample time must be a positive finite number, got {dt!r}") from None
    if not (math.isfinite(tick_hz) and tick_hz > 0.0):
        raise ConfigError(f"the controller sample time must be a positive finite number, got {dt!r}")
    counts = round(board.timer_clock_hz / tick_hz)
    if counts < 2 or counts > board.timer_max_counts:
        lo = board.timer_clock_hz / board.timer_max_counts
        hi = board.timer_clock_hz / 2
        raise ConfigError(
            f"{board.name}: tick rate {tick_hz:g} Hz is outside what the tick timer "
            f"can produce from {board.timer_clock_hz} Hz ({lo:g} .. {hi:g} Hz)"
        )
    actual = board.timer_clock_hz / counts
    if abs(actual - tick_hz) > 1e-4 * tick_hz:
        raise ConfigError(
            f"{board.name}: tick rate {tick_hz:g} Hz is not reachable from "
            f"{board.timer_clock_hz} Hz within 0.01% (nearest {actual:g} Hz)"
        )
    return counts


def link_defines(mavlink: MavlinkSpec, dt: float) -> dict[str, str]:
    """The ``-D`` settings of the MAVLink board link (``firmware/common/link.h``) from ``[mavlink]``.

    Parameters
    ----------
    mavlink : MavlinkSpec
        The config's ``[mavlink]``.
    dt : float
        Controller period, s.

    Returns
    -------
    dict of str to str
        ``PYGEN_MAV_*`` macros: ids, hover thrust (a float32 literal), the velocity timeout
        and the heartbeat interval in steps (rounded up, at least 1), the period in us, the
        UART bit rate.
    """
    steps = max(1, math.ceil(mavlink.velocity_timeout / dt - 1e-9))
    return {
        "PYGEN_MAV_SYSTEM_ID": f"{mavlink.system_id}u",
        "PYGEN_MAV_COMPONENT_ID": f"{mavlink.component_id}u",
        "PYGEN_MAV_AUTOPILOT_ID": f"{mavlink.autopilot_component}u",
        "PYGEN_MAV_HOVER_THRUST": f"{float(np.float32(mavlink.hover_thrust)):.9g}f",
        "PYGEN_MAV_TIMEOUT_TICKS": f"{steps}u",
        "PYGEN_MAV_HEARTBEAT_TICKS": f"{max(1, round(1.0 / dt))}u",
        "PYGEN_MAV_PERIOD_US": f"{max(1, round(dt * 1e6))}u",
        "PYGEN_MAV_BAUD": f"{mavlink.baud}u",
    }


def build_firmware(
    target: str | BoardSpec,
    controller_dir: Path,
    name: str,
    out_dir: Path,
    dt: float,
    *,
    extra_sources: Sequence[Path] = (),
    extra_include_dirs: Sequence[Path] = (),
    mavlink: MavlinkSpec = MavlinkSpec(),
) -> FirmwareImage:
    """Compile and link a firmware image for one target.

    Compiles ``controller_dir/NAME.c``, ``firmware/common/main.c``, the
    target's startup and port sources and any `extra_sources` (for example
    a ``board.c`` that overrides the weak board hooks), links
    ``out_dir/NAME_TARGET.elf`` with the target's linker script, and writes
    ``.bin``, ``.hex`` and ``.map`` files next to it.  Objects go to
    ``out_dir/obj/{controller,common,target,extra}/``.

    Parameters
    ----------
    target : str or BoardSpec
        Target name (one of :data:`TARGETS`) or loaded description.
    controller_dir : pathlib.Path
        Folder holding the generated ``NAME.h`` and ``NAME.c``.
    name : str
        Controller name, a C identifier (``hinf`` by default in pygen).
    out_dir : pathlib.Path
        Output folder, created if needed.
    dt : float
        The controller's sample time in seconds (the ``NAME_DT`` it was generated
        with); the tick timer runs at ``1 / dt`` (:func:`timer_counts`).
    extra_sources : sequence of pathlib.Path, optional
        More ``.c`` or ``.S`` files to compile and link.
    extra_include_dirs : sequence of pathlib.Path, optional
        More ``-I`` folders for every firmware source.
    mavlink : MavlinkSpec, optional
        The board link's settings (``[mavlink]``; :func:`link_defines`).

    Returns
    -------
    FirmwareImage
        Paths and sizes of the image.

    Raises
    ------
    ConfigError
        If the target, name or sample time is invalid.
    BuildError
        If the compiler is missing, the controller files are missing, a
        compile or link step fails (one-line message naming the target), or
        the per-step MAVLink stream does not fit its share of the period at
        ``mavlink.baud`` (:func:`pygen.toolchain.mavlink.check_link_budget`), or the
        target's UART cannot make that rate within 2 % (:func:`pygen.toolchain.uart.check_uart_baud`).
    """
    spec = board_of(target)
    if not isinstance(name, str) or not IDENTIFIER.match(name):
        raise ConfigError(f"controller name {name!r} is not a C identifier")
    controller_dir = Path(controller_dir).resolve()
    for file in (controller_dir / f"{name}.h", controller_dir / f"{name}.c"):
        if not file.is_file():
            raise BuildError(f"{spec.name}: controller file {file} does not exist")
    counts = timer_counts(spec, dt)  # validates dt
    check_link_budget(mavlink.baud, dt)
    check_uart_baud(spec, mavlink.baud)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    out_dir = out_dir.resolve()
    objects = _compile_sources(spec, controller_dir, name, out_dir, counts,
                               [Path(s).resolve() for s in extra_sources],
                               [Path(d).resolve() for d in extra_include_dirs], link_defines(mavlink, dt))

    stem = f"{name}_{spec.name}"
    elf, bin_path, hex_path = (out_dir / f"{stem}{ext}" for ext in (".elf", ".bin", ".hex"))
    options = [*FIRMWARE_LDFLAGS, "-T", str(spec.linker_script_path), f"-L{spec.directory}",
               f"-Wl,-Map={stem}.map"]
    link_image(spec, elf, objects, options=options, libs=FIRMWARE_LIBS)
    objcopy(spec, elf, bin_path, "binary")
    objcopy(spec, elf, hex_path, "ihex")
    size = image_size(elf, spec.name)
    su = objects[0].with_suffix(".su")
    step_stack = stack_usage(su, f"{name}_step")
    if step_stack is None:
        raise BuildError(f"{spec.name}: {name}_step not found in {su.name}; the controller must define it")
    return FirmwareImage(
        target=spec.name,
        elf=elf,
        bin=bin_path,
        hex=hex_path,
        flash_bytes=size.flash,
        ram_bytes=size.ram,
        step_stack_bytes=step_stack,
        objects=tuple(objects),
    )


def _compile_sources(spec: BoardSpec, controller_dir: Path, name: str, out_dir: Path, counts: int,
                     extras: list[Path], extra_incs: list[Path], link: dict[str, str]) -> list[Path]:
    """Compile the controller, main.c, the target's sources and the extras, in link order."""
    root = firmware_root().resolve()
    common_dir = root / "common"
    mavlink_dir = mavlink_c_dir().resolve()
    prefix_map: dict[Path, str] = {root: "firmware", out_dir: "build", controller_dir: "controller",
                                   mavlink_dir: "mavlink"}
    for i, inc in enumerate(extra_incs):
        prefix_map.setdefault(inc, f"include{i}")
    for i, src in enumerate(extras):
        prefix_map.setdefault(src.parent, f"extra{i}")
    defines: dict[str, str | int | None] = {
        "PYGEN_NAME": name,
        "PYGEN_NAME_UPPER": name.upper(),
        "PYGEN_HEADER": f'"{name}.h"',
        "PYGEN_TIMER_CLOCK_HZ": f"{spec.timer_clock_hz}u",
        "PYGEN_TIMER_COUNTS": f"{counts}u",
        **link,
    }
    fw_includes = [controller_dir, common_dir, spec.directory.resolve(), *extra_incs]
    obj_root = out_dir / "obj"
    objects = [
        compile_object(spec, controller_dir / f"{name}.c", obj_root / "controller",
                       [controller_dir, *extra_incs], None, prefix_map=prefix_map),
        compile_object(spec, common_dir / "main.c", obj_root / "common", fw_includes, defines,
                       prefix_map=prefix_map, system_include_dirs=[mavlink_dir]),
    ]
    for folder, sources in (("target", spec.source_paths), ("extra", extras)):
        objects += [compile_object(spec, src, obj_root / folder, fw_includes, defines, prefix_map=prefix_map,
                                   system_include_dirs=[mavlink_dir])
                    for src in sources]
    stems = [o.stem for o in objects[2:]]
    if len(set(stems)) != len(stems):
        raise BuildError(f"{spec.name}: two target or extra sources share the file name stem")
    return objects
