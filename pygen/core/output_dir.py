"""Output directories that only ever replace what pygen wrote.

Every directory pygen writes (``pygen build --out``, ``pygen report --out``)
carries a marker file, :data:`MARKER`, listing each file pygen wrote with its
SHA-256. That list is what lets pygen tell its own files from a user's:

- ``--out`` does not exist: everything is written into a fresh directory beside
  it, which is renamed into place only when the whole job succeeded.
- ``--out`` is a pygen output directory: the new files are staged the same way,
  then moved in one by one (each ``os.replace`` is atomic); files of the
  previous run that the new run does not write are removed. Any other file
  (one the user put there) is left alone, byte for byte. A listed file whose
  content changed since pygen wrote it is the user's now: the run is refused.
- ``--out`` exists but is not a pygen output directory (an empty one aside):
  refused, unless ``force`` is given; then pygen's files are written into it
  and every other file is kept. A user's file with a name pygen writes is
  replaced only under ``force``.

While files are moved in, the marker lists the old and the new files, so a
run killed half-way leaves a directory the next run still recognises. SIGINT,
SIGTERM and SIGHUP are held during those few renames.

A single file (``pygen sim --plot F.png``) goes into a directory that is usually the
user's: the same kind of list, :data:`PLOTS` beside it, names the files pygen drew there
with their SHA-256. An existing file is replaced only when that list names it with its
current content, or under ``force``.
"""
from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path

from pygen import __version__

from pygen.core import interrupts
from pygen.core.errors import BuildError, shown

__all__ = ["MARKER", "PLOTS", "OutputDir", "prepare_output_dir", "write_output_dir", "prepare_output_png",
           "write_output_png", "write_text_atomically"]

MARKER = ".pygen-output.json"
#: The list of the single files pygen drew into a directory (``sim --plot``).
PLOTS = ".pygen-plots.json"
_FORMAT = 1
_MAX_MARKER_BYTES = 4 * 1024 * 1024


@dataclass(frozen=True)
class OutputDir:
    """A checked ``--out``: where it is and whose files are in it.

    Attributes
    ----------
    path : Path
        Absolute path of the output directory (symbolic links resolved).
    command : str
        The pygen command that writes it (``"build"``, ``"report"``).
    force : bool
        Whether the user allowed writing into a directory that is not pygen's.
    """

    path: Path
    command: str
    force: bool


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 16), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _read_marker(directory: Path, name: str = MARKER) -> dict | None:
    """The file list's content, ``None`` when there is none; BuildError when it is not ours."""
    marker = directory / name
    if not marker.exists() and not marker.is_symlink():
        return None
    try:
        if marker.is_symlink() or not marker.is_file() or marker.stat().st_size > _MAX_MARKER_BYTES:
            raise ValueError
        data = json.loads(marker.read_text(encoding="utf-8"))
        if not (isinstance(data, dict) and data.get("format") == _FORMAT and isinstance(data.get("files"), dict)):
            raise ValueError
        for key in ("files", "pending"):
            entries = data.get(key, {})
            if not isinstance(entries, dict):
                raise ValueError
            for rel, digest in entries.items():
                if not (isinstance(rel, str) and isinstance(digest, str) and _safe_relative(rel)):
                    raise ValueError
    except (OSError, ValueError, UnicodeDecodeError, RecursionError):
        raise BuildError(f"{marker} is not a pygen file list; remove it or write elsewhere") from None
    return data


def _safe_relative(rel: str) -> bool:
    """A path pygen could have written: relative, downward, of names a filesystem takes."""
    parts = Path(rel).parts
    return (bool(parts) and not Path(rel).is_absolute() and ".." not in parts and parts[0] != MARKER
            and len(rel.encode("utf-8", "surrogateescape")) <= 1024 and "\x00" not in rel
            and all(len(part.encode("utf-8", "surrogateescape")) <= 255 for part in parts))


def _through_a_link(directory: Path, rel: str) -> bool:
    """Whether reaching ``rel`` from ``directory`` passes a symbolic link or a non-directory:
    then it is not inside the output directory, and pygen neither hashes nor removes it."""
    here = directory
    for part in Path(rel).parts[:-1]:
        here = here / part
        if here.is_symlink() or (here.exists() and not here.is_dir()):
            return True
    return False


def _owned_files(marker: dict) -> dict[str, set[str]]:
    """pygen's files by the marker: relative path -> the contents (hashes) pygen wrote there."""
    owned: dict[str, set[str]] = {}
    for key in ("files", "pending"):
        for rel, digest in marker.get(key, {}).items():
            owned.setdefault(rel, set()).add(digest)
    return owned


