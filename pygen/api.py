"""The public Python API: ``pygen.load_config``, ``design``, ``generate``, ``build``, ``simulate``,
``monte_carlo`` and ``summary``.

Each function is the work of one ``pygen`` command, through the same code the command runs:
:func:`design` is :func:`pygen.design.pipeline.run_design`, :func:`generate` the rendering of
:func:`pygen.codegen.render.generate`, :func:`build` :func:`pygen.toolchain.build.build` (staged,
pygen's own files only), :func:`simulate` :func:`pygen.analysis.closed_loop.fly_design` and
:func:`monte_carlo` :func:`pygen.analysis.robustness.run_monte_carlo`. They return those
functions' own types (:class:`~pygen.design.pipeline.Design`,
:class:`~pygen.codegen.render.GeneratedCode`, :class:`~pygen.codegen.manifest.Manifest`,
:class:`~pygen.analysis.closed_loop.SimRun`, :class:`~pygen.analysis.robustness.McResult`), and
bad input raises the errors the command prints as one line
(:class:`~pygen.core.errors.PygenError` and its subclasses).

The names are re-exported lazily by the ``pygen`` package, so ``import pygen`` stays cheap and
``pygen.design`` is :func:`design` (the design stages stay importable as
``from pygen.design.pipeline import ...``). Everything outside this module is internal.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import control as ct

from host_sim.plant_fast import PLANT_KINDS
from host_sim.scenarios import Scenario, get_scenario, scenario_steps
from host_sim.simulate import SimulationError
from pygen.analysis.closed_loop import CONTROLLERS, MAX_STEPS, SimRun, check_bounded, fly_design
from pygen.analysis.mujoco_flight import ENGINES, check_mujoco_options, simulate_design_mujoco
from pygen.analysis.robustness import McResult, run_monte_carlo
from pygen.codegen.manifest import Manifest
from pygen.codegen.realise import REALISATIONS
from pygen.codegen.render import GeneratedCode
from pygen.codegen.render import generate as render
from pygen.codegen.spec import ControllerSpec, spec_from_design, spec_from_statespace
from pygen.core.config import ARITHMETICS, VEHICLE_MODELS, DesignConfig, config_from_dict
from pygen.core.config import load_config as read_config
from pygen.core.errors import BuildError, ConfigError, DesignError, PygenError, choice, shown
from pygen.design.pipeline import Design, run_design
from pygen.design.summary import format_summary
from pygen.toolchain.build import BuildRequest
from pygen.toolchain.build import build as run_build

__all__ = [
    "load_config", "design", "summary", "generate", "build", "simulate", "monte_carlo",
    "DesignConfig", "Design", "GeneratedCode", "Manifest", "SimRun", "McResult", "ControllerSpec",
    "PygenError", "ConfigError", "DesignError", "BuildError", "SimulationError",
]


def load_config(source: str | Path | Mapping[str, Any] | DesignConfig | None = None) -> DesignConfig:
    """A validated design configuration.

    Parameters
    ----------
    source : str, Path, dict, DesignConfig or None
        A TOML design file, a dict with the same sections (``{"plant": {"m_L": 0.3}}``), a
        config already loaded (returned as it is), or None for the default design. Every key
        absent takes its default (``pygen.core.config`` lists them).

    Returns
    -------
    DesignConfig
        Frozen, one section per stage (``plant``, ``weights``, ``synthesis``, ``vehicle``,
        ``reduction``, ``discretisation``, ``limits``, ``target``, ``reference``).

    Raises
    ------
    ConfigError
        One line naming the key for a bad value, an unknown key or section, or a file that
        cannot be read (as ``pygen design --config`` prints it).

    Examples
    --------
    >>> import pygen
    >>> pygen.load_config().plant.m_L
    0.2
    >>> pygen.load_config({"discretisation": {"dt": 0.005}}).discretisation.dt
    0.005
    >>> pygen.load_config({"plant": {"m_L": -1}})
    Traceback (most recent call last):
    ...
    pygen.core.errors.ConfigError: plant.m_L: must be > 0, got -1.0
    """
    if isinstance(source, DesignConfig):
        return source
    if isinstance(source, Mapping):
        return config_from_dict(_plain(source))
    if source is None or isinstance(source, (str, Path)):
        return read_config(source)
    raise ConfigError(f"config: expected a TOML file name, a dict or a DesignConfig, got {type(source).__name__}")


def _plain(table: Mapping[str, Any]) -> dict[str, Any]:
    """A mapping (and its sub-tables) as the plain dicts a parsed TOML file is."""
    return {k: _plain(v) if isinstance(v, Mapping) else v for k, v in table.items()}


def design(config: str | Path | Mapping[str, Any] | DesignConfig | None = None) -> Design:
    """Design the controller: hover linearisation, H-infinity synthesis, reduction, discretisation.

    Parameters
    ----------
    config : str, Path, dict, DesignConfig or None
        Anything :func:`load_config` takes; None is the default design.

    Returns
    -------
    Design
        Every stage's result. ``controller`` is the discrete controller that is emitted as C,
        ``controller_continuous`` the reduced one before sampling, ``controller_full`` the
        full-order synthesis and ``plant_statespace`` the hover linearisation, all as
        ``control.StateSpace``; ``gamma`` the norm bound reached, ``loop`` the peak
        sensitivities and disk margins of the continuous loop, ``margins`` the margins of the
        sampled loop without and with the ``[vehicle]`` inner loop, and ``shaper`` the
        reference shaper (when ``[reference] enabled``).

    Raises
    ------
    ConfigError
        A bad configuration.
    DesignError
        A stage that cannot be completed (infeasible synthesis, unstable loop, ...), in one
        line naming the stage and its config section.

    Examples
    --------
    >>> import pygen
    >>> d = pygen.design()
    >>> d.controller.nstates, d.controller.dt
    (7, 0.01)
    >>> d.margins[0].label, d.margins[0].stable
    ('ideal plant, no delay', True)
    >>> d.loop.peak_S < 2          # peak |S| of the continuous loop
    True
    """
    return run_design(load_config(config))


def summary(design: Design) -> str:
    """The text ``pygen design`` prints for ``design``: gamma, poles, margins, warnings.

    Parameters
    ----------
    design : Design
        A result of :func:`design`.

    Returns
    -------
    str

    Examples
    --------
    >>> import pygen
    >>> print(pygen.summary(pygen.design()))  # doctest: +ELLIPSIS
    pygen design: ...
    """
    return format_summary(design)


def _spec(controller: Design | ct.StateSpace | ControllerSpec, name: str | None, realisation: str, style: str,
          arithmetic: str | None, trim: Any, u_min: Any, u_max: Any, allow_unstable: bool) -> ControllerSpec:
    """The :class:`ControllerSpec` of what :func:`generate` and :func:`build` were given."""
    choice(realisation, REALISATIONS, "realisation", error=BuildError)
    if isinstance(controller, Design):
        if trim is not None or u_min is not None or u_max is not None:
            raise BuildError("trim, u_min and u_max are those of the design's config ([limits], [plant]); "
                             "give them only with a control.StateSpace")
        cfg = controller.config
        spec = spec_from_design(controller, name=cfg.target.name if name is None else name,
                                realisation=realisation, style=style, allow_unstable=allow_unstable)
        default_arithmetic = cfg.target.arithmetic
    elif isinstance(controller, ct.StateSpace):
        spec = spec_from_statespace(controller, trim, "hinf" if name is None else name, realisation=realisation,
                                    style=style, u_min=u_min, u_max=u_max, allow_unstable=allow_unstable)
        default_arithmetic = "float32"
    elif isinstance(controller, ControllerSpec):
        spec, default_arithmetic = controller, controller.arithmetic
        if name is not None:
            raise BuildError("a ControllerSpec carries its own name; name= is for a design or a StateSpace")
    else:
        raise BuildError(f"expected a Design, a discrete control.StateSpace or a ControllerSpec, "
                         f"got {shown(type(controller).__name__)}")
    arithmetic = choice(default_arithmetic if arithmetic is None else arithmetic, ARITHMETICS, "arithmetic",
                        error=BuildError)
    if arithmetic == "q31" and realisation != "modal":
        raise BuildError(f"q31 arithmetic needs realisation 'modal', got {shown(realisation)}")
    return dataclasses.replace(spec, arithmetic=arithmetic)


def generate(controller: Design | ct.StateSpace | ControllerSpec, *, name: str | None = None,
             realisation: str = "modal", style: str = "straight", arithmetic: str | None = None,
             trim: Any = None, u_min: Any = None, u_max: Any = None, allow_unstable: bool = False) -> GeneratedCode:
    """The C of a controller, in memory: header, source, cffi declarations and the manifest.

    Nothing is written; :func:`build` writes the same files and compiles them.

    Parameters
    ----------
    controller : Design, control.StateSpace or ControllerSpec
        A result of :func:`design`, any discrete ``control.StateSpace`` (inputs: the velocity
        errors, outputs: the forces; ``dt`` its period), or a spec already made.
    name : str, optional
        The C prefix (``NAME_step``, ``NAME.h``); default the config's ``target.name``
        (``hinf``).
    realisation : {"modal", "delta", "dense"}
        The state coordinates of the C.
    style : {"straight", "loops"}
        Straight-line sums or table loops.
    arithmetic : {"float32", "q31"}, optional
        Default the config's ``target.arithmetic`` (float32).
    trim, u_min, u_max : array_like, optional
        For a ``StateSpace``: the hover trim added to each output and the absolute output
        limits (without them the step clamps to bounds derived from the coefficients).
    allow_unstable : bool
        Emit an unstable or marginal A (refused otherwise).

    Returns
    -------
    GeneratedCode
        ``files`` (name -> text of ``NAME.h``, ``NAME.c``, ``NAME.cdef.h``) and ``manifest``
        (``manifest.to_json()`` is ``NAME.json``).

    Raises
    ------
    BuildError
        A bad name, option or coefficient; ``DesignError`` for an unstable A.

    Examples
    --------
    >>> import control as ct
    >>> import pygen
    >>> code = pygen.generate(pygen.design())
    >>> sorted(code.files)
    ['hinf.c', 'hinf.cdef.h', 'hinf.h']
    >>> code.manifest.dims.nx, code.manifest.arithmetic
    (7, 'float32')
    >>> K = ct.ss([[0.9]], [[1.0]], [[0.5]], [[0.0]], 0.01)   # any discrete controller
    >>> pygen.generate(K, name="pi1").manifest.multiply_adds
    3
    """
    return render(_spec(controller, name, realisation, style, arithmetic, trim, u_min, u_max, allow_unstable))


def build(controller: Design | ct.StateSpace | ControllerSpec | str | Path | Mapping[str, Any] | None = None,
          target: str | None = None, out: str | Path = "build", *, name: str | None = None,
          realisation: str = "modal", style: str = "straight", arithmetic: str | None = None,
          trim: Any = None, u_min: Any = None, u_max: Any = None, allow_unstable: bool = False,
          allow_unstable_loop: bool = False, force: bool = False) -> Manifest:
    """Emit the C and build it for ``target``, as ``pygen build`` does.

    Everything is staged beside ``out`` and moved into place only when every step succeeded;
    pygen replaces only files it wrote there (an existing directory it did not write is
    refused unless ``force``).

    Parameters
    ----------
    controller : Design, control.StateSpace, ControllerSpec, config or None
        A result of :func:`design` (not designed again), a discrete ``StateSpace`` or spec
        (as for :func:`generate`), or anything :func:`load_config` takes, which is designed
        first (None: the default design).
    target : str, optional
        ``lpc2148``, ``cortex-m3``, ``cortex-m4f``, ``host`` or ``all``; default the config's
        ``target.mcu`` (``all``). ``all`` in q31 arithmetic skips cortex-m4f (it has an FPU).
    out : str or Path
        The output directory.
    name, realisation, style, arithmetic, trim, u_min, u_max, allow_unstable
        As for :func:`generate`.
    allow_unstable_loop : bool
        Build a design whose sampled loop through a ``quadrotor`` ``[vehicle]`` is unstable.
    force : bool
        Write into an existing directory pygen did not write, or over its files edited since.

    Returns
    -------
    Manifest
        The manifest written as ``out/NAME.json``: ``targets`` holds each image's files,
        flash, RAM and stack; ``warnings`` the design's warnings.

    Raises
    ------
    BuildError, ConfigError, DesignError
        Before any output is touched for bad input; a failed build leaves ``out`` as it was.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import pygen
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "fw"
    >>> m = pygen.build(pygen.design(), target="host", out=out)
    >>> sorted(p.name for p in out.iterdir())
    ['.pygen-output.json', 'hinf.c', 'hinf.cdef.h', 'hinf.h', 'hinf.json', 'host']
    >>> m.name, list(m.targets), m.dims.nu
    ('hinf', ['host'], 3)
    """
    common = dict(out=out, target=target, realisation=realisation, style=style, arithmetic=arithmetic,
                  allow_unstable=allow_unstable, allow_unstable_loop=allow_unstable_loop, force=force)
    if isinstance(controller, (ct.StateSpace, ControllerSpec)):
        spec = _spec(controller, name, realisation, style, arithmetic, trim, u_min, u_max, allow_unstable)
        return run_build(BuildRequest(spec=spec, **{**common, "arithmetic": spec.arithmetic}))
    if trim is not None or u_min is not None or u_max is not None:
        raise BuildError("trim, u_min and u_max are those of the design's config ([limits], [plant]); "
                         "give them only with a control.StateSpace")
    built = controller if isinstance(controller, Design) else design(controller)
    return run_build(BuildRequest(design=built, name=name, **common))


def _scenario(scenario: str | Scenario) -> Scenario:
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str):
        return get_scenario(scenario)
    raise ConfigError(f"scenario: expected a name or a Scenario, got {shown(type(scenario).__name__)}")


def simulate(design: Design, scenario: str | Scenario = "paper", vehicle: str | None = None, *,
             controller: str = "c", plant: str = "nonlinear", realisation: str = "modal",
             arithmetic: str = "float32", shaped: bool = False, seed: int | None = None,
             engine: str = "pygen") -> SimRun:
    """Fly the design's generated C in closed loop with the nonlinear plant, as ``pygen sim`` does.

    The C is compiled for the host (cffi, cached by content) and flown against its float64 twin
    on the same inputs.

    Parameters
    ----------
    design : Design
        A result of :func:`design`.
    scenario : str or Scenario
        ``paper`` (the paper's velocity pulses), ``wind``, ``gust`` or ``saturation``.
    vehicle : {"ideal", "quadrotor"}, optional
        ``quadrotor`` flies through the config's ``[vehicle]`` (attitude loop, motor lag,
        sensor delay, noise and rate); default the config's ``vehicle.model`` (``ideal``: the
        force acts at once, the paper's plant).
    controller : {"c", "float64"}
        The generated C, or the float64 design only.
    plant : {"nonlinear", "linear"}
        The simulated plant.
    realisation : {"modal", "delta", "dense"}
        The C realisation.
    arithmetic : {"float32", "q31"}
        The C step's arithmetic (q31 needs the modal realisation).
    shaped : bool
        Fly ``NAME_track``, the reference shaper (the design must have one: ``[reference]
        enabled = true``).
    seed : int, optional
        Replaces the scenario's random seed (wind, noise).
    engine : {"pygen", "mujoco"}
        ``pygen``: pygen's own C plant. ``mujoco``: MuJoCo's rigid-body quadrotor with
        rotors and an attitude controller (``docs/mujoco.md``); ``reference`` is then the
        same C flown through pygen's ``[vehicle]`` model, and the deviation is between them
        (float32 C, nonlinear plant, vehicle ``quadrotor`` only).

    Returns
    -------
    SimRun
        ``metrics`` (peak and RMS load angles, overshoot, settling, peak force, C-vs-float64
        deviation), ``result`` and ``reference`` (the traces), ``arrays()``,
        ``to_dataframe()`` (with pandas) and ``plot()``.

    Raises
    ------
    SimulationError
        The flight diverged (a state no longer finite, a load angle of 80 deg, a speed of
        20 m/s, or the controller's FAULT / STATE_RESET): a diverged flight has no metrics.
    ConfigError
        A bad option, or a flight of more than 1,000,000 controller steps.

    Examples
    --------
    >>> import pygen
    >>> run = pygen.simulate(pygen.design())
    >>> run.metrics.deviation.max_dv < 1e-4     # the float32 C against the float64 design, m/s
    True
    >>> sorted(run.arrays())[:4]
    ['fx', 'fy', 'fz', 'phi_L']
    >>> fig = run.plot()
    """
    if not isinstance(design, Design):
        raise ConfigError(f"simulate: expected a Design (pygen.design()), got {shown(type(design).__name__)}")
    flown = _scenario(scenario)
    kind = choice(controller, CONTROLLERS, "controller")
    plant_kind = choice(plant, PLANT_KINDS, "plant")
    vehicle_model = None if vehicle is None else choice(vehicle, VEHICLE_MODELS, "vehicle")
    choice(realisation, REALISATIONS, "realisation")
    choice(arithmetic, ARITHMETICS, "arithmetic")
    if arithmetic == "q31" and realisation != "modal":
        raise ConfigError(f"arithmetic q31 needs realisation 'modal', got {realisation!r}")
    if seed is not None:
        flown = dataclasses.replace(flown, seed=_seed(seed))
    steps = scenario_steps(flown, design.discrete.dt)
    if steps > MAX_STEPS:
        raise ConfigError(f"the {flown.name!r} scenario ({flown.duration:g} s) at dt {design.discrete.dt:g} s "
                          f"would be {steps:,} controller steps; a flight is at most {MAX_STEPS:,}")
    if choice(engine, ENGINES, "engine") == "mujoco":
        check_mujoco_options(kind, plant_kind, vehicle_model, arithmetic)
        run = simulate_design_mujoco(design.config, flown, shaped=shaped, realisation=realisation, design=design)
    else:
        run = fly_design(design, flown, kind, plant_kind, realisation, arithmetic, vehicle_model, shaped)
    check_bounded(run)
    return run


def _seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**128:
        raise ConfigError(f"seed: expected a whole number in [0, 2**128 - 1], got {shown(seed)}")
    return seed


def monte_carlo(design: Design | Mapping[str, Design], n: int = 100, seed: int = 0, *,
                vehicle: str | None = None, scenario: str | Scenario = "wind", jobs: int | None = None,
                scheduler: str | None = None) -> McResult | dict[str, McResult]:
    """Fly the design's C on ``n`` sampled payloads and cables, as ``pygen report`` does.

    Each sample draws ``m_L ~ U(0.1, 0.4)`` kg, ``L ~ U(1.5, 2.5)`` m, the drag ``d`` within
    +-50 % and the inner loop of a quadrotor, and flies the ``wind`` scenario with its own seed
    on the nonlinear plant (:mod:`pygen.analysis.robustness` states the rules). The samples run
    on ``dask.distributed``; a seed gives the same outcomes whatever the number of workers.

    Parameters
    ----------
    design : Design or dict of str to Design
        One design, or several that fly the same samples (compare them sample by sample).
    n : int
        Samples.
    seed : int
        Seed the samples are drawn from.
    vehicle : {"ideal", "quadrotor"}, optional
        ``quadrotor``: every sample flies the config's ``[vehicle]`` with its own attitude
        bandwidth, motor lag and delay; default ``ideal``.
    scenario : str or Scenario
        Default ``wind``; its seed is replaced per sample.
    jobs : int, optional
        Worker processes of a local cluster on 127.0.0.1 (default: the machine's cores).
    scheduler : str, optional
        The address of an existing dask scheduler instead (``tcp://host:8786``).

    Returns
    -------
    McResult or dict of str to McResult
        ``fraction_stable``, ``fraction_tracking``, ``summary()``, ``column(name)`` per
        sample field or outcome; a dict for a dict of designs.

    Raises
    ------
    ConfigError
        A bad option or an unreachable scheduler.

    Examples
    --------
    >>> import pygen
    >>> mc = pygen.monte_carlo(pygen.design(), n=4, seed=1, jobs=1)
    >>> mc.n, mc.fraction_stable
    (4, 1.0)
    """
    designs = dict(design) if isinstance(design, Mapping) else {"design": design}
    if not designs or not all(isinstance(d, Design) for d in designs.values()):
        raise ConfigError("monte_carlo: expected a Design (pygen.design()) or a dict of them")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"monte_carlo: n must be a whole number >= 1, got {shown(n)}")
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int)):
        raise ConfigError(f"monte_carlo: jobs must be a whole number, got {shown(jobs)}")
    model = "ideal" if vehicle is None else choice(vehicle, VEHICLE_MODELS, "vehicle")
    first = next(iter(designs.values()))
    cases = {key: (render(_spec(d, None, "modal", "straight", "float32", None, None, None, False)), d.discrete)
             for key, d in designs.items()}
    results = run_monte_carlo(cases, first.config.plant, n, _seed(seed), jobs=jobs, scenario=_scenario(scenario),
                              scheduler=scheduler,
                              vehicle=dataclasses.replace(first.config.vehicle, model=model))
    return results if isinstance(design, Mapping) else results["design"]
