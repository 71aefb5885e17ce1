"""Where pygen's files are: the shipped data folders (in an installed wheel
``pygen/_data/<name>``, in the repository the top-level ``<name>/``: ``templates``,
``firmware``) and the user's cache (:func:`cache_root`)."""
from __future__ import annotations

import os
from pathlib import Path

from pygen.core.errors import BuildError

__all__ = ["data_root", "cache_root"]

_PACKAGE = Path(__file__).resolve().parents[1]


def data_root(name: str) -> Path:
    """The folder holding the shipped ``name`` tree.

    Parameters
    ----------
    name : str
        ``"templates"`` or ``"firmware"``.

    Returns
    -------
    Path
        ``pygen/_data/NAME`` of an installed wheel, else the repository's ``NAME/``.

    Raises
    ------
    BuildError
        If neither the packaged nor the repository folder exists.
    """
    packaged, repository = _PACKAGE / "_data" / name, _PACKAGE.parent / name
    for candidate in (packaged, repository):
        if candidate.is_dir():
            return candidate
    raise BuildError(f"{name} sources not found (looked in {packaged} and {repository})")


def cache_root(name: str) -> Path:
    """The cache folder ``name`` (``host``, ``mavlink``, ``shaper``), not created here.

    Parameters
    ----------
    name : str
        The kind of cached result.

    Returns
    -------
    Path
        ``$PYGEN_CACHE/NAME``, or ``~/.cache/pygen/NAME``.
    """
    root = os.environ.get("PYGEN_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "pygen")
    return Path(root) / name