def _unchanged_and_edited(directory: Path, owned: dict[str, set[str]]) -> tuple[dict[str, str], list[str]]:
    """pygen's listed files still as pygen wrote them (path -> hash, each file hashed once),
    and the listed ones that are not any more (the user's now)."""
    unchanged: dict[str, str] = {}
    edited = []
    for rel, digests in sorted(owned.items()):
        path = directory / rel
        if _through_a_link(directory, rel):
            if path.exists() or path.is_symlink():
                edited.append(rel)  # something lies there, but not in the directory pygen wrote
        elif path.is_symlink() or (path.exists() and not path.is_file()):
            edited.append(rel)
        elif path.is_file():
            digest = _sha256(path)
            if digest in digests:
                unchanged[rel] = digest
            else:
                edited.append(rel)
    return unchanged, edited


def prepare_output_dir(out: str | os.PathLike, command: str, *, force: bool = False) -> OutputDir:
    """Check ``--out`` before any work: fail early rather than after a long run.

    Parameters
    ----------
    out : str or path-like
        The directory the user asked for.
    command : str
        The writing command, recorded in the marker.
    force : bool
        Allow writing into an existing directory that is not a pygen output
        directory (other files are kept).

    Returns
    -------
    OutputDir

    Raises
    ------
    BuildError
        The path is empty, is a file or a broken link, cannot be written, is
        somebody else's directory (without ``force``), or holds files pygen
        wrote that were edited since.
    """
    try:
        return _prepare_output_dir(out, command, force)
    except OSError as exc:  # e.g. a name too long for the filesystem
        raise BuildError(f"output path {shown(os.fspath(out), 80)}: {exc.strerror or exc}") from None


def _resolved(path: str | os.PathLike, flag: str) -> Path:
    """The absolute path the user named by ``flag``, links resolved; BuildError for none."""
    text = os.fspath(path)
    if not text.strip():
        raise BuildError(f"{flag}: empty path; name the {'directory' if flag == 'output directory' else 'file'}")
    if "\x00" in text:
        raise BuildError(f"{flag}: the path contains a NUL byte")
    given = Path(text)
    if given.is_symlink() and not given.exists():
        raise BuildError(f"{flag}: {given} is a broken symbolic link")
    try:
        return given.resolve()
    except (OSError, RuntimeError) as exc:  # a symbolic link loop is a RuntimeError before Python 3.13
        raise BuildError(f"{flag}: cannot resolve {given}: {exc}") from None


def _prepare_output_dir(out: str | os.PathLike, command: str, force: bool) -> OutputDir:
    path = _resolved(out, "output directory")
    if path.exists() and not path.is_dir():
        raise BuildError(f"output path {path} exists and is not a directory")
    if path == Path(path.anchor):
        raise BuildError(f"output path {path} is a filesystem root; choose a directory of its own")
    _check_writable(path)
    target = OutputDir(path=path, command=command, force=force)
    if path.is_dir():
        with _parent_locked(path.parent):  # not while another run is moving its files in
            _check_existing(target)
    return target


def _check_writable(path: Path) -> None:
    """Probe the nearest existing ancestor (creating nothing that would stay if pygen stops here)."""
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    try:
        if not parent.is_dir():
            raise NotADirectoryError(20, "Not a directory")
        os.rmdir(tempfile.mkdtemp(prefix=".pygen-probe-", dir=parent))
        if path.is_dir() and not os.access(path, os.W_OK | os.X_OK):
            raise PermissionError(13, "Permission denied")
    except OSError as exc:
        raise BuildError(f"cannot write output directory {path}: {exc.strerror or exc}") from None


def _check_existing(target: OutputDir) -> dict[str, str]:
    """pygen's unchanged files in an existing ``--out`` (path -> hash); BuildError when writing
    there would hurt a user file."""
    path = target.path
    marker = _read_marker(path)
    if marker is None:
        try:
            empty = next(path.iterdir(), None) is None
        except OSError as exc:
            raise BuildError(f"cannot read output directory {path}: {exc.strerror}") from None
        if not empty and not target.force:
            raise BuildError(
                f"{path} exists and is not a pygen output directory (no {MARKER}); "
                "choose another --out, or pass --force to add pygen's files to it (other files are kept)")
        return {}
    if marker.get("command") != target.command and not target.force:
        raise BuildError(f"{path} holds the output of 'pygen {marker.get('command')}', not of 'pygen "
                         f"{target.command}'; choose another --out, or pass --force")
    unchanged, edited = _unchanged_and_edited(path, _owned_files(marker))
    if edited and not target.force:
        more = f" and {len(edited) - 1} more" if len(edited) > 1 else ""
        raise BuildError(f"{path / edited[0]}{more} changed since pygen wrote it; move it away, "
                         "or pass --force to replace it")
    return unchanged


