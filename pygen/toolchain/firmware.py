"""Build firmware images for the generated controller with arm-none-eabi-gcc.

The firmware sources live in a ``firmware/`` tree (see :func:`firmware_root`):

``firmware/common/``
    ``main.c`` (the one main loop shared by every target), ``board.h`` (the
    weak board hooks a user overrides), ``port.h`` (what each target
    provides) and ``build.json`` (compiler and linker flags shared by every
    target).
``firmware/<target>/``
    Startup code, ``port.c`` (clock, tick timer, interrupt masking), a
    linker script and ``target.json`` describing the part: CPU flags, memory
    sizes, clock, file names.

No compiler flag is written in this module: every flag comes from
``build.json`` and ``target.json``.  The module adds only what depends on
the build itself: ``-D`` for the controller name and tick period, ``-I``
and ``-ffile-prefix-map`` options so that absolute paths never reach the
outputs.  The same inputs therefore give byte-identical ``.elf``, ``.bin``
and ``.hex`` files, whatever the output and controller directories are.

Example
-------
>>> from pathlib import Path
>>> from pygen.toolchain.firmware import build_firmware
>>> img = build_firmware("cortex-m4f", Path("out/c"), "hinf", Path("out/fw"),
...                      tick_hz=100.0)                      # doctest: +SKIP
>>> img.flash_bytes, img.ram_bytes, img.step_stack_bytes     # doctest: +SKIP
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from pygen.core.errors import BuildError, ConfigError
from pygen.core.resources import data_root

__all__ = [
    "TARGETS",
    "TargetSpec",
    "FirmwareImage",
    "firmware_root",
    "load_target",
    "cross_compiler",
    "compile_object",
    "build_firmware",
]

#: Names of the supported firmware targets (folders under ``firmware/``).
TARGETS: tuple[str, ...] = ("lpc2148", "cortex-m3", "cortex-m4f")

_GCC_NAME = "arm-none-eabi-gcc"
_GCC_ENV = "PYGEN_ARM_GCC"
_MISSING_GCC = (
    "arm-none-eabi-gcc not found on PATH; "
    "install gcc-arm-none-eabi and libnewlib-arm-none-eabi"
)
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


@dataclass(frozen=True)
class TargetSpec:
    """One firmware target, as described by its ``target.json``.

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


@dataclass(frozen=True)
class _CommonFlags:
    warnings: tuple[str, ...]
    cflags: tuple[str, ...]
    asflags: tuple[str, ...]
    ldflags: tuple[str, ...]
    libs: tuple[str, ...]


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


