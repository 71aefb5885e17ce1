"""The design lock: a design's numbers, stored exactly, so every machine emits the same C.

The design's numerical stages (Riccati solutions, balancing, the shaper's LP) run
on LAPACK and BLAS, and OpenBLAS picks its kernel for the CPU at run time: two
machines can return results a few ulps apart, and a float32 coefficient can then
round the other way. ``pygen design --lock FILE`` writes what code generation
takes from a design (:class:`DesignLock`): the discrete controller, its trim, the
reference shaper's taps, gamma and the design's warnings, every float64 as exact
hex (``float.hex``), with the hash of the config it came from and the versions of
the numerical libraries that computed it. ``pygen build --lock FILE`` generates
from those numbers instead of designing again, and refuses a lock whose config
hash is not the config's (unless ``--redesign``, which designs anew and rewrites
the lock).

Code generation from a design always goes through a :class:`DesignLock`
(:func:`pygen.codegen.spec.spec_from_design` builds one), so a build from a lock
and a build that designs on the machine that wrote the lock give the same files.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from pygen import __version__
from pygen.core.config import DesignConfig, config_hash
from pygen.core.errors import BuildError, shown
from pygen.core.jsonfile import read_json_object
from pygen.core.names import METHOD_NAME
from pygen.core.output_dir import write_text_atomically
from pygen.core.ss import SS
from pygen.design.pipeline import Design
from pygen.design.shaper import Shaper, spec_from_config

__all__ = ["LOCK_FORMAT", "DesignLock", "lock_from_design", "check_lock_path", "write_lock", "read_lock"]

#: The lock file's format version (the ``pygen_lock`` key).
LOCK_FORMAT = 1
MAX_LOCK_BYTES = 4 << 20
_MAX_WARNINGS, _MAX_WARNING_CHARS = 64, 400
#: What a designed shaper predicts (pygen.design.shaper.design_shaper), and each value's kind.
_PREDICTED = {"peak_swing_deg": "float", "rise_s": "float", "overshoot": "float", "residual_deg": "floats",
              "peak_force": "float", "taps": "int", "off_nominal_swing_deg": "float"}
#: The libraries whose arithmetic the locked numbers come from.
_LIBRARIES = ("numpy", "scipy", "slycot", "control")


@dataclass(frozen=True)
class DesignLock:
    """What code generation takes from a design, exactly.

    Attributes
    ----------
    config_hash : str
        :func:`pygen.core.config.config_hash` of the config the design ran on.
    controller : SS
        The discrete controller, ``x+ = A x + B e``, ``u = C x + D e``.
    dt : float
        Its sample time [s].
    method : str
        How it was discretised.
    trim : ndarray
        Hover trim per output [N].
    gamma : float
        The H-infinity level the synthesis reached.
    warnings : tuple of str
        The design's warnings (``pygen build`` records them in the manifest).
    shaper : Shaper or None
        The reference shaper (``[reference] enabled``).
    versions : dict
        pygen and the numerical libraries that computed the numbers.
    """

    config_hash: str
    controller: SS
    dt: float
    method: str
    trim: np.ndarray
    gamma: float
    warnings: tuple[str, ...]
    shaper: Shaper | None
    versions: dict[str, str]


def _versions() -> dict[str, str]:
    out = {"pygen": __version__}
    for lib in _LIBRARIES:
        try:
            out[lib] = metadata.version(lib)
        except metadata.PackageNotFoundError:  # pragma: no cover - every one is a dependency
            out[lib] = "unknown"
    return out


def lock_from_design(design: Design) -> DesignLock:
    """The :class:`DesignLock` of a finished design.

    Parameters
    ----------
    design : Design

    Returns
    -------
    DesignLock
    """
    return DesignLock(
        config_hash=config_hash(design.config), controller=design.discrete.sys, dt=float(design.discrete.dt),
        method=design.discrete.method, trim=np.asarray(design.plant.trim_force, dtype=float),
        gamma=float(design.synthesis.gamma), warnings=tuple(design.discrete.warnings), shaper=design.shaper,
        versions=_versions(),
    )


# ---- exact text of float64 values -------------------------------------------------------------

def _hex(v: float) -> str:
    return float(v).hex()


def _hex_rows(m: np.ndarray) -> list[list[str]]:
    return [[_hex(v) for v in row] for row in np.atleast_2d(np.asarray(m, dtype=float))]


def _hex_values(x: Any) -> Any:
    """Floats (also inside lists) as hex text; ints, strings and bools as they are."""
    if isinstance(x, (list, tuple)):
        return [_hex_values(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return _hex(float(x))
    if isinstance(x, np.integer):
        return int(x)
    return x


def _lock_dict(lock: DesignLock) -> dict[str, Any]:
    K = lock.controller
    shaper = None
    if lock.shaper is not None:
        shaper = {"dt": _hex(lock.shaper.dt),
                  "taps": [[_hex(v) for v in t] for t in lock.shaper.taps],
                  "ff_taps": [[_hex(v) for v in t] for t in lock.shaper.ff_taps],
                  "predicted": {k: _hex_values(v) for k, v in sorted(lock.shaper.predicted.items())}}
    return {
        "pygen_lock": LOCK_FORMAT,
        "config_hash": lock.config_hash,
        "versions": dict(sorted(lock.versions.items())),
        "controller": {"A": _hex_rows(K.A), "B": _hex_rows(K.B), "C": _hex_rows(K.C), "D": _hex_rows(K.D),
                       "dt": _hex(lock.dt), "method": lock.method},
        "trim": [_hex(v) for v in lock.trim],
        "gamma": _hex(lock.gamma),
        "warnings": list(lock.warnings),
        "shaper": shaper,
    }


def _is_lock_file(path: Path) -> bool:
    """An existing file that a pygen lock wrote (so it may be replaced)."""
    try:
        if not path.is_file() or path.stat().st_size > MAX_LOCK_BYTES:
            return False
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return False
    return isinstance(data, dict) and "pygen_lock" in data


def check_lock_path(path: str | Path) -> Path:
    """``path`` as a place a lock may be written: not a directory, not a file pygen did not write.

    Raises
    ------
    BuildError
    """
    try:
        return _check_lock_path(Path(path))
    except OSError as exc:  # e.g. a name too long for the filesystem
        raise BuildError(f"--lock {shown(str(path), 60)}: {exc.strerror or exc}") from None


def _check_lock_path(path: Path) -> Path:
    """:func:`check_lock_path` without its catch of OSError."""
    if not str(path).strip():
        raise BuildError("--lock: empty file name")
    if path.is_symlink():
        raise BuildError(f"--lock: {shown(str(path), 60)} is a symbolic link; name the lock file itself")
    if path.is_dir():
        raise BuildError(f"--lock: {shown(str(path), 60)} is a directory; name the lock file")
    parent = path.parent
    if not parent.is_dir():
        raise BuildError(f"--lock: {shown(str(parent), 60)} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise BuildError(f"--lock: cannot write in {shown(str(parent), 60)}")
    if path.exists() and not _is_lock_file(path):
        raise BuildError(f"--lock: {shown(str(path), 60)} exists and is not a pygen lock; pygen does not "
                         "replace a file it did not write (move it, or name another file)")
    return path


def write_lock(lock: DesignLock, path: str | Path) -> None:
    """Write ``lock`` to ``path``, atomically (a temporary file beside it, then a rename).

    Parameters
    ----------
    lock : DesignLock
    path : str or Path
        The lock file; an existing file there is replaced only when it is a pygen lock.

    Raises
    ------
    BuildError
        When ``path`` is a directory, a file that is not a pygen lock, or cannot be written.
    """
    path = check_lock_path(path)
    try:
        write_text_atomically(path, json.dumps(_lock_dict(lock), indent=1) + "\n")
    except OSError as exc:
        raise BuildError(f"--lock: cannot write {shown(str(path), 60)}: {exc.strerror}") from None


# ---- reading ----------------------------------------------------------------------------------

def _bad(path: Path, what: str) -> BuildError:
    return BuildError(f"lock {shown(str(path), 60)}: {what}")


def _float(path: Path, where: str, text: Any) -> float:
    if not isinstance(text, str):
        raise _bad(path, f"{where}: expected a float64 as hex text, got {shown(text)}")
    try:
        value = float.fromhex(text)
    except (ValueError, OverflowError):
        raise _bad(path, f"{where}: {shown(text)} is not a hex float") from None
    if not math.isfinite(value):
        raise _bad(path, f"{where}: {shown(text)} is not finite")
    return value


def _vector(path: Path, where: str, items: Any) -> np.ndarray:
    if not isinstance(items, list) or not items:
        raise _bad(path, f"{where}: expected a non-empty list of hex floats")
    return np.array([_float(path, f"{where}[{i}]", v) for i, v in enumerate(items)])


def _matrix(path: Path, where: str, rows: Any) -> np.ndarray:
    if not isinstance(rows, list) or not rows or not all(isinstance(r, list) for r in rows):
        raise _bad(path, f"{where}: expected a list of rows of hex floats")
    out = [_vector(path, f"{where}[{i}]", r) for i, r in enumerate(rows)]
    if len({len(r) for r in out}) != 1:
        raise _bad(path, f"{where}: rows of different lengths")
    return np.vstack(out)


def _predicted(path: Path, items: Any) -> dict[str, Any]:
    def value(where: str, v: Any) -> Any:
        if isinstance(v, list):
            return [value(where, u) for u in v]
        if isinstance(v, str):
            return _float(path, where, v)
        if isinstance(v, int) and not isinstance(v, bool):
            return v
        raise _bad(path, f"{where}: unexpected value {shown(v)}")

    if not isinstance(items, dict) or set(items) != set(_PREDICTED):
        raise _bad(path, f"shaper.predicted: expected an object with the keys {', '.join(_PREDICTED)}")
    out = {k: value(f"shaper.predicted.{k}", v) for k, v in items.items()}
    for key, kind in _PREDICTED.items():
        v = out[key]
        good = {"float": isinstance(v, float), "int": isinstance(v, int) and 0 < v < 1 << 20,
                "floats": isinstance(v, list) and len(v) == 2 and all(isinstance(u, float) for u in v)}[kind]
        if not good:
            raise _bad(path, f"shaper.predicted.{key}: expected {kind.replace('floats', 'two floats')}")
    return out


def read_lock(path: str | Path, cfg: DesignConfig) -> DesignLock:
    """The lock in ``path``, checked against ``cfg``.

    Parameters
    ----------
    path : str or Path
    cfg : DesignConfig
        The config being built; its hash must be the lock's.

    Returns
    -------
    DesignLock

    Raises
    ------
    BuildError
        One line: a missing or malformed file, or a lock made from another config.
    """
    path = Path(path)
    try:
        missing = not path.exists()
    except OSError:  # e.g. a name too long for the filesystem: the read below names it
        missing = False
    if missing:
        raise _bad(path, "no such file; write it with pygen design --lock FILE (same --config)")
    data = read_json_object(path, MAX_LOCK_BYTES, "pygen lock", f"{MAX_LOCK_BYTES >> 20} MB", BuildError)
    if type(data.get("pygen_lock")) is not int or data.get("pygen_lock") != LOCK_FORMAT:
        raise _bad(path, f"not a pygen lock of format {LOCK_FORMAT} (pygen_lock is {shown(data.get('pygen_lock'))})")
    want = config_hash(cfg)
    if data.get("config_hash") != want:
        raise _bad(path, f"was made from config {shown(data.get('config_hash'))}, not from this config ({want}); "
                         "re-run pygen design --lock FILE, or build with --redesign")
    k = data.get("controller")
    if not isinstance(k, dict):
        raise _bad(path, "controller: expected an object")
    A, B, C, D = (_matrix(path, f"controller.{m}", k.get(m)) for m in "ABCD")
    n = A.shape[0]
    if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n or D.shape != (C.shape[0], B.shape[1]):
        raise _bad(path, f"controller: inconsistent shapes A {A.shape}, B {B.shape}, C {C.shape}, D {D.shape}")
    if B.shape[1] != 3 or C.shape[0] != 3:
        raise _bad(path, f"controller: a design's controller has 3 inputs and 3 outputs, this one "
                         f"{B.shape[1]} and {C.shape[0]}")
    dt = _float(path, "controller.dt", k.get("dt"))
    if not dt > 0:
        raise _bad(path, f"controller.dt: must be positive, got {dt!r}")
    if dt != cfg.discretisation.dt:
        raise _bad(path, f"controller.dt: {dt:g} s, but the config's discretisation.dt is {cfg.discretisation.dt:g} s")
    method = k.get("method")
    if not (isinstance(method, str) and METHOD_NAME.match(method)):
        raise _bad(path, "controller.method: expected 1-32 letters, digits, '_' or '-'")
    trim = _vector(path, "trim", data.get("trim"))
    if trim.shape != (C.shape[0],):
        raise _bad(path, f"trim: expected {C.shape[0]} values, got {trim.shape[0]}")
    warnings = data.get("warnings")
    if (not isinstance(warnings, list) or len(warnings) > _MAX_WARNINGS
            or not all(isinstance(w, str) and w.isprintable() and len(w) <= _MAX_WARNING_CHARS for w in warnings)):
        raise _bad(path, f"warnings: expected at most {_MAX_WARNINGS} lines of printable text, "
                         f"each at most {_MAX_WARNING_CHARS} characters")
    versions = data.get("versions")
    if not isinstance(versions, dict) or not all(isinstance(v, str) for v in versions.values()):
        raise _bad(path, "versions: expected an object of version strings")
    return DesignLock(
        config_hash=want, controller=SS(A, B, C, D), dt=dt, method=method, trim=trim,
        gamma=_float(path, "gamma", data.get("gamma")), warnings=tuple(warnings),
        shaper=_shaper(path, data.get("shaper"), cfg, dt), versions=dict(versions),
    )


def _shaper(path: Path, data: Any, cfg: DesignConfig, dt: float) -> Shaper | None:
    if data is None:
        if cfg.reference.enabled:
            raise _bad(path, "shaper: missing, but the config enables [reference]")
        return None
    if not cfg.reference.enabled:
        raise _bad(path, "shaper: present, but the config disables [reference]")
    if not isinstance(data, dict):
        raise _bad(path, "shaper: expected an object or null")
    taps = [_vector(path, f"shaper.taps[{i}]", t) for i, t in enumerate(_three(path, "taps", data.get("taps")))]
    ff = [_vector(path, f"shaper.ff_taps[{i}]", t) for i, t in enumerate(_three(path, "ff_taps", data.get("ff_taps")))]
    if any(len(a) != len(b) for a, b in zip(taps, ff)) or len({len(t) for t in taps[:2]}) != 1:
        raise _bad(path, "shaper: taps and ff_taps differ in length on an axis, or x and y differ")
    if any(abs(t.sum() - 1.0) > 1e-9 for t in taps) or any(abs(f.sum()) > 1e-9 * max(1.0, np.abs(f).max())
                                                           for f in ff):
        raise _bad(path, "shaper: every axis's taps must sum to 1 and its ff_taps to 0")
    if _float(path, "shaper.dt", data.get("dt")) != dt:
        raise _bad(path, "shaper.dt: not the controller's dt")
    return Shaper(taps=tuple(taps), ff_taps=tuple(ff), dt=dt,
                  spec=spec_from_config(cfg), predicted=_predicted(path, data.get("predicted", {})))


def _three(path: Path, key: str, items: Any) -> list[Any]:
    if not isinstance(items, list) or len(items) != 3:
        raise _bad(path, f"shaper.{key}: expected one list per axis (x, y, z)")
    return items



def lock_differences(first: str | Path, second: str | Path) -> list[str]:
    """Per table of two lock files, the largest relative difference and where it is.

    Parameters
    ----------
    first, second : str or Path
        Two locks of the same config (say, written under two BLAS kernels).

    Returns
    -------
    list of str
        One line per table (controller A, B, C, D, trim, shaper taps).
    """
    a, b = (read_json_object(p, MAX_LOCK_BYTES, "pygen lock", f"{MAX_LOCK_BYTES >> 20} MB", BuildError)
            for p in (first, second))
    if a.get("config_hash") != b.get("config_hash"):
        raise BuildError("the two locks were made from different configs")

    def tables(d: dict[str, Any]) -> dict[str, list[list[str]]]:
        out = {f"controller.{m}": d["controller"][m] for m in "ABCD"}
        out["trim"] = [d["trim"]]
        if d.get("shaper"):
            out["shaper.taps"] = d["shaper"]["taps"]
            out["shaper.ff_taps"] = d["shaper"]["ff_taps"]
        return out

    try:
        ta, tb = tables(a), tables(b)
    except (KeyError, TypeError):
        raise BuildError("a lock lacks its controller or trim tables") from None
    lines = []
    for key, rows in ta.items():
        other = tb.get(key)
        if other is None or [len(r) for r in rows] != [len(r) for r in other]:
            lines.append(f"{key:<16} shapes differ")
            continue
        worst, where = 0.0, ""
        for i, (ra, rb) in enumerate(zip(rows, other)):
            for j, (x, y) in enumerate(zip(ra, rb)):
                x, y = (_float(Path(p), f"{key}[{i}][{j}]", v) for p, v in ((first, x), (second, y)))
                rel = abs(x - y) / max(abs(x), abs(y)) if x != y else 0.0
                if rel > worst:
                    worst, where = rel, f" at [{i}][{j}] ({x:.10g})"
        lines.append(f"{key:<16} largest relative difference {worst:.3g}{where}")
    return lines


if __name__ == "__main__":  # python -m pygen.design.lock A.lock B.lock
    import sys

    if len(sys.argv) != 3:
        print("usage: python -m pygen.design.lock FIRST.lock SECOND.lock", file=sys.stderr)
        sys.exit(2)
    try:
        print("\n".join(lock_differences(sys.argv[1], sys.argv[2])))
    except BuildError as exc:
        print(f"pygen.design.lock: error: {exc}", file=sys.stderr)
        sys.exit(2)
