"""What the MAVLink board link costs in each firmware image: the shipped image against the same
image with ``board_link.c`` replaced by ``board_none.c`` (hooks that do nothing).

The difference is the board link as linked: its own code, mavgen's inline packers and parser,
the message CRC table, the libm ``sinf``/``cosf`` of the quaternion, ``memcpy``/``memset`` and
the buffers (the 1024-byte transmit ring among them); the UART driver's interrupt stays in
both images, its send and set-up only in the shipped one. ``python -m pygen.toolchain.link_size`` prints the table the README
quotes (default design, default ``[mavlink]``).
"""
from __future__ import annotations

import dataclasses
import sys
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import MavlinkSpec, config_from_dict
from pygen.design.pipeline import run_design
from pygen.toolchain.firmware import TARGETS, build_firmware, load_target

__all__ = ["LinkShare", "link_share", "link_table"]

_BOARD_LINK = "../common/board_link.c"
_BOARD_NONE = "../common/board_none.c"


@dataclass(frozen=True)
class LinkShare:
    """Flash and RAM (bytes, RAM with the stacks) of an image with and without the board link."""

    target: str
    flash: int
    ram: int
    flash_without_link: int
    ram_without_link: int

    @property
    def link_flash(self) -> int:
        """int : The board link's share of the flash."""
        return self.flash - self.flash_without_link

    @property
    def link_ram(self) -> int:
        """int : The board link's share of the RAM."""
        return self.ram - self.ram_without_link


def link_share(target: str, controller_dir: Path, name: str, out_dir: Path, dt: float,
               mavlink: MavlinkSpec = MavlinkSpec()) -> LinkShare:
    """Build ``target``'s shipped image and the one without a board link; their sizes.

    Parameters
    ----------
    target : str
        A firmware target.
    controller_dir, name, dt
        As for :func:`pygen.toolchain.firmware.build_firmware`.
    out_dir : pathlib.Path
        ``shipped/`` and ``no_link/`` are built below it.
    mavlink : MavlinkSpec, optional
        The board link's settings.

    Returns
    -------
    LinkShare
    """
    spec = load_target(target)
    shipped = build_firmware(spec, controller_dir, name, Path(out_dir) / "shipped", dt, mavlink=mavlink)
    bare = dataclasses.replace(spec, sources=tuple(_BOARD_NONE if s == _BOARD_LINK else s for s in spec.sources))
    without = build_firmware(bare, controller_dir, name, Path(out_dir) / "no_link", dt, mavlink=mavlink)
    return LinkShare(target, shipped.flash_bytes, shipped.ram_bytes, without.flash_bytes, without.ram_bytes)


def link_table(work: Path) -> list[LinkShare]:
    """:func:`link_share` of every target for the default design (what the README quotes)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        design = run_design(config_from_dict({}))
    code = generate(spec_from_design(design))
    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    for fname, text in code.files.items():
        (work / fname).write_text(text, encoding="utf-8")
    return [link_share(t, work, code.manifest.name, work / t, float(code.manifest.dt)) for t in TARGETS]


def main() -> int:
    """Print the README's table: flash and RAM per target, the MAVLink board link's share."""
    with tempfile.TemporaryDirectory(prefix="pygen-link-size-") as work:
        rows = link_table(Path(work))
    print("| target | flash | RAM (incl. stacks) | MAVLink board link: flash | RAM |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r.target} | {r.flash} B | {r.ram} B | {r.link_flash} B ({100 * r.link_flash / r.flash:.0f} %) "
              f"| {r.link_ram} B ({100 * r.link_ram / r.ram:.0f} %) |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
