"""Where the shipped data folders are: in an installed wheel ``pygen/_data/<name>``,
in the repository the top-level ``<name>/`` (``templates``, ``firmware``)."""
from __future__ import annotations

from pathlib import Path

from pygen.core.errors import BuildError

__all__ = ["data_root"]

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
