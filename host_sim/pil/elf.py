"""Reading ELF32 little-endian files: sections, loadable segments, symbols, ARM mapping symbols.

What the PIL, the QEMU cross-check and the FIL runner need, without a pyelftools
dependency; :func:`object_sizes` sums a relocatable object's allocated sections.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

from host_sim.pil.error import PilError

__all__ = ["SHF_WRITE", "SHF_ALLOC", "SHF_EXEC", "SHT_NOBITS", "ElfSection", "ElfFile", "read_elf",
           "ObjectSizes", "object_sizes"]

#: Section flags and types of the ELF specification.
SHF_WRITE, SHF_ALLOC, SHF_EXEC = 0x1, 0x2, 0x4
SHT_NOBITS, _SHT_SYMTAB = 8, 2


@dataclass(frozen=True)
class ElfSection:
    """One section header of an ELF file, with its bytes.

    Attributes
    ----------
    name : str
        Section name.
    type, flags : int
        ``sh_type`` and ``sh_flags``.
    addr, size : int
        Address and size in bytes.
    data : bytes
        The section's bytes (empty for ``SHT_NOBITS``).
    """

    name: str
    type: int
    flags: int
    addr: int
    size: int
    data: bytes


@dataclass(frozen=True)
class ElfFile:
    """What the PIL needs from an ELF32 little-endian file.

    Attributes
    ----------
    sections : tuple of ElfSection
        Every section, in header order.
    segments : tuple of (int, bytes, int)
        ``(vaddr, file bytes, memsz)`` of every non-empty ``PT_LOAD`` segment.
    symbols : dict of str to (int, int)
        Name to ``(value, size)`` of every named symbol defined in a section.
    mapping : tuple of (int, str)
        ARM mapping symbols in executable sections, ``(address, "a" | "t" | "d")``, sorted.
    """

    sections: tuple[ElfSection, ...]
    segments: tuple[tuple[int, bytes, int], ...]
    symbols: dict[str, tuple[int, int]]
    mapping: tuple[tuple[int, str], ...]


def read_elf(path: Path) -> ElfFile:
    """Sections, PT_LOAD segments, symbols and ARM mapping symbols of an ELF32 file.

    Parameters
    ----------
    path : pathlib.Path
        An ELF32 little-endian file (object or linked image).

    Returns
    -------
    ElfFile

    Raises
    ------
    PilError
        If the file is not a little-endian ELF32 file.
    """
    blob = Path(path).read_bytes()
    if blob[:4] != b"\x7fELF" or blob[4] != 1 or blob[5] != 1:
        raise PilError(f"{path}: not a little-endian ELF32 file")
    phoff, shoff = struct.unpack_from("<II", blob, 28)
    phentsize, phnum, shentsize, shnum, shstrndx = struct.unpack_from("<HHHHH", blob, 42)
    raw = [struct.unpack_from("<10I", blob, shoff + i * shentsize) for i in range(shnum)]
    names = raw[shstrndx] if shnum else None

    def cstr(table_off: int, off: int) -> str:
        end = blob.index(b"\0", table_off + off)
        return blob[table_off + off:end].decode()

    sections = []
    for sh in raw:
        name = cstr(names[4], sh[0]) if names else ""
        data = b"" if sh[1] == SHT_NOBITS else blob[sh[4]:sh[4] + sh[5]]
        sections.append(ElfSection(name, sh[1], sh[2], sh[3], sh[5], data))
    segments = []
    for i in range(phnum):
        p_type, p_off, p_vaddr, _, p_filesz, p_memsz, _, _ = struct.unpack_from("<8I", blob, phoff + i * phentsize)
        if p_type == 1 and p_memsz:
            segments.append((p_vaddr, blob[p_off:p_off + p_filesz], p_memsz))
    symbols: dict[str, tuple[int, int]] = {}
    mapping = []
    for sh in raw:
        if sh[1] != _SHT_SYMTAB:
            continue
        strtab = raw[sh[6]][4]
        for j in range(sh[5] // 16):
            st_name, value, size, _info, _other, shndx = struct.unpack_from("<IIIBBH", blob, sh[4] + j * 16)
            name = cstr(strtab, st_name) if st_name else ""
            if name[:2] in ("$a", "$t", "$d") and (len(name) == 2 or name[2] == "."):
                if shndx and shndx < len(sections) and sections[shndx].flags & SHF_EXEC:
                    mapping.append((value, name[1]))
            elif name and shndx:
                symbols.setdefault(name, (value, size))
    return ElfFile(tuple(sections), tuple(segments), symbols, tuple(sorted(set(mapping))))


@dataclass(frozen=True)
class ObjectSizes:
    """Section sizes of one relocatable object, in bytes.

    Attributes
    ----------
    text, rodata, data, bss : int
        Executable, read-only, writable and zero-initialised allocated sections.
    step_text : int
        The step function's own section (``.text.NAME_step``).
    """

    text: int
    rodata: int
    data: int
    bss: int
    step_text: int

    @property
    def flash(self) -> int:
        """int : Code plus constants, ``text + rodata`` (``.data`` initialisers excluded; 0 here)."""
        return self.text + self.rodata


def object_sizes(obj: Path, name: str = "hinf") -> ObjectSizes:
    """Allocated section sizes of an ``arm-none-eabi-gcc -c`` output.

    Parameters
    ----------
    obj : pathlib.Path
        The object file.
    name : str, optional
        Controller name (for the step function's section).

    Returns
    -------
    ObjectSizes
    """
    text = rodata = data = bss = step = 0
    for s in read_elf(obj).sections:
        if not s.flags & SHF_ALLOC:
            continue
        if s.flags & SHF_EXEC:
            text += s.size
        elif s.type == SHT_NOBITS:
            bss += s.size
        elif s.flags & SHF_WRITE:
            data += s.size
        else:
            rodata += s.size
        if s.name == f".text.{name}_step":
            step = s.size
    return ObjectSizes(text, rodata, data, bss, step)
