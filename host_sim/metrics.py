"""Time-domain metrics of a closed-loop run (paper Section IV-B) and run-to-run deviation.

Definitions (all on the controller-period samples of :class:`SimResult`):

- load angles: peak = the signed value of largest magnitude (deg) and its time; RMS over the run;
- per reference pulse: overshoot = max over the pulse of ``sign(A) (v - A)`` in m/s
  (negative: the reference was never reached); 2 % settling time = time after the
  rising edge from which ``|v - A| <= 0.02 |A|`` holds until the falling edge
  (``None`` when it never settles within the pulse);
- per axis: peak ``|F_i - trim_i|`` (N) and the largest and final ``|r - v|``;
- peak force = largest ``|F|`` (N, Euclidean norm, trim included);
- status counts: periods per controller status (e.g. saturated), by name;
- :func:`deviation`: the largest velocity and load-angle difference between two runs.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from pygen.core.jsonfile import json_finite
from pygen.core.model import PlantParams, hover_force

from host_sim.scenarios import AXES
from host_sim.simulate import SimResult, SimulationError

__all__ = [
    "SETTLING_BAND",
    "AngleStats",
    "PulseStats",
    "AxisStats",
    "Deviation",
    "Metrics",
    "compute_metrics",
    "deviation",
    "metrics_to_dict",
    "format_metrics",
]

SETTLING_BAND = 0.02


@dataclass(frozen=True)
class AngleStats:
    """Peak and RMS of one load angle over a run."""

    name: str
    peak_deg: float  # signed value of the largest |angle|
    peak_time: float  # s
    rms_deg: float


@dataclass(frozen=True)
class PulseStats:
    """Overshoot and 2 % settling of the velocity over one reference pulse."""

    axis: str
    amplitude: float  # m/s
    start: float  # s, rising edge
    overshoot: float  # m/s above the reference (in the reference's direction)
    peak_time: float  # s, absolute
    settling_time: float | None  # s after the rising edge, 2 % band


@dataclass(frozen=True)
class AxisStats:
    """Force and tracking-error extremes of one axis."""

    axis: str
    peak_force_dev: float  # N, max |F - trim|
    max_error: float  # m/s, max |r - v|
    final_error: float  # m/s, |r - v| at the last sample


@dataclass(frozen=True)
class Deviation:
    """Largest difference between two runs of the same scenario and plant."""

    against: str
    max_dv: float  # m/s
    max_dangle_deg: float


@dataclass(frozen=True)
class Metrics:
    """Every metric of one run (see the module docstring), with what the run was."""

    scenario: str
    controller: str
    plant: str
    dt: float
    substeps: int
    duration: float
    angles: tuple[AngleStats, AngleStats]
    pulses: tuple[PulseStats, ...]
    axes: tuple[AxisStats, AxisStats, AxisStats]
    peak_force: float  # N, max |F|
    peak_force_time: float
    status_counts: dict[str, int]
    deviation: Deviation | None = None
    sim_seconds: float = 0.0


def _pulse_stats(result: SimResult, axis: int, amplitude: float, start: float, width: float) -> PulseStats:
    t = result.time
    window = (t >= start - 1e-6 * result.dt) & (t < start + width - 1e-6 * result.dt)
    idx = np.nonzero(window)[0]
    if len(idx) == 0:
        raise SimulationError(f"pulse at {start:g} s on {AXES[axis]} lies outside the run")
    v = result.velocity[idx, axis]
    sign = 1.0 if amplitude >= 0 else -1.0
    excess = sign * (v - amplitude)
    k_peak = int(np.argmax(excess))
    outside = np.nonzero(np.abs(v - amplitude) > SETTLING_BAND * abs(amplitude))[0]
    if len(outside) == 0:
        settling: float | None = 0.0
    elif outside[-1] == len(idx) - 1:
        settling = None
    else:
        settling = float(t[idx[outside[-1] + 1]] - t[idx[0]])
    return PulseStats(
        axis=AXES[axis],
        amplitude=float(amplitude),
        start=float(start),
        overshoot=float(excess[k_peak]),
        peak_time=float(t[idx[k_peak]]),
        settling_time=settling,
    )


def compute_metrics(
    result: SimResult, params: PlantParams | None = None, deviation: Deviation | None = None
) -> Metrics:
    """Metrics of ``result``.

    Parameters
    ----------
    result : host_sim.simulate.SimResult
    params : pygen.core.model.PlantParams, optional
        Gives the hover trim (default: the paper's values).
    deviation : Deviation, optional
        Carried into the result (see :func:`deviation`).

    Returns
    -------
    Metrics

    Raises
    ------
    SimulationError
        A reference pulse lies outside the run.
    """
    trim = hover_force(params or PlantParams())
    t = result.time
    ang = result.angles_deg
    angles = []
    for j, name in enumerate(("phi_L", "theta_L")):
        k = int(np.argmax(np.abs(ang[:, j])))
        angles.append(
            AngleStats(name=name, peak_deg=float(ang[k, j]), peak_time=float(t[k]),
                       rms_deg=float(np.sqrt(np.mean(ang[:, j] ** 2))))
        )
    pulses = tuple(
        _pulse_stats(result, p.axis, p.amplitude, p.start, p.width) for p in result.scenario.pulses
    )
    err = np.abs(result.reference - result.velocity)
    axes = tuple(
        AxisStats(
            axis=AXES[i],
            peak_force_dev=float(np.max(np.abs(result.force[:, i] - trim[i]))),
            max_error=float(np.max(err[:, i])),
            final_error=float(err[-1, i]),
        )
        for i in range(3)
    )
    norm = np.linalg.norm(result.force, axis=1)
    k_f = int(np.argmax(norm))
    counts: dict[str, int] = {}
    if result.status is not None:
        codes, n_codes = np.unique(result.status, return_counts=True)
        for code, count in zip(codes.tolist(), n_codes.tolist()):
            counts[result.status_names.get(int(code), str(code))] = int(count)
    return Metrics(
        scenario=result.scenario.name,
        controller=result.controller,
        plant=result.plant,
        dt=result.dt,
        substeps=result.substeps,
        duration=float(len(t) * result.dt),
        angles=(angles[0], angles[1]),
        pulses=pulses,
        axes=axes,  # type: ignore[arg-type]
        peak_force=float(norm[k_f]),
        peak_force_time=float(t[k_f]),
        status_counts=counts,
        deviation=deviation,
        sim_seconds=result.seconds,
    )


def deviation(result: SimResult, other: SimResult) -> Deviation:
    """Largest ``|dv|`` (m/s, any axis) and ``|d angle|`` (deg) between two runs.

    Parameters
    ----------
    result, other : host_sim.simulate.SimResult
        Runs over the same periods.

    Returns
    -------
    Deviation

    Raises
    ------
    SimulationError
        The runs do not cover the same periods.
    """
    if result.state.shape != other.state.shape or not np.array_equal(result.time, other.time):
        raise SimulationError("deviation: the two runs do not cover the same periods")
    dv = float(np.max(np.abs(result.velocity - other.velocity)))
    da = float(np.max(np.abs(result.angles_deg - other.angles_deg)))
    return Deviation(against=other.controller, max_dv=dv, max_dangle_deg=da)


def metrics_to_dict(m: Metrics) -> dict[str, Any]:
    """``m`` as plain JSON-able data (a dict; non-finite numbers become ``None``)."""
    return json_finite(asdict(m))


def _fmt(v: float | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def format_metrics(m: Metrics) -> str:
    """``m`` as the readable table ``pygen sim`` prints (one string, lines joined)."""
    lines = [
        f"pygen sim: scenario '{m.scenario}', controller {m.controller}, plant {m.plant}, "
        f"dt {m.dt:g} s ({m.substeps} {'MuJoCo' if m.plant == 'mujoco' else 'RK4'} step{'s' if m.substeps > 1 else ''}"
        "/period), "
        f"{m.duration:g} s in {m.sim_seconds:.3f} s",
        "  load angle   peak [deg]   at [s]   rms [deg]",
    ]
    for a in m.angles:
        lines.append(f"  {a.name:<10} {a.peak_deg:11.3f} {a.peak_time:8.3f} {a.rms_deg:11.3f}")
    if m.pulses:
        lines.append("  pulse        ref [m/s]  from [s]  overshoot [m/s]  at [s]  settling 2% [s]")
        for p in m.pulses:
            lines.append(
                f"  v{p.axis:<11} {p.amplitude:9.3g} {p.start:9.3g} {p.overshoot:16.4f} "
                f"{p.peak_time:7.3f} {_fmt(p.settling_time, '16.3f')}"
            )
    lines.append("  axis   peak |F - trim| [N]   max |r - v| [m/s]   final |r - v| [m/s]")
    for a in m.axes:
        lines.append(f"  {a.axis:<6} {a.peak_force_dev:19.4f} {a.max_error:19.4f} {a.final_error:21.3e}")
    lines.append(f"  peak |F|     {m.peak_force:.4f} N at {m.peak_force_time:.3f} s")
    if m.status_counts:
        lines.append("  status       " + ", ".join(f"{k} {v}" for k, v in m.status_counts.items()) + " periods")
    if m.deviation is not None:
        d = m.deviation
        lines.append(
            f"  vs {d.against:<9} max |dv| {d.max_dv:.3e} m/s, max |d angle| {d.max_dangle_deg:.3e} deg"
        )
    return "\n".join(lines)