def _read_json(path: Path) -> dict:
    try:
        with path.open(encoding="utf-8") as fh:
            data = json.load(fh)
    except OSError as exc:
        raise BuildError(f"cannot read {path}: {exc.strerror or exc}") from exc
    except json.JSONDecodeError as exc:
        raise BuildError(f"{path}: invalid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise BuildError(f"{path}: expected a JSON object")
    return data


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


def load_target(name: str) -> TargetSpec:
    """Load a target description from ``firmware/<name>/target.json``.

    Parameters
    ----------
    name : str
        Target name, one of :data:`TARGETS`.

    Returns
    -------
    TargetSpec
        The parsed description.

    Raises
    ------
    ConfigError
        If `name` is not a known target.
    BuildError
        If ``target.json`` is missing or malformed.
    """
    if name not in TARGETS:
        raise ConfigError(f"unknown firmware target {name!r}; choose one of {', '.join(TARGETS)}")
    directory = firmware_root() / name
    path = directory / "target.json"
    data = _read_json(path)
    if data.get("name") != name:
        raise BuildError(f"{path}: name is {data.get('name')!r}, expected {name!r}")
    spec = TargetSpec(
        name=name,
        part=_str_field(data, "part", path),
        description=_str_field(data, "description", path),
        cpu_flags=_str_list(data, "cpu_flags", path),
        linker_script=_str_field(data, "linker_script", path),
        startup=_str_list(data, "startup", path),
        sources=_str_list(data, "sources", path),
        clock_hz=_int_field(data, "clock_hz", path),
        timer_clock_hz=_int_field(data, "timer_clock_hz", path),
        timer_max_counts=_int_field(data, "timer_max_counts", path),
        flash_origin=_int_field(data, "flash_origin", path),
        flash_bytes=_int_field(data, "flash_bytes", path),
        ram_origin=_int_field(data, "ram_origin", path),
        ram_bytes=_int_field(data, "ram_bytes", path),
        cpu_arch=_str_field(data, "cpu_arch", path),
        directory=directory,
    )
    for file in (spec.linker_script_path, *spec.source_paths):
        if not file.is_file():
            raise BuildError(f"{path}: listed file {file.name} does not exist in {directory}")
    return spec


def _load_common() -> _CommonFlags:
    path = firmware_root() / "common" / "build.json"
    data = _read_json(path)
    return _CommonFlags(
        warnings=_str_list(data, "c_std_and_warnings", path),
        cflags=_str_list(data, "cflags", path),
        asflags=_str_list(data, "asflags", path),
        ldflags=_str_list(data, "ldflags", path),
        libs=_str_list(data, "libs", path),
    )


def _spec(target: str | TargetSpec) -> TargetSpec:
    return target if isinstance(target, TargetSpec) else load_target(target)


def _is_executable(path: Path) -> bool:
    return path.is_file() and os.access(path, os.X_OK)


def cross_compiler() -> str:
    """Find the ARM cross compiler.

    The environment variable ``PYGEN_ARM_GCC`` overrides the search; it may
    be a path or a command name looked up on ``PATH``.

    Returns
    -------
    str
        Path of ``arm-none-eabi-gcc``.

    Raises
    ------
    BuildError
        If the compiler cannot be found (one-line message).
    """
    override = os.environ.get(_GCC_ENV, "").strip()
    if override:
        if os.sep in override or (os.altsep and os.altsep in override):
            if _is_executable(Path(override)):
                return override
        else:
            found = shutil.which(override)
            if found:
                return found
        raise BuildError(
            f"{_GCC_ENV}={override} is not an executable; "
            f"point it at {_GCC_NAME} or unset it to search PATH"
        )
    found = shutil.which(_GCC_NAME)
    if not found:
        raise BuildError(_MISSING_GCC)
    return found


def _binutil(gcc: str, tool: str) -> str:
    """Path of a binutils program (``objcopy``, ``size``) matching `gcc`."""
    if gcc.endswith("gcc"):
        sibling = gcc[: -len("gcc")] + tool
        if _is_executable(Path(sibling)):
            return sibling
    try:
        out = subprocess.run(
            [gcc, f"-print-prog-name={tool}"], capture_output=True, text=True, check=False
        ).stdout.strip()
    except OSError:
        out = ""
    if out and os.path.isabs(out) and _is_executable(Path(out)):
        return out
    found = shutil.which(f"arm-none-eabi-{tool}")
    if found:
        return found
    raise BuildError(f"arm-none-eabi-{tool} not found next to {gcc} or on PATH; install binutils-arm-none-eabi")


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _first_error(stderr: str) -> str:
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    useful = [ln for ln in lines if not ln.startswith("collect2:")]
    for ln in useful:
        if re.search(r"\berror\b", ln, re.IGNORECASE):
            return ln
    if useful:
        return useful[0]
    return lines[0] if lines else "no diagnostic output"


def _run(cmd: Sequence[str], cwd: Path, target: str, what: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, LC_ALL="C")
    try:
        proc = subprocess.run(
            list(cmd), cwd=cwd, capture_output=True, text=True, env=env, check=False
        )
    except OSError as exc:
        raise BuildError(
            _one_line(f"{target}: {what} failed: cannot run {cmd[0]}: {exc.strerror or exc}")
        ) from exc
    if proc.returncode != 0:
        detail = _first_error(proc.stderr or proc.stdout)
        if not (proc.stderr or proc.stdout).strip():
            detail = f"{Path(cmd[0]).name} exited with status {proc.returncode}"
        raise BuildError(_one_line(f"{target}: {what} failed: {detail}"))
    return proc


def _prefix_map_flags(prefix_map: Mapping[Path, str], assembler: bool) -> list[str]:
    # GCC and GNU as both use the last matching option, so the longest
    # (most specific) prefixes go last; ties are broken by the text for a
    # stable order.  GCC does not forward -ffile-prefix-map to the
    # assembler, so .S files also get the assembler's own option.
    items = sorted(
        ((str(Path(p).resolve()), label) for p, label in prefix_map.items()),
        key=lambda item: (len(item[0]), item[0]),
    )
    flags = [f"-ffile-prefix-map={path}={label}" for path, label in items]
    if assembler:
        flags += [f"-Wa,--debug-prefix-map={path}={label}" for path, label in items]
    return flags


def _define_flags(defines: Mapping[str, str | int | None] | None) -> list[str]:
    flags = []
    for key, value in (defines or {}).items():
        if not _IDENTIFIER.match(key):
            raise ConfigError(f"invalid preprocessor macro name {key!r}")
        flags.append(f"-D{key}" if value is None else f"-D{key}={value}")
    return flags


def compile_object(
    target: str | TargetSpec,
    source: Path,
    out_dir: Path,
    include_dirs: Iterable[Path] = (),
    defines: Mapping[str, str | int | None] | None = None,
    *,
    prefix_map: Mapping[Path, str] | None = None,
) -> Path:
    """Compile one C or assembly (``.S``) file for a target.

    C files get the target's CPU flags, the strict warning set with
    ``-Werror`` and the common code-generation flags from ``build.json``
    (including ``-fstack-usage``, so ``<stem>.su`` appears next to the
    object).  ``.S`` files get the CPU flags and the assembler flags.

    Parameters
    ----------
    target : str or TargetSpec
        Target name or loaded description.
    source : pathlib.Path
        The ``.c`` or ``.S`` file.
    out_dir : pathlib.Path
        Directory for ``<stem>.o`` (created if needed).  The compiler runs
        with this as its working directory.
    include_dirs : iterable of pathlib.Path, optional
        ``-I`` directories, searched in order.
    defines : mapping of str to str, int or None, optional
        ``-D`` macros; ``None`` defines the macro without a value.
    prefix_map : mapping of pathlib.Path to str, optional
        Directory to label replacements for ``-ffile-prefix-map``, so that
        debug information and ``__FILE__`` hold no absolute paths.  By
        default the firmware tree maps to ``firmware``, `out_dir` to
        ``build``, the source's folder to ``src`` and each include folder
        outside the firmware tree to ``include<i>``.

    Returns
    -------
    pathlib.Path
        The object file.

    Raises
    ------
    BuildError
        If the compiler is missing or reports an error; the message is one
        line naming the target and the first error line of GCC's output.
    """
    spec = _spec(target)
    source = Path(source).resolve()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    out_dir = out_dir.resolve()
    includes = [Path(d).resolve() for d in include_dirs]
    suffix = source.suffix
    if suffix not in (".c", ".S"):
        raise BuildError(f"{spec.name}: cannot compile {source.name}: expected a .c or .S file")
    if not source.is_file():
        raise BuildError(f"{spec.name}: compiling {source.name} failed: {source} does not exist")

    gcc = cross_compiler()
    common = _load_common()
    if prefix_map is None:
        root = firmware_root().resolve()
        prefix_map = {root: "firmware", out_dir: "build"}
        if not source.parent.is_relative_to(root):
            prefix_map[source.parent] = "src"
        for i, inc in enumerate(includes):
            if not inc.is_relative_to(root) and inc not in prefix_map:
                prefix_map[inc] = f"include{i}"

    obj = out_dir / f"{source.stem}.o"
    cmd = [gcc, *spec.cpu_flags]
    if suffix == ".c":
        cmd += [*common.warnings, *common.cflags]
    else:
        cmd += list(common.asflags)
    cmd += _prefix_map_flags(prefix_map, assembler=suffix == ".S")
    cmd += [f"-I{inc}" for inc in includes]
    cmd += _define_flags(defines)
    cmd += ["-c", str(source), "-o", str(obj)]
    _run(cmd, out_dir, spec.name, f"compiling {source.name}")
    _relabel_stack_usage(obj.with_suffix(".su"), prefix_map)
    return obj


def _relabel_stack_usage(su: Path, prefix_map: Mapping[Path, str]) -> None:
    """GCC writes absolute source paths into ``.su`` files and ignores
    -ffile-prefix-map there; apply the same mapping so builds are identical."""
    if not su.is_file():
        return
    text = su.read_text()
    for path, label in sorted(
        ((str(Path(p).resolve()), lbl) for p, lbl in prefix_map.items()), key=lambda i: -len(i[0])
    ):
        text = text.replace(path + "/", label + "/")
    su.write_text(text)


def _parse_size(stdout: str, target: str) -> tuple[int, int, int]:
    # Berkeley format: "text data bss dec hex filename", then one row.
    for line in stdout.splitlines()[1:]:
        fields = line.split()
        if len(fields) >= 3 and all(f.isdigit() for f in fields[:3]):
            return int(fields[0]), int(fields[1]), int(fields[2])
    raise BuildError(f"{target}: cannot parse arm-none-eabi-size output: {_one_line(stdout)!r}")


def _step_stack(su_file: Path, function: str, target: str) -> int:
    try:
        text = su_file.read_text(encoding="utf-8")
    except OSError as exc:
        raise BuildError(f"{target}: cannot read stack usage file {su_file}: {exc.strerror}") from exc
    # Each line: "<file>:<line>:<col>:<function>\t<bytes>\t<qualifiers>"
    for line in text.splitlines():
        parts = line.split("\t")
        if len(parts) >= 2 and parts[0].rsplit(":", 1)[-1] == function:
            return int(parts[1])
    raise BuildError(f"{target}: {function} not found in {su_file.name}; the controller must define it")


def _header_dt(header: Path, upper: str) -> float | None:
    """Value of ``#define <UPPER>_DT`` in the controller header.

    Only a plain literal is understood (``0.01f``, ``(0.01f)``,
    ``((float)1e-2)``); anything else, e.g. an expression, gives ``None``.
    """
    try:
        text = header.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
    m = re.search(
        rf"^[ \t]*#[ \t]*define[ \t]+{re.escape(upper)}_DT[ \t]+(.*?)[ \t]*"
        r"(?:/\*.*?\*/[ \t]*|//.*)?$",
        text,
        re.MULTILINE,
    )
    if not m:
        return None
    body = re.sub(r"\(\s*float\s*\)", "", m.group(1)).replace(" ", "")
    while body.startswith("(") and body.endswith(")"):
        body = body[1:-1]
    body = body[:-1] if body[-1:] in ("f", "F") else body
    try:
        value = float(body)
    except ValueError:
        return None
    return value if math.isfinite(value) and value > 0.0 else None


def _timer_counts(spec: TargetSpec, tick_hz: float | None, dt: float | None, name: str) -> int:
    if tick_hz is None:
        if dt is None:
            raise ConfigError(
                f"tick_hz not given and no literal {name.upper()}_DT found in {name}.h"
            )
        tick_hz = 1.0 / dt
    try:
        tick_hz = float(tick_hz)
    except (TypeError, ValueError):
        raise ConfigError(f"tick_hz must be a number, got {tick_hz!r}") from None
    if not (math.isfinite(tick_hz) and tick_hz > 0.0):
        raise ConfigError(f"tick_hz must be a positive finite number, got {tick_hz!r}")
    if dt is not None and abs(tick_hz * dt - 1.0) > 1e-6:
        raise ConfigError(
            f"tick_hz={tick_hz:g} does not match the controller's sample time "
            f"{name.upper()}_DT={dt:g} s (1/DT = {1.0 / dt:g} Hz)"
        )
    counts = round(spec.timer_clock_hz / tick_hz)
    if counts < 2 or counts > spec.timer_max_counts:
        lo = spec.timer_clock_hz / spec.timer_max_counts
        hi = spec.timer_clock_hz / 2
        raise ConfigError(
            f"{spec.name}: tick rate {tick_hz:g} Hz is outside what the tick timer "
            f"can produce from {spec.timer_clock_hz} Hz ({lo:g} .. {hi:g} Hz)"
        )
    actual = spec.timer_clock_hz / counts
    if abs(actual - tick_hz) > 1e-4 * tick_hz:
        raise ConfigError(
            f"{spec.name}: tick rate {tick_hz:g} Hz is not reachable from "
            f"{spec.timer_clock_hz} Hz within 0.01% (nearest {actual:g} Hz)"
        )
    return counts


def build_firmware(
    target: str | TargetSpec,
    controller_dir: Path,
    name: str,
    out_dir: Path,
    tick_hz: float | None,
    *,
    extra_sources: Sequence[Path] = (),
    extra_include_dirs: Sequence[Path] = (),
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
    target : str or TargetSpec
        Target name (one of :data:`TARGETS`) or loaded description.
    controller_dir : pathlib.Path
        Folder holding the generated ``NAME.h`` and ``NAME.c``.
    name : str
        Controller name, a C identifier (``hinf`` by default in pygen).
    out_dir : pathlib.Path
        Output folder, created if needed.
    tick_hz : float or None
        Controller rate in Hz.  It must equal ``1 / NAME_DT`` when the
        header defines ``NAME_DT`` as a literal; ``None`` takes the rate
        from ``NAME_DT``.
    extra_sources : sequence of pathlib.Path, optional
        More ``.c`` or ``.S`` files to compile and link.
    extra_include_dirs : sequence of pathlib.Path, optional
        More ``-I`` folders for every firmware source.

    Returns
    -------
    FirmwareImage
        Paths and sizes of the image.

    Raises
    ------
    ConfigError
        If the target, name or tick rate is invalid.
    BuildError
        If the compiler is missing, the controller files are missing, or a
        compile or link step fails (one-line message naming the target).
    """
    spec = _spec(target)
    if not isinstance(name, str) or not _IDENTIFIER.match(name):
        raise ConfigError(f"controller name {name!r} is not a C identifier")
    controller_dir = Path(controller_dir).resolve()
    header = controller_dir / f"{name}.h"
    source = controller_dir / f"{name}.c"
    for file in (header, source):
        if not file.is_file():
            raise BuildError(f"{spec.name}: controller file {file} does not exist")
    upper = name.upper()
    counts = _timer_counts(spec, tick_hz, _header_dt(header, upper), name)

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    out_dir = out_dir.resolve()
    root = firmware_root().resolve()
    common_dir = root / "common"
    extra_incs = [Path(d).resolve() for d in extra_include_dirs]
    extras = [Path(s).resolve() for s in extra_sources]

    prefix_map: dict[Path, str] = {root: "firmware", out_dir: "build", controller_dir: "controller"}
    for i, inc in enumerate(extra_incs):
        prefix_map.setdefault(inc, f"include{i}")
    for i, src in enumerate(extras):
        prefix_map.setdefault(src.parent, f"extra{i}")

    defines: dict[str, str | int | None] = {
        "PYGEN_NAME": name,
        "PYGEN_NAME_UPPER": upper,
        "PYGEN_HEADER": f'"{name}.h"',
        "PYGEN_TIMER_CLOCK_HZ": f"{spec.timer_clock_hz}u",
        "PYGEN_TIMER_COUNTS": f"{counts}u",
    }
    fw_includes = [controller_dir, common_dir, spec.directory.resolve(), *extra_incs]
    obj_root = out_dir / "obj"

    objects = [
        compile_object(spec, source, obj_root / "controller", [controller_dir, *extra_incs],
                       None, prefix_map=prefix_map)
    ]
    objects.append(
        compile_object(spec, common_dir / "main.c", obj_root / "common", fw_includes, defines,
                       prefix_map=prefix_map)
    )
    for src in spec.source_paths:
        objects.append(
            compile_object(spec, src, obj_root / "target", fw_includes, defines,
                           prefix_map=prefix_map)
        )
    for src in extras:
        objects.append(
            compile_object(spec, src, obj_root / "extra", fw_includes, defines,
                           prefix_map=prefix_map)
        )
    stems = [o.stem for o in objects[2:]]
    if len(set(stems)) != len(stems):
        raise BuildError(f"{spec.name}: two target or extra sources share the file name stem")

    gcc = cross_compiler()
    common = _load_common()
    stem = f"{name}_{spec.name}"
    elf = out_dir / f"{stem}.elf"
    bin_path = out_dir / f"{stem}.bin"
    hex_path = out_dir / f"{stem}.hex"
    map_path = out_dir / f"{stem}.map"
    link = [
        gcc,
        *spec.cpu_flags,
        *common.ldflags,
        "-T", str(spec.linker_script_path),
        f"-L{spec.directory}",
        f"-Wl,-Map={map_path.name}",
        *[os.path.relpath(o, out_dir) for o in objects],
        *common.libs,
        "-o", elf.name,
    ]
    _run(link, out_dir, spec.name, f"linking {elf.name}")

    objcopy = _binutil(gcc, "objcopy")
    _run([objcopy, "-O", "binary", elf.name, bin_path.name], out_dir, spec.name, "objcopy -O binary")
    _run([objcopy, "-O", "ihex", elf.name, hex_path.name], out_dir, spec.name, "objcopy -O ihex")

    size = _run([_binutil(gcc, "size"), "-B", "-d", elf.name], out_dir, spec.name, "size")
    text, data, bss = _parse_size(size.stdout, spec.name)
    step_stack = _step_stack(objects[0].with_suffix(".su"), f"{name}_step", spec.name)

    return FirmwareImage(
        target=spec.name,
        elf=elf,
        bin=bin_path,
        hex=hex_path,
        flash_bytes=text + data,
        ram_bytes=data + bss,
        step_stack_bytes=step_stack,
        objects=tuple(objects),
    )
