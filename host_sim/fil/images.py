"""The firmware-in-the-loop builds: ``pygen build``'s images with the fewest changes an
emulator needs, and a check that the controller and main-loop objects are the shipped ones.

What differs from the shipped image (:func:`pygen.toolchain.firmware.build_firmware` with the
target's own ``target.json``):

========== ============ ==================================================================
target     transport    difference
========== ============ ==================================================================
lpc2148    mavlink      none: the shipped image
lpc2148    semihosting  ``uart.o`` replaced by ``link_semihost.o``
cortex-m4f mavlink      none: the shipped image
cortex-m4f semihosting  ``uart.o`` replaced by ``link_semihost.o``
cortex-m3  mavlink      relinked with ``fil_mps2_an385.ld`` (RAM at 0x20000000, as no QEMU
                        machine has RAM at 0x10000000); ``uart.o`` replaced by
                        ``uart_cmsdk.o`` (mps2-an385 has a CMSDK UART, not the LPC1768's)
cortex-m3  semihosting  the same relink; ``uart.o`` replaced by ``link_semihost.o``
========== ============ ==================================================================

The slow-step variant (overrun test) also replaces ``board_link.o`` by the same source
compiled with ``PYGEN_LINK_SLOW_EVERY`` / ``PYGEN_LINK_SLOW_TICKS``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from pygen.core.config import MavlinkSpec
from pygen.core.errors import ConfigError, choice
from pygen.toolchain.firmware import FirmwareImage, build_firmware
from pygen.toolchain.targets import BoardSpec, load_target

__all__ = ["TRANSPORTS", "SlowStep", "FilImage", "fil_spec", "build_fil_image"]

#: ``semihosting``: MAVLink frames through semihosting files (deterministic, FIL build);
#: ``mavlink``: MAVLink on the shipped image's UART driver.
TRANSPORTS = ("semihosting", "mavlink")

_SEMIHOST = "../common/link_semihost.c"
_BOARD_LINK = "../common/board_link.c"


@dataclass(frozen=True)
class SlowStep:
    """Every ``every``-th step waits in ``board_write_force`` until ``ticks`` more ticks
    have arrived: ``ticks`` deliberate overruns per slow step."""

    every: int
    ticks: int


@dataclass(frozen=True)
class FilImage:
    """A FIL image, the shipped image it was checked against and what differs."""

    target: str
    transport: str
    image: FirmwareImage
    shipped: FirmwareImage
    identical_objects: tuple[str, ...]
    differences: str


def fil_spec(target: str, transport: str) -> tuple[BoardSpec, str]:
    """The board description of a FIL build and a one-line account of the changes.

    Parameters
    ----------
    target : str
        Target name.
    transport : str
        One of :data:`TRANSPORTS`.

    Returns
    -------
    board : BoardSpec
        The shipped board with the FIL's sources and linker script.
    differences : str
        What differs from the shipped image.

    Raises
    ------
    ConfigError
        If `transport` is unknown.
    """
    choice(transport, TRANSPORTS, "transport")
    spec = load_target(target)
    changes = []
    uart = "uart.c"
    if transport == "semihosting":
        replacement = _SEMIHOST
        changes.append("uart.o -> link_semihost.o")
    elif target == "cortex-m3":
        replacement = "uart_cmsdk.c"
        changes.append("uart.o -> uart_cmsdk.o")
    else:
        replacement = uart
    sources = tuple(replacement if s == uart else s for s in spec.sources)
    linker_script = spec.linker_script
    if target == "cortex-m3":
        linker_script = "fil_mps2_an385.ld"
        changes.insert(0, "relinked with fil_mps2_an385.ld (RAM at 0x20000000)")
    fil = dataclasses.replace(spec, sources=sources, linker_script=linker_script)
    return fil, "; ".join(changes) or "none (the shipped image)"


def _objects_by_role(image: FirmwareImage) -> dict[str, Path]:
    return {f"{o.parent.name}/{o.name}": o for o in image.objects}


def build_fil_image(target: str, controller_dir: Path, name: str, dt: float, out_dir: Path,
                    transport: str = "semihosting", slow: SlowStep | None = None, *,
                    mavlink: MavlinkSpec = MavlinkSpec()) -> FilImage:
    """Build the shipped image and the FIL image of ``target`` from the same sources.

    Parameters
    ----------
    target : str
        ``lpc2148``, ``cortex-m3`` or ``cortex-m4f``.
    controller_dir : pathlib.Path
        Folder with the generated ``NAME.h`` / ``NAME.c``.
    name : str
        Controller name.
    dt : float
        Controller period, s (the tick rate is ``1 / dt``, as in ``pygen build``).
    out_dir : pathlib.Path
        ``shipped/`` and ``fil/`` (and ``slow/``) are built below it.
    transport : str
        ``semihosting`` or ``mavlink`` (the UART).
    slow : SlowStep, optional
        Build the deliberately slow board link (overrun test).
    mavlink : MavlinkSpec, optional
        The board link's ``[mavlink]`` settings (both images get them).

    Returns
    -------
    FilImage
        Both images, the objects found byte-identical and what differs.

    Raises
    ------
    ConfigError
        If the controller or main-loop object differs from the shipped one.
    """
    out_dir = Path(out_dir)
    shipped = build_firmware(target, controller_dir, name, out_dir / "shipped", dt, mavlink=mavlink)
    spec, differences = fil_spec(target, transport)
    extra: list[Path] = []
    if slow is not None:
        spec = dataclasses.replace(spec, sources=tuple(s for s in spec.sources if s != _BOARD_LINK))
        wrapper = out_dir / "slow" / "board_link_slow.c"
        wrapper.parent.mkdir(parents=True, exist_ok=True)
        wrapper.write_text(
            "/* board_link.c with a deliberately slow step (pygen fil overrun test). */\n"
            f"#define PYGEN_LINK_SLOW_EVERY {int(slow.every)}\n"
            f"#define PYGEN_LINK_SLOW_TICKS {int(slow.ticks)}\n"
            '#include "board_link.c"\n', encoding="utf-8")
        extra.append(wrapper)
        differences += f"; board_link.o -> board_link_slow.o (every {slow.every}th step {slow.ticks} ticks late)"
    image = build_firmware(spec, controller_dir, name, out_dir / "fil", dt, extra_sources=extra, mavlink=mavlink)
    ours, theirs = _objects_by_role(image), _objects_by_role(shipped)
    same = tuple(sorted(k for k, p in ours.items() if k in theirs and p.read_bytes() == theirs[k].read_bytes()))
    for must in (f"controller/{name}.o", "common/main.o"):
        if must not in same:
            raise ConfigError(f"{target}: FIL object {must} differs from the shipped one")
    return FilImage(target, transport, image, shipped, same, differences)
