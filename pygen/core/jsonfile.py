"""One bounded JSON-object reader for every JSON file pygen reads.

The size cap, the UTF-8 check and the syntax check are written once here, so
each reader (a ``--controller`` file, a manifest, a firmware description)
refuses a bad file with the same one line naming the file.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from pygen.core.config import read_text_limited
from pygen.core.errors import ConfigError, PygenError

__all__ = ["read_json_object", "json_finite"]


def read_json_object(path: str | Path, limit: int, what: str, limit_text: str,
                     error: type[PygenError] = ConfigError) -> dict[str, Any]:
    """The JSON object in the file ``path``, read through :func:`read_text_limited`.

    Parameters
    ----------
    path : str or Path
        The file to read.
    limit : int
        Largest accepted size in bytes; a longer file is refused without being read whole.
    what : str
        What the file should be, for the message (e.g. ``"controller file"``).
    limit_text : str
        ``limit`` as the user reads it (e.g. ``"8 MB"``).
    error : type of PygenError
        The error raised, so each caller keeps its own exit-code family.

    Returns
    -------
    dict
        The decoded top-level JSON object.

    Raises
    ------
    PygenError
        ``error``, with one line, when the file cannot be read, is too large, is
        not UTF-8, is not valid JSON, nests too deeply, or is not a JSON object.
    """
    text = read_text_limited(path, limit, what, limit_text, error)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{path}: invalid JSON ({exc.msg} at line {exc.lineno})") from None
    except RecursionError:
        raise error(f"{path}: invalid JSON (nested too deeply)") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise error(f"{path}: invalid JSON ({str(exc).split(';')[0][:120]})") from None
    if not isinstance(data, dict):
        raise error(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def json_finite(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None`` (JSON has no infinity or NaN).

    Parameters
    ----------
    value : Any
        A float, or dicts, lists and tuples of them (nested); anything else is kept.

    Returns
    -------
    Any
        The same structure (tuples become lists), ``inf`` and ``nan`` as ``None``.
    """
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_finite(v) for v in value]
    return value
