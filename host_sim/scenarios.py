"""Closed-loop test scenarios as plain frozen data, and their sampled signals.

A :class:`Scenario` says what happens in a run: velocity reference pulses,
environmental force (seeded random wind, constant force steps), sensor noise
on the measured velocity and a measurement delay. :func:`scenario_signals`
samples it once per controller period into plain arrays, so every controller
and plant sees exactly the same inputs and a run can be split and resumed.

Built-in scenarios (:data:`SCENARIOS`):

``paper``  5 m/s pulses, 15 s wide, rising at 15 s (vz), 20 s (vx), 25 s (vy); 60 s;
           no wind, no noise (paper Section IV-B).
``wind``   ``paper`` plus seeded Gauss-Markov wind force and velocity sensor noise.
``gust``   no reference; a constant 1 N force step in x at 5 s (disturbance rejection).
``saturation`` a 12 m/s pulse in vx (5 s to 35 s) against a constant 8 N head wind: the
           lateral force limit stays active for several seconds (anti-windup).

Axes are NED: a positive vz reference is a descent.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from pygen.core.errors import ConfigError

__all__ = [
    "AXES",
    "Pulse",
    "ForceStep",
    "Wind",
    "Scenario",
    "ScenarioSignals",
    "ScenarioError",
    "SCENARIOS",
    "get_scenario",
    "scaled",
    "scenario_signals",
    "scenario_steps",
    "sensor_noise",
]

AXES = ("x", "y", "z")
Triple = tuple[float, float, float]


class ScenarioError(ConfigError):
    """A scenario name or value is unknown or out of range."""


@dataclass(frozen=True)
class Pulse:
    """Velocity reference pulse on one axis: ``amplitude`` m/s on ``[start, start + width)``."""

    axis: int
    amplitude: float
    start: float
    width: float


@dataclass(frozen=True)
class ForceStep:
    """Constant environmental force ``amplitude`` N on ``axis`` from ``start`` s on."""

    axis: int
    amplitude: float
    start: float


@dataclass(frozen=True)
class Wind:
    """First-order Gauss-Markov wind force per axis [N].

    Sampled per controller period ``dt`` as ``w[k+1] = a w[k] + sqrt(1 - a^2) sigma n[k]``
    with ``a = exp(-dt / tau)`` and ``n`` standard normal, started from its
    stationary distribution; ``mean`` is added.
    """

    sigma: Triple = (0.5, 0.5, 0.2)
    tau: float = 2.0
    mean: Triple = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Scenario:
    """Everything that drives one closed-loop run (times in s)."""

    name: str
    duration: float
    pulses: tuple[Pulse, ...] = ()
    steps: tuple[ForceStep, ...] = ()
    wind: Wind | None = None
    noise_sigma: float = 0.0  # velocity sensor noise [m/s], per axis, white per period
    delay_periods: int = 0  # measurement delay in whole controller periods
    seed: int = 0


@dataclass(frozen=True)
class ScenarioSignals:
    """A scenario sampled at the controller period: row ``k`` holds time ``k dt``.

    ``reference`` [m/s], ``f_env`` [N] (held over the period) and ``noise`` [m/s]
    are ``(n, 3)`` float64 arrays.
    """

    dt: float
    time: np.ndarray
    reference: np.ndarray
    f_env: np.ndarray
    noise: np.ndarray
    delay_periods: int = 0

    @property
    def n(self) -> int:
        """Number of controller periods."""
        return len(self.time)


_PAPER_PULSES = (
    Pulse(axis=2, amplitude=5.0, start=15.0, width=15.0),
    Pulse(axis=0, amplitude=5.0, start=20.0, width=15.0),
    Pulse(axis=1, amplitude=5.0, start=25.0, width=15.0),
)

SCENARIOS: dict[str, Scenario] = {
    "paper": Scenario(name="paper", duration=60.0, pulses=_PAPER_PULSES),
    "wind": Scenario(
        name="wind", duration=60.0, pulses=_PAPER_PULSES, wind=Wind(), noise_sigma=0.02, seed=1
    ),
    "gust": Scenario(name="gust", duration=60.0, steps=(ForceStep(axis=0, amplitude=1.0, start=5.0),)),
    "saturation": Scenario(
        name="saturation", duration=60.0,
        pulses=(Pulse(axis=0, amplitude=12.0, start=5.0, width=30.0),),
        steps=(ForceStep(axis=0, amplitude=-8.0, start=0.0),),
    ),
}


def get_scenario(name: str) -> Scenario:
    """The built-in scenario ``name``.

    Parameters
    ----------
    name : str
        A key of :data:`SCENARIOS`.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        ``name`` is not a built-in scenario.
    """
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ScenarioError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}") from None


def scaled(scenario: Scenario, factor: float, name: str | None = None) -> Scenario:
    """A copy with every pulse amplitude multiplied by ``factor`` (small-signal runs).

    Parameters
    ----------
    scenario : Scenario
    factor : float
    name : str, optional
        The copy's name (default ``"<name>x<factor>"``).

    Returns
    -------
    Scenario
    """
    pulses = tuple(dataclasses.replace(p, amplitude=p.amplitude * factor) for p in scenario.pulses)
    return dataclasses.replace(scenario, pulses=pulses, name=name or f"{scenario.name}x{factor:g}")


def _validate(s: Scenario, dt: float) -> None:
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ScenarioError(f"dt: must be a positive number of seconds, got {dt!r}")
    if not (math.isfinite(s.duration) and s.duration >= dt):
        raise ScenarioError(f"scenario {s.name!r}: duration {s.duration!r} s is shorter than dt {dt:g} s")
    for p in s.pulses:
        if p.axis not in (0, 1, 2) or not p.width > 0:
            raise ScenarioError(f"scenario {s.name!r}: bad pulse {p}")
    for f in s.steps:
        if f.axis not in (0, 1, 2):
            raise ScenarioError(f"scenario {s.name!r}: bad force step {f}")
    if s.wind is not None and (not s.wind.tau > 0 or min(s.wind.sigma) < 0):
        raise ScenarioError(f"scenario {s.name!r}: wind needs tau > 0 and sigma >= 0")
    if s.noise_sigma < 0 or s.delay_periods < 0 or int(s.delay_periods) != s.delay_periods:
        raise ScenarioError(f"scenario {s.name!r}: noise_sigma >= 0 and a whole delay_periods >= 0 needed")


def _on(time: np.ndarray, start: float, dt: float) -> np.ndarray:
    # an edge at t belongs to the period that starts at t, despite k * dt rounding
    return time >= start - 1e-6 * dt


def scenario_steps(scenario: Scenario, dt: float) -> int:
    """Controller periods of ``scenario`` at ``dt`` (the rows of :func:`scenario_signals`), without sampling it.

    Raises
    ------
    ScenarioError
        A non-positive ``dt``, a duration shorter than ``dt`` or a value out of range.
    """
    _validate(scenario, dt)
    return int(math.floor(scenario.duration / dt + 1e-9))


def scenario_signals(scenario: Scenario, dt: float) -> ScenarioSignals:
    """Sample ``scenario`` once per controller period ``dt``.

    The random streams (wind, noise) come from ``numpy.random.SeedSequence(seed)``
    spawned into independent children, so the same seed and ``dt`` always give the
    same arrays and different seeds different ones.

    Parameters
    ----------
    scenario : Scenario
    dt : float
        Controller period [s].

    Returns
    -------
    ScenarioSignals

    Raises
    ------
    ScenarioError
        A non-positive ``dt``, a duration shorter than ``dt`` or a value out of range.
    """
    n = scenario_steps(scenario, dt)
    time = np.arange(n) * dt
    ref = np.zeros((n, 3))
    for p in scenario.pulses:
        ref[:, p.axis] += p.amplitude * (_on(time, p.start, dt) & ~_on(time, p.start + p.width, dt))
    f_env = np.zeros((n, 3))
    for f in scenario.steps:
        f_env[:, f.axis] += f.amplitude * _on(time, f.start, dt)
    wind_seq, noise_seq = np.random.SeedSequence(scenario.seed).spawn(2)
    if scenario.wind is not None:
        w = scenario.wind
        a = math.exp(-dt / w.tau)
        sigma = np.asarray(w.sigma, dtype=float)
        draws = np.random.default_rng(wind_seq).standard_normal((n, 3))
        # w[0] from the stationary distribution, then w[k] = a w[k-1] + gain n[k]
        drive = math.sqrt(1.0 - a * a) * sigma * draws
        drive[0] = sigma * draws[0]
        wind = lfilter([1.0], [1.0, -a], drive, axis=0)
        f_env += wind + np.asarray(w.mean, dtype=float)
    noise = np.zeros((n, 3))
    if scenario.noise_sigma > 0:
        noise = scenario.noise_sigma * np.random.default_rng(noise_seq).standard_normal((n, 3))
    return ScenarioSignals(
        dt=float(dt), time=time, reference=ref, f_env=f_env, noise=noise,
        delay_periods=int(scenario.delay_periods),
    )


def sensor_noise(scenario: Scenario, samples: int, sigma: float) -> np.ndarray:
    """White noise of a vehicle's velocity sensor: ``(samples, 3)``, standard deviation ``sigma`` [m/s].

    Drawn from a third child of ``numpy.random.SeedSequence(scenario.seed)`` (the
    wind and the scenario's own noise are the first two, unchanged), so it is
    reproducible, independent of them, and sample ``j`` is the same however long
    the run.

    Parameters
    ----------
    scenario : Scenario
    samples : int
        Number of sensor samples.
    sigma : float

    Returns
    -------
    numpy.ndarray
    """
    child = np.random.SeedSequence(scenario.seed).spawn(3)[2]
    return sigma * np.random.default_rng(child).standard_normal((int(samples), 3))
