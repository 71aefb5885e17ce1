"""The PIL's error type."""
from __future__ import annotations

from pygen.core.errors import PygenError

__all__ = ["PilError"]


class PilError(PygenError, RuntimeError):
    """The emulated controller could not be built, loaded or run."""
