"""pygen: H-infinity design for a UAV with a suspended payload, emitted as float32 C.

The public API (:mod:`pygen.api`) is loaded on first use, so ``import pygen`` (and
``pygen --version``) imports no numerical module::

    import pygen
    d = pygen.design()                 # or pygen.design("my.toml"), pygen.design({"plant": {...}})
    code = pygen.generate(d)           # the C text and manifest, nothing written
    run = pygen.simulate(d)            # the C in closed loop with the nonlinear plant
    run.plot()

``pygen.design`` is the function :func:`pygen.api.design`, also once the ``pygen.design``
sub-package (the design stages) has been imported: import from that package with
``from pygen.design.pipeline import ...`` (``import pygen.design.pipeline as p`` goes through
the attribute and finds the function).
"""

import importlib
import sys
import types

__version__ = "0.1.0"

#: The names of :mod:`pygen.api` that ``pygen`` re-exports.
_API = ("load_config", "design", "summary", "generate", "build", "simulate", "monte_carlo",
        "DesignConfig", "Design", "GeneratedCode", "Manifest", "SimRun", "McResult", "ControllerSpec",
        "PygenError", "ConfigError", "DesignError", "BuildError", "SimulationError")
__all__ = ["__version__", *_API]


def __getattr__(name):
    if name in _API:
        return getattr(importlib.import_module("pygen.api"), name)
    raise AttributeError(f"module 'pygen' has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *_API})


class _Package(types.ModuleType):
    """The ``pygen`` module: ``design`` stays the API function when the sub-package of the same
    name is imported (the import system then sets ``pygen.design`` to the sub-package; the
    sub-package stays in ``sys.modules``, where every ``from pygen.design... import`` finds it)."""

    @property
    def design(self):
        return __getattr__("design")

    @design.setter
    def design(self, value):
        if not isinstance(value, types.ModuleType):  # the import system setting the sub-package
            raise AttributeError("pygen.design is the API function pygen.api.design; it cannot be replaced")


sys.modules[__name__].__class__ = _Package
