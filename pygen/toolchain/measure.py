"""Sizes and stack usage: ``arm-none-eabi-size`` of an image, GCC's ``.su`` files.

:func:`stack_usage` is the one reader of ``-fstack-usage`` output; the firmware
build and the PIL image both take a function's frame from it.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pygen.core.errors import BuildError
from pygen.toolchain.compiler import binutil, cross_compiler, run_tool

__all__ = ["ImageSize", "image_size", "stack_usage"]


@dataclass(frozen=True)
class ImageSize:
    """Berkeley sizes of a linked image, in bytes.

    Attributes
    ----------
    text, data, bss : int
        Code and constants, initialised data, zero-initialised data (and the stacks a
        linker script reserves there).
    """

    text: int
    data: int
    bss: int

    @property
    def flash(self) -> int:
        """int : ``text + data`` (``.data`` initial values live in flash)."""
        return self.text + self.data

    @property
    def ram(self) -> int:
        """int : ``data + bss``."""
        return self.data + self.bss


def image_size(elf: Path, target: str) -> ImageSize:
    """Run ``arm-none-eabi-size -B -d`` on a linked image.

    Parameters
    ----------
    elf : pathlib.Path
        The image.
    target : str
        Target name, for messages.

    Returns
    -------
    ImageSize

    Raises
    ------
    BuildError
        If ``size`` is missing, fails or prints something else than one Berkeley row.
    """
    elf = Path(elf)
    size = binutil(cross_compiler(), "size")
    stdout = run_tool([size, "-B", "-d", elf.name], elf.parent, f"{target}: size").stdout
    # Berkeley format: "text data bss dec hex filename", then one row.
    for line in stdout.splitlines()[1:]:
        fields = line.split()
        if len(fields) >= 3 and all(f.isdigit() for f in fields[:3]):
            return ImageSize(int(fields[0]), int(fields[1]), int(fields[2]))
    raise BuildError(f"{target}: cannot parse arm-none-eabi-size output: {' '.join(stdout.split())!r}")


def stack_usage(su_file: Path, function: str) -> int | None:
    """Stack frame of `function` from a GCC ``-fstack-usage`` file.

    Parameters
    ----------
    su_file : pathlib.Path
        The ``.su`` file next to the object.
    function : str
        Function name.

    Returns
    -------
    int or None
        The frame in bytes (the function's own, not its callees'); ``None`` if the
        file has no entry for `function`.

    Raises
    ------
    BuildError
        If the file cannot be read.
    """
    try:
        text = Path(su_file).read_text(encoding="utf-8")
    except OSError as exc:
        raise BuildError(f"cannot read stack usage file {su_file}: {exc.strerror}") from exc
    # Each line: "<file>:<line>:<col>:<function>\t<bytes>\t<qualifiers>"
    for line in text.splitlines():
        parts = line.split("\t")
        if len(parts) >= 2 and parts[0].rsplit(":", 1)[-1] == function:
            return int(parts[1])
    return None
