"""Linking an ARM image and converting it: the one ARM link every image goes through.

The firmware image, the PIL image and the QEMU harness all link with
:func:`link_image`; only their options differ (the named flag sets in
:mod:`pygen.toolchain.targets`).
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from pygen.toolchain.compiler import binutil, cross_compiler, run_tool
from pygen.toolchain.targets import BoardSpec

__all__ = ["link_image", "objcopy"]


def link_image(board: BoardSpec, elf: Path, objects: Sequence[Path], *, options: Sequence[str] = (),
               libs: Sequence[str] = ()) -> Path:
    """Link objects into an ELF image with ``arm-none-eabi-gcc``.

    The linker runs in the ELF's folder and is given paths relative to it, so the
    command and the map hold no absolute output path.

    Parameters
    ----------
    board : BoardSpec
        The target (its CPU flags select the multilib).
    elf : pathlib.Path
        The image to write; its folder must exist.
    objects : sequence of pathlib.Path
        Objects in link order.
    options : sequence of str, optional
        Linker options before the objects (flag set, ``-T`` script, ``-Wl,...``).
    libs : sequence of str, optional
        Libraries after the objects.

    Returns
    -------
    pathlib.Path
        `elf`.

    Raises
    ------
    BuildError
        ``"<target>: linking <elf> failed: <first error line>"``.
    """
    elf = Path(elf)
    cwd = elf.parent.resolve()
    cmd = [cross_compiler(), *board.cpu_flags, *options,
           *[os.path.relpath(Path(o).resolve(), cwd) for o in objects], *libs, "-o", elf.name]
    run_tool(cmd, cwd, f"{board.name}: linking {elf.name}")
    return elf


def objcopy(board: BoardSpec, elf: Path, out: Path, output_format: str) -> Path:
    """Convert an image with ``arm-none-eabi-objcopy -O <output_format>``.

    Parameters
    ----------
    board : BoardSpec
        The target, for messages.
    elf : pathlib.Path
        The linked image.
    out : pathlib.Path
        The file to write, in the ELF's folder.
    output_format : str
        ``binary`` or ``ihex``.

    Returns
    -------
    pathlib.Path
        `out`.

    Raises
    ------
    BuildError
        If objcopy is missing or fails.
    """
    elf = Path(elf)
    tool = binutil(cross_compiler(), "objcopy")
    run_tool([tool, "-O", output_format, elf.name, Path(out).name], elf.parent, f"{board.name}: objcopy -O {output_format}")
    return Path(out)
