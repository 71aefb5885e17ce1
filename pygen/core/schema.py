"""A small schema checker for decoded JSON (the manifest's contract).

Schema language: ``str``, ``int``, ``bool``, ``float`` (any JSON number, not a
boolean), ``object`` (anything); ``[t]`` a list of ``t``; ``(t, None)`` a ``t``
or null; ``{str: t}`` an object with any keys, each value a ``t``; any other
dict an object with exactly those keys, where a key ending in ``?`` may be
absent. ``jsonschema`` would do the same with a dependency the project does
not otherwise need.
"""
from __future__ import annotations

from typing import Any

from pygen.core.errors import ConfigError, PygenError, shown

__all__ = ["check_schema"]

_KIND = {str: "a string", int: "an integer", float: "a number", bool: "true or false"}


def check_schema(value: Any, schema: Any, where: str, error: type[PygenError] = ConfigError) -> None:
    """Check ``value`` against ``schema`` (the language of this module's docstring).

    Parameters
    ----------
    value : Any
        Decoded JSON data.
    schema : Any
        A schema node.
    where : str
        Path of ``value`` for the message, e.g. ``"hinf.json.safety.u_min"``.
    error : type of PygenError
        The error raised.

    Raises
    ------
    PygenError
        ``error``, with one line naming the first field that is missing, unknown or of the wrong type.
    """
    if schema is object:
        return
    if isinstance(schema, tuple):  # (t, None): nullable
        if value is not None:
            check_schema(value, schema[0], where, error)
        return
    if isinstance(schema, list):
        if not isinstance(value, list):
            raise error(f"{where}: expected a list, got {shown(value)}")
        for i, item in enumerate(value):
            check_schema(item, schema[0], f"{where}[{i}]", error)
        return
    if isinstance(schema, dict):
        _check_object(value, schema, where, error)
        return
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if {float: number, int: number and isinstance(value, int)}.get(schema, isinstance(value, schema)):
        return
    raise error(f"{where}: expected {_KIND[schema]}, got {shown(value)}")


def _check_object(value: Any, schema: dict[Any, Any], where: str, error: type[PygenError]) -> None:
    if not isinstance(value, dict):
        raise error(f"{where}: expected an object, got {shown(value)}")
    if str in schema:  # a map: any keys
        for key, item in value.items():
            check_schema(item, schema[str], f"{where}.{key}", error)
        return
    fields = {key.rstrip("?"): key.endswith("?") for key in schema}
    missing = [key for key, optional in fields.items() if not optional and key not in value]
    if missing:
        raise error(f"{where}: missing field {missing[0]!r}")
    unknown = [key for key in value if key not in fields]
    if unknown:
        raise error(f"{where}: unknown field {shown(unknown[0])}")
    for key, item in value.items():
        check_schema(item, schema[key + "?" if fields[key] else key], f"{where}.{key}", error)
