"""Reading and checking a ``--controller`` JSON file.

The file is either the ``controller`` object of ``pygen design --json`` or the
whole output of that command. Everything printed into the C (coefficients,
``method``, ``config_hash``) is checked here, each problem refused with one
line naming the file and the entry; :mod:`pygen.codegen.spec` turns the result
into a :class:`~pygen.codegen.spec.ControllerSpec`.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pygen.codegen.safety import FLOAT32_MAX
from pygen.core.errors import BuildError, shown
from pygen.core.jsonfile import read_json_object
from pygen.core.names import METHOD_NAME

__all__ = ["MAX_CONTROLLER_BYTES", "ControllerFile", "read_controller_json"]

# A 200-state controller written by ``pygen design --json`` is under 2 MB.
MAX_CONTROLLER_BYTES = 8 << 20
_HASH = re.compile(r"[0-9a-f]{1,64}\Z")


@dataclass(frozen=True)
class ControllerFile:
    """What a checked controller JSON file holds.

    Attributes
    ----------
    controller : dict
        The controller object: ``A``, ``B``, ``C``, ``D`` as lists of rows,
        ``dt``, ``method``, and ``trim``/``u_min``/``u_max`` when given, every
        number checked.
    provenance : dict
        ``source`` (the file name), and ``gamma``/``config_hash`` of a whole design.
    trim : list of float or None
        The hover trim: the object's ``trim``, else a whole design's ``trim_force``.
    design_config : dict or None
        The ``config`` of a whole ``pygen design --json`` output, else None.
    """

    controller: dict[str, Any]
    provenance: dict[str, Any]
    trim: Any
    design_config: dict[str, Any] | None


def _json_number(where: str, value: Any) -> float:
    """A finite JSON number that fits float32 (the generated C holds every coefficient in one)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise BuildError(f"{where}: expected a number, got {shown(value)}")
    try:
        number = float(value)
    except OverflowError:
        raise BuildError(f"{where}: {shown(value)} is beyond float64") from None
    if not math.isfinite(number):  # JSON's NaN and Infinity
        raise BuildError(f"{where}: {value!r} is not a finite number")
    if not abs(number) <= FLOAT32_MAX:
        raise BuildError(f"{where}: {number:g} is beyond float32 (|x| <= {FLOAT32_MAX:.4g}), the C's number type")
    return number


def _json_matrix(where: str, value: Any) -> list[list[float]]:
    """A non-empty rectangular matrix of numbers (a number or a flat list is one row)."""
    rows = value if isinstance(value, list) and value and all(isinstance(r, list) for r in value) else [value]
    rows = [r if isinstance(r, list) else [r] for r in rows]
    if not rows[0]:
        raise BuildError(f"{where}: expected a non-empty matrix of numbers, got {shown(value)}")
    width = len(rows[0])
    out = []
    for i, row in enumerate(rows):
        if len(row) != width:
            raise BuildError(f"{where}: ragged matrix: row 0 has {width} entries, row {i} has {len(row)}")
        out.append([_json_number(f"{where}[{i}][{j}]", v) for j, v in enumerate(row)])
    return out


def _whole_design(path: Path, data: dict[str, Any], provenance: dict[str, Any]) -> tuple[Any, Any]:
    """The gamma and config hash (into ``provenance``), trim and config of a whole design output."""
    gamma, config_hash = data.get("gamma"), data.get("config_hash")
    if gamma is not None:
        provenance["gamma"] = _json_number(f"{path}: gamma", gamma)
    if config_hash is not None:
        if not (isinstance(config_hash, str) and _HASH.match(config_hash)):
            raise BuildError(f"{path}: config_hash: expected a hex digest, got {shown(config_hash)}")
        provenance["config_hash"] = config_hash
    design_config = data.get("config")
    if design_config is not None and not isinstance(design_config, dict):
        raise BuildError(f"{path}: config: expected a table of design settings, got {shown(design_config)}")
    return data.get("trim_force"), design_config


def read_controller_json(path: Path) -> ControllerFile:
    """Read and check a controller JSON file.

    Parameters
    ----------
    path : Path
        The ``controller`` object of ``pygen design --json``, or that command's
        whole output (then its gamma, config hash, ``trim_force`` and ``config``
        are read too).

    Returns
    -------
    ControllerFile
        The checked controller object, provenance, trim and design config.

    Raises
    ------
    BuildError
        With one line naming the file and the entry: the file is too large
        (:data:`MAX_CONTROLLER_BYTES`), not UTF-8 JSON, lacks a matrix, or an
        entry of A, B, C, D, trim, u_min or u_max is not a finite number within
        float32; ``method`` and ``config_hash`` (printed into the C header) must
        be short plain words.
    """
    data = read_json_object(path, MAX_CONTROLLER_BYTES, "controller file", f"{MAX_CONTROLLER_BYTES >> 20} MB",
                            BuildError)
    provenance: dict[str, Any] = {"source": path.name}
    trim = None
    design_config = None
    if "controller" in data and isinstance(data["controller"], dict):
        trim, design_config = _whole_design(path, data, provenance)
        data = data["controller"]
    missing = [k for k in ("A", "B", "C", "D", "dt") if k not in data]
    if missing:
        raise BuildError(f"{path}: controller object lacks {', '.join(missing)}")
    checked = dict(data)
    for key in "ABCD":
        checked[key] = _json_matrix(f"{path}: {key}", data[key])
    checked["dt"] = _json_number(f"{path}: dt", data["dt"])
    trim = data.get("trim", trim)
    for key, value in (("trim", trim), ("u_min", data.get("u_min")), ("u_max", data.get("u_max"))):
        if value is not None:
            if not isinstance(value, list) or any(isinstance(v, list) for v in value):
                raise BuildError(f"{path}: {key}: expected a list of numbers, got {shown(value)}")
            checked[key] = [_json_number(f"{path}: {key}[{i}]", v) for i, v in enumerate(value)]
    method = data.get("method", "unknown")
    if not (isinstance(method, str) and METHOD_NAME.match(method)):
        raise BuildError(f"{path}: method: expected a short name such as 'tustin', got {shown(method)}")
    checked["method"] = method
    return ControllerFile(checked, provenance, checked.get("trim"), design_config)