@contextmanager
def _parent_locked(parent: Path) -> Iterator[None]:
    """Two pygen runs into one directory commit one after the other (flock on the parent)."""
    fd = os.open(parent, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def _staged_files(tmp: Path) -> dict[str, str]:
    files = {}
    for root, dirs, names in os.walk(tmp):
        dirs.sort()
        for name in sorted(names):
            full = Path(root, name)
            rel = full.relative_to(tmp).as_posix()
            if rel == MARKER:
                raise BuildError(f"internal: a job wrote {MARKER} itself")
            files[rel] = _sha256(full)
    return files


def _write_marker(directory: Path, command: str, files: dict[str, str], pending: dict[str, str] | None = None,
                  name: str = MARKER) -> None:
    data: dict = {"format": _FORMAT, "tool": "pygen", "version": __version__, "command": command,
                  "files": dict(sorted(files.items()))}
    if pending:
        data["pending"] = dict(sorted(pending.items()))
    write_text_atomically(directory / name, json.dumps(data, indent=1) + "\n", prefix=f"{name}.")


def write_text_atomically(path: Path, text: str, prefix: str | None = None) -> None:
    """``text`` into ``path`` by a temporary file beside it and a rename (usual mode; none left on failure)."""
    fd, tmp_name = tempfile.mkstemp(prefix=prefix or f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp_name, 0o666 & ~_umask())
        os.replace(tmp_name, path)
    except BaseException:
        with suppress(OSError):
            os.unlink(tmp_name)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _conflicts(target: OutputDir, new: dict[str, str], unchanged: dict[str, str]) -> None:
    """Refuse (before anything moves) a new file whose place holds something that is not pygen's
    (``unchanged``: pygen's files still as it wrote them; an edited one got here only under force)."""
    path = target.path
    for rel in sorted(new):
        parts = Path(rel).parts
        for depth in range(1, len(parts)):
            prefix = Path(*parts[:depth])
            here = path / prefix
            if here.is_symlink() or (here.exists() and not here.is_dir()):
                if prefix.as_posix() not in unchanged:
                    raise BuildError(f"{here} is in the way of pygen's {rel} and is not pygen's; move it away")
        dest = path / rel
        if dest.is_dir() and not dest.is_symlink():
            raise BuildError(f"{dest} is a directory where pygen writes a file; move it away")
        if (dest.exists() or dest.is_symlink()) and rel not in unchanged and not target.force:
            raise BuildError(f"{dest} is not pygen's but pygen writes a file of that name; "
                             "move it away, or pass --force to replace it")


def _move_in(target: OutputDir, tmp: Path, new: dict[str, str], unchanged: dict[str, str]) -> None:
    path = target.path
    # only pygen's previous files still as it wrote them go; an edited one (kept under --force) is the user's
    old_files = set(unchanged)
    _write_marker(path, target.command, unchanged, pending=new)
    for rel in sorted(new):
        dest = path / rel
        for parent in reversed(Path(rel).parents[:-1]):
            here = path / parent
            if here.is_symlink() or here.is_file():  # an old pygen file where a directory goes now
                here.unlink()  # the link itself, never what it points to (_conflicts allowed only ours)
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(tmp / rel, dest)
    removed_dirs: set[Path] = set()
    for rel in sorted(old_files - set(new)):
        with suppress(OSError):
            (path / rel).unlink()
            removed_dirs.update(p for p in Path(rel).parents if p != Path("."))
    for rel_dir in sorted(removed_dirs, key=lambda p: len(p.parts), reverse=True):
        with suppress(OSError):
            (path / rel_dir).rmdir()  # only when empty: a user's file keeps its directory
    _write_marker(path, target.command, new)


def write_output_dir(target: OutputDir, fill: Callable[[Path], None]) -> None:
    """Let ``fill(tmp)`` write a fresh tree, then put it in place of pygen's previous files.

    Parameters
    ----------
    target : OutputDir
        From :func:`prepare_output_dir`.
    fill : callable
        Writes the job's files into the directory it is given. If it raises
        (or the run is interrupted), nothing in ``target.path`` changes and the
        staging directory is removed.
    """
    path = target.path
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.tmp-", dir=path.parent))
    except OSError as exc:
        raise BuildError(f"cannot write output directory {path}: {exc.strerror}") from None
    try:
        tmp.chmod(0o777 & ~_umask())  # mkdtemp makes it 0700; the output gets the user's usual mode
        fill(tmp)
        new = _staged_files(tmp)
        interrupts.check()  # a stop signal some library swallowed must not let the run commit
        with interrupts.held(), _parent_locked(path.parent):
            if not path.exists():
                _write_marker(tmp, target.command, new)
                try:
                    os.rename(tmp, path)
                    return
                except OSError:
                    (tmp / MARKER).unlink()  # somebody created it meanwhile: treat it as existing
            if not path.is_dir():
                raise BuildError(f"output path {path} exists and is not a directory")
            unchanged = _check_existing(target)  # again: the directory may have changed during the run
            _conflicts(target, new, unchanged)
            _move_in(target, tmp, new, unchanged)
    except OSError as exc:
        raise BuildError(f"writing {path} failed: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# ----------------------------------------------------------------------------- single files (sim --plot)


def _drawn_by_pygen(target: Path) -> bool:
    """Whether the :data:`PLOTS` list beside ``target`` names it with its current content."""
    plots = _read_marker(target.parent, PLOTS)
    owned = {rel: digests for rel, digests in _owned_files(plots or {}).items() if rel == target.name}
    return target.name in _unchanged_and_edited(target.parent, owned)[0]


def prepare_output_png(path: str | os.PathLike, *, force: bool = False) -> Path:
    """Check a ``--plot FILE.png`` before any work.

    An existing file is replaced only when pygen drew it (the :data:`PLOTS` list beside it
    names it with its current content) or under ``force``.

    Parameters
    ----------
    path : str or PathLike
        The requested file.
    force : bool
        Replace a file pygen did not draw.

    Returns
    -------
    Path
        The resolved target.

    Raises
    ------
    BuildError
        The path is empty, a directory (or a FIFO or device), pygen's own file list, not
        writable, or somebody else's file.
    """
    try:
        return _prepare_output_png(path, force)
    except OSError as exc:  # e.g. a name too long for the filesystem
        raise BuildError(f"--plot {shown(os.fspath(path), 80)}: {exc.strerror or exc}") from None


def _prepare_output_png(path: str | os.PathLike, force: bool) -> Path:
    """:func:`prepare_output_png` without its catch of OSError."""
    target = _resolved(path, "--plot")
    if target.exists() and not target.is_file():  # a directory, or a FIFO or device: never read or replaced
        raise BuildError(f"--plot: {target} is {'a directory' if target.is_dir() else 'not a regular file'}")
    if target.name in (MARKER, PLOTS):
        raise BuildError(f"--plot: {target.name} is the name of pygen's file list; choose another name")
    if target.exists() and not force and not _drawn_by_pygen(target):
        raise BuildError(f"--plot: {target} exists and was not drawn by pygen; choose another name, "
                         "or pass --force to replace it")
    _check_writable(target)
    return target


def write_output_png(target: Path, draw: Callable[[Path], None]) -> None:
    """Let ``draw(tmp)`` write the PNG beside ``target``, then rename it into place and list it
    in :data:`PLOTS` (listed as pending before the rename: a run stopped between the two still
    leaves a file the next run may replace).

    Parameters
    ----------
    target : Path
        From :func:`prepare_output_png`.
    draw : callable
        ``draw(path)`` writes the image to ``path``.

    Raises
    ------
    BuildError
        When the file cannot be written; the temporary file is removed.
    """
    directory = target.parent
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.tmp-", suffix=".png", dir=directory)
        os.close(fd)
    except OSError as exc:
        raise BuildError(f"--plot: cannot write {target} ({exc.strerror or exc})") from None
    tmp = Path(tmp_name)
    try:
        draw(tmp)
        interrupts.check()
        os.chmod(tmp, 0o666 & ~_umask())
        digest = _sha256(tmp)
        with interrupts.held(), _parent_locked(directory):
            drawn = (_read_marker(directory, PLOTS) or {}).get("files", {})
            _write_marker(directory, "sim", drawn, pending={target.name: digest}, name=PLOTS)
            os.replace(tmp, target)
            _write_marker(directory, "sim", {**drawn, target.name: digest}, name=PLOTS)
    except OSError as exc:
        raise BuildError(f"--plot: cannot write {target} ({exc.strerror or exc})") from None
    finally:
        with suppress(OSError):
            tmp.unlink()
