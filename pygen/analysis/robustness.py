"""Monte Carlo robustness of the generated C controller against payload and cable uncertainty.

One controller, designed for the nominal plant, is flown on sampled plants:
``m_L ~ U(0.1, 0.4)`` kg, ``L ~ U(1.5, 2.5)`` m and ``d ~ U(0.5, 1.5) d_nom``
(with the paper's ``d_nom = 2``: +-50 %). Each sample runs the ``wind``
scenario (the paper's pulses plus Gauss-Markov wind force and velocity sensor
noise) with a fresh seed on the nonlinear plant.

Two verdicts per sample (:data:`STABILITY_RULE`, :data:`TRACKING_RULE`):

**stable** when both

1. the sampled plant's hover linearisation in closed loop with the discrete
   design (``pygen.design.discretise.discrete_loop_poles``: ZOH plant, float64
   controller) has every pole inside the unit circle, and
2. the nonlinear run completes with finite states, load angles below 80 deg,
   velocities below 20 m/s throughout, and the controller never reports
   ``FAULT`` or ``STATE_RESET`` (bounded states);

**tracking** when stable and the true velocity error ``max_i |r_i - v_i|``
stays below 0.1 m/s over the last 5 s of the run (the error is back down by
the end). The wind keeps blowing until the end, so this is also a measure of
wind rejection, not of stability alone.

Each sample also draws the inner loop of a quadrotor: attitude bandwidth ``U(4, 10)`` rad/s,
motor lag ``U(0.01, 0.04)`` s and measurement delay ``U(0, 0.04)`` s (:data:`VEHICLE_RANGES`),
drawn after the plant parameters and seeds, so those are the values they always were. An
``ideal`` campaign (the default, ``vehicle=None``) records them only: the force acts at once.
A ``quadrotor`` campaign (``vehicle`` a quadrotor :class:`VehicleSpec`) flies each sample
through that vehicle with the sample's bandwidth, motor lag and delay (:func:`sample_vehicle`):
the C plant integrates the attitude loop and the motors, the sensor delays the velocity. Its
plant step is ``dt / QUADROTOR_SUBSTEPS`` (5 ms at 10 ms: RK4 at ``h / motor_tau <= 0.5``, the
load angles within 1e-3 deg of 1 ms steps, tests/test_vehicle.py), so the delay is flown
rounded to 5 ms; the linearised check (rule 1) is then the exact sampled loop through the linear
inner loop with that flown delay (:func:`pygen.design.margins.sampled_radius`).

Samples are drawn from ``numpy.random.default_rng(seed)`` in the submitting
process, each with its own scenario seed, and every outcome is stored at its
sample's index, so a seed gives the same samples, outcomes and summary whatever
the number of workers. A ``mujoco`` campaign (``engine="mujoco"``) flies each sample's
plant and quadrotor through MuJoCo instead (:func:`host_sim.mujoco_sim.flight.fly`,
``docs/mujoco.md``; 1 ms steps, the delay rounded to them). The runs go through ``dask.distributed``: a
``LocalCluster`` of ``jobs`` single-threaded worker processes bound to
127.0.0.1 (no dashboard), or an existing cluster given by its scheduler
address. Each worker builds (or loads from the content-hash cache) its own cffi
modules of the generated C. A sample whose run raises is reported as failed
(``McOutcome.failed``, the exception in ``reason``), never dropped. Several
controllers share one campaign and fly the same samples (common random
numbers), so their distributions compare sample by sample.
"""
from __future__ import annotations

import dataclasses
import math
import os
import threading
import time
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from host_sim.mujoco_sim.flight import CSetpoint, MujocoVehicle, fly
from host_sim.mujoco_sim.model import TIMESTEP
from host_sim.plant_fast import nonlinear_plant
from pygen.analysis.cluster import connect_scheduler, local_or_remote_client
from host_sim.scenarios import get_scenario
from host_sim.controllers import CController
from host_sim.simulate import SimulationError, default_substeps, simulate
from pygen.codegen.manifest import Manifest
from pygen.core.errors import ConfigError
from pygen.core.linearise import hover_linearisation, reduce_to_velocity_model
from pygen.core.model import PlantParams
from pygen.core.ss import SS
from pygen.core.config import VehicleSpec
from pygen.design.discretise import discrete_loop_poles
from pygen.design.inner_loop import with_inner_loop
from pygen.design.margins import sampled_radius

if TYPE_CHECKING:  # dask.distributed is imported by run_monte_carlo, not by the readers of this module's constants
    import distributed

__all__ = [
    "RANGES",
    "VEHICLE_RANGES",
    "STABILITY_RULE",
    "TRACKING_RULE",
    "FINAL_WINDOW",
    "ERROR_BOUND",
    "McSample",
    "McOutcome",
    "McResult",
    "QUADROTOR_SUBSTEPS",
    "draw_samples",
    "sample_vehicle",
    "flown_delay",
    "evaluate_run",
    "run_sample",
    "run_monte_carlo",
    "fly_samples",
    "connect_scheduler",
    "percentiles",
]

#: Uniform ranges: absolute for m_L [kg] and L [m], relative to the nominal for d.
RANGES = {"m_L": (0.1, 0.4), "L": (1.5, 2.5), "d_factor": (0.5, 1.5)}
#: Uniform ranges of the quadrotor's inner loop: attitude bandwidth [rad/s], motor lag and
#: measurement delay [s]. Flown by a quadrotor campaign, recorded only by an ideal one.
VEHICLE_RANGES = {"attitude_bandwidth": (4.0, 10.0), "motor_tau": (0.01, 0.04), "delay": (0.0, 0.04)}
#: Seconds to wait for an existing scheduler before ``--scheduler`` is refused.
FINAL_WINDOW = 5.0  # s
ERROR_BOUND = 0.1  # m/s
MAX_ANGLE_DEG = 80.0
MAX_SPEED = 20.0  # m/s
STABILITY_RULE = (
    "hover linearisation of the sampled plant in closed loop with the discrete design has all poles "
    f"inside |z| = 1, and the nonlinear run stays bounded (|load angle| < {MAX_ANGLE_DEG:g} deg, "
    f"|v| < {MAX_SPEED:g} m/s, no FAULT or STATE_RESET status)"
)
#: RK4 steps per controller period of a quadrotor campaign (see the module docstring).
QUADROTOR_SUBSTEPS = 2
TRACKING_RULE = f"stable, and max |r - v| < {ERROR_BOUND:g} m/s over the last {FINAL_WINDOW:g} s of the run"


@dataclass(frozen=True)
class McSample:
    """One Monte Carlo draw: payload mass, cable length, drag, scenario seed and inner-loop values."""
    index: int
    m_L: float
    L: float
    d: float
    seed: int  # scenario seed (wind and noise)
    # the quadrotor's inner loop (VEHICLE_RANGES): flown by a quadrotor campaign, recorded by an ideal one
    attitude_bandwidth: float = math.nan
    motor_tau: float = math.nan
    delay: float = math.nan


@dataclass(frozen=True)
class McOutcome:
    """What one draw did in closed loop: stability, tracking and the run's swing, error and force."""
    sample: McSample
    stable: bool
    tracking: bool
    reason: str  # why not stable / not tracking ("" when tracking)
    max_abs_z: float  # largest closed-loop pole magnitude of the linearised sampled loop
    peak_swing_deg: float  # max over the run of max(|phi_L|, |theta_L|)
    rms_swing_deg: float  # RMS of sqrt(phi_L^2 + theta_L^2)
    final_error: float  # m/s, max |r - v| over the last FINAL_WINDOW s
    rms_error: float  # m/s, RMS over the run of max_i |r_i - v_i|
    peak_force: float  # N
    failed: bool = False  # the run raised (reason says what): counted, never dropped


@dataclass(frozen=True)
class McResult:
    """All outcomes of one Monte Carlo batch, with the seed, workers and scenario that made them."""
    outcomes: tuple[McOutcome, ...]
    seed: int
    jobs: int
    scenario: str
    nominal: PlantParams
    seconds: float  # wall time of the whole batch (all controllers run together)
    vehicle: str = "ideal"  # the vehicle model the samples flew

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.outcomes)

    @property
    def fraction_stable(self) -> float:
        """Fraction of samples whose sampled loop is stable."""
        return sum(o.stable for o in self.outcomes) / self.n

    @property
    def fraction_tracking(self) -> float:
        """Fraction of samples that meet :data:`TRACKING_RULE`."""
        return sum(o.tracking for o in self.outcomes) / self.n

    @property
    def failed(self) -> tuple[McOutcome, ...]:
        """The samples whose run raised (not stable, the exception in ``reason``)."""
        return tuple(o for o in self.outcomes if o.failed)

    def summary(self) -> dict[str, Any]:
        """Fractions, failures and percentiles of the outcomes: the same for any number of workers."""
        return {
            "n": self.n, "fraction_stable": self.fraction_stable, "fraction_tracking": self.fraction_tracking,
            "failed": [o.sample.index for o in self.failed],
            **{f"{k}_pct": percentiles(self.column(k)) for k in
               ("peak_swing_deg", "rms_swing_deg", "final_error", "rms_error", "peak_force", "max_abs_z")},
        }

    def column(self, name: str, stable_only: bool = False) -> np.ndarray:
        """One outcome field (or sample field ``m_L``, ``L``, ``d``) over the samples, as floats."""
        rows = [o for o in self.outcomes if o.stable or not stable_only]
        if name in ("m_L", "L", "d"):
            return np.array([getattr(o.sample, name) for o in rows], float)
        return np.array([getattr(o, name) for o in rows], float)


def draw_samples(n: int, seed: int, nominal: PlantParams, ranges: Mapping[str, tuple[float, float]] | None = None,
                 vehicle_ranges: Mapping[str, tuple[float, float]] | None = None) -> list[McSample]:
    """``n`` plants and scenario seeds from ``default_rng(seed)``, from :data:`RANGES` and
    :data:`VEHICLE_RANGES` (or ``ranges`` and ``vehicle_ranges``, with the same keys)."""
    if n < 1:
        raise ConfigError(f"--mc: need at least 1 sample, got {n}")
    ranges = RANGES if ranges is None else ranges
    vehicle_ranges = VEHICLE_RANGES if vehicle_ranges is None else vehicle_ranges
    rng = np.random.default_rng(seed)
    m_L = rng.uniform(*ranges["m_L"], n)
    L = rng.uniform(*ranges["L"], n)
    d = nominal.d * rng.uniform(*ranges["d_factor"], n)
    seeds = rng.integers(0, 2**31 - 1, n)
    inner = {k: rng.uniform(*vehicle_ranges[k], n) for k in VEHICLE_RANGES}  # after: the above unchanged
    return [McSample(i, float(m_L[i]), float(L[i]), float(d[i]), int(seeds[i]),
                     **{k: float(v[i]) for k, v in inner.items()}) for i in range(n)]


def evaluate_run(sample: McSample, result: Any, max_abs_z: float) -> McOutcome:
    """Apply both rules to one :class:`host_sim.simulate.SimResult` and the linear loop's ``max |z|``."""
    ang = np.abs(result.angles_deg)
    err = np.abs(result.reference - result.velocity).max(axis=1)
    final = err[result.time >= result.time[-1] - FINAL_WINDOW + 0.5 * result.dt]
    reasons = []
    if not max_abs_z < 1.0:
        reasons.append(f"linearised loop |z| = {max_abs_z:.6f}")
    if ang.max() >= MAX_ANGLE_DEG:
        reasons.append(f"load angle {ang.max():.1f} deg")
    if np.abs(result.velocity).max() >= MAX_SPEED:
        reasons.append(f"speed {np.abs(result.velocity).max():.1f} m/s")
    bad = {c: n for c, n in result.status_names.items() if n in ("FAULT", "STATE_RESET")}
    if bad and np.isin(result.status, list(bad)).any():
        reasons.append("status " + "/".join(sorted(bad.values())))
    stable = not reasons
    if final.max() >= ERROR_BOUND:
        reasons.append(f"final error {final.max():.3g} m/s")
    return McOutcome(
        sample=sample,
        stable=stable,
        tracking=not reasons,
        reason="; ".join(reasons),
        max_abs_z=float(max_abs_z),
        peak_swing_deg=float(ang.max()),
        rms_swing_deg=float(np.sqrt(np.mean(np.sum(result.angles_deg**2, axis=1)))),
        final_error=float(final.max()),
        rms_error=float(np.sqrt(np.mean(err**2))),
        peak_force=float(np.linalg.norm(result.force, axis=1).max()),
    )


def sample_vehicle(vehicle: VehicleSpec, sample: McSample) -> VehicleSpec:
    """``vehicle`` with the sample's attitude bandwidth, motor lag and measurement delay."""
    return dataclasses.replace(vehicle, attitude_bandwidth=sample.attitude_bandwidth,
                               motor_tau=sample.motor_tau, delay=sample.delay)


def flown_delay(delay: float, dt: float, substeps: int) -> float:
    """The measurement delay the simulator flies: ``delay`` rounded to the plant step
    (as :func:`host_sim.simulate.sensor_for` does)."""
    h = dt / substeps
    return round(delay / h) * h


@dataclass(frozen=True)
class _Campaign:
    """What every sample of a campaign shares: nominal plant, scenario, vehicle, plant step."""

    nominal: PlantParams
    scenario: Any
    vehicle: VehicleSpec | None  # None: the ideal vehicle
    substeps: int | None  # None: host_sim.simulate.default_substeps
    engine: str = "pygen"  # or "mujoco": the rigid-body quadrotor (vehicle and limits needed)
    limits: Any = None  # the design's LimitsSpec (MuJoCo's rotor thrust)


# Per-process state of a worker: the loaded C controllers and the run setup.
_WORKER: dict[str, Any] = {}


def _init_worker(cases: dict[str, tuple[dict[str, str], Manifest, SS, float]], nominal: PlantParams,
                 scenario: Any, vehicle: VehicleSpec | None = None, substeps: int | None = None) -> None:
    """Load ``cases`` (``name -> (files, manifest, Kd, dt)``) and the campaign into this process."""
    _WORKER.clear()
    _WORKER["cases"] = {
        name: (CController.from_files(files, manifest), Kd, dt)
        for name, (files, manifest, Kd, dt) in cases.items()
    }
    _WORKER["campaign"] = _Campaign(nominal, scenario, vehicle, substeps)


def _linear_check(params: PlantParams, Kd: SS, dt: float, vehicle: VehicleSpec | None, substeps: int) -> float:
    """Largest |z| of the sampled plant's hover linearisation in closed loop with ``Kd``: through
    the vehicle's linear inner loop with the delay flown when there is one."""
    plant = reduce_to_velocity_model(*hover_linearisation(params), params)
    if vehicle is None:
        return float(np.abs(discrete_loop_poles(plant, Kd, dt)).max())
    return sampled_radius(with_inner_loop(plant, vehicle), Kd, dt, flown_delay(vehicle.delay, dt, substeps))


def run_sample(case: str, sample: McSample) -> McOutcome:
    """Fly the worker's controller ``case`` (fresh state) on the sampled plant (and vehicle).

    See :data:`STABILITY_RULE` and :data:`TRACKING_RULE`.
    """

    template, Kd, dt = _WORKER["cases"][case]
    campaign: _Campaign = _WORKER["campaign"]
    ctrl = CController(host=template.host, header=template.header, dt=template.dt)  # new, initialised state
    params = dataclasses.replace(campaign.nominal, m_L=sample.m_L, L=sample.L, d=sample.d)
    scenario = dataclasses.replace(campaign.scenario, seed=sample.seed)
    vehicle = None if campaign.vehicle is None else sample_vehicle(campaign.vehicle, sample)
    substeps = default_substeps(dt) if campaign.substeps is None else campaign.substeps
    if campaign.engine == "mujoco":
        substeps = max(1, round(dt / TIMESTEP))
    max_z = _linear_check(params, Kd, dt, vehicle, substeps)
    try:
        if campaign.engine == "mujoco":
            result = fly(ctrl, CSetpoint(template.host), MujocoVehicle(params, vehicle, campaign.limits), scenario)
        else:
            result = simulate(ctrl, nonlinear_plant(params, vehicle), scenario, substeps=substeps)
    except SimulationError as exc:
        nan = float("nan")
        return McOutcome(sample, False, False, f"diverged ({exc})", max_z, nan, nan, nan, nan, nan)
    return evaluate_run(sample, result, max_z)


def _run_guarded(case: str, sample: McSample) -> McOutcome:
    """:func:`run_sample`, with any exception turned into a failed outcome that says what it was."""
    try:
        return run_sample(case, sample)
    except Exception as exc:  # noqa: BLE001 - reported per sample, not hidden, not fatal to the campaign
        nan = float("nan")
        reason = f"sample failed: {type(exc).__name__}: {exc}"
        return McOutcome(sample, False, False, reason, nan, nan, nan, nan, nan, nan, failed=True)


_INIT_LOCK = threading.Lock()


def _run_batch(key: str, setup: dict[str, Any], campaign: _Campaign,
               batch: list[tuple[str, McSample]]) -> list[tuple[str, int, McOutcome]]:
    """One dask task: load the campaign's controllers once per worker (``key``), fly ``batch``."""
    with _INIT_LOCK:  # an external cluster may run several tasks per worker process at once
        if _WORKER.get("key") != key:
            _init_worker(setup, campaign.nominal, campaign.scenario, campaign.vehicle, campaign.substeps)
            _WORKER["campaign"], _WORKER["key"] = campaign, key
    return [(name, s.index, _run_guarded(name, s)) for name, s in batch]


def _batch_result(fut: distributed.Future, batch: list[tuple[str, McSample]]) -> list[tuple[str, int, McOutcome]]:
    """The batch's outcomes; if the task itself failed (say its worker died in the C), each of its
    samples is reported failed with that reason."""
    try:
        return fut.result()
    except Exception as exc:  # noqa: BLE001 - the samples are reported, the campaign goes on
        nan = float("nan")
        reason = f"sample failed: batch lost ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
        return [(name, s.index, McOutcome(s, False, False, reason, nan, nan, nan, nan, nan, nan, failed=True))
                for name, s in batch]


def _batches(tasks: list[tuple[str, McSample]], workers: int) -> list[list[tuple[str, McSample]]]:
    """About four batches per worker (balance) of at most 250 runs: each task costs dask a few
    ms and a worker's first one the cffi load, each run 10-40 ms."""
    size = max(1, min(250, math.ceil(len(tasks) / (4 * workers))))
    return [tasks[i:i + size] for i in range(0, len(tasks), size)]


def run_monte_carlo(
    cases: Mapping[str, tuple[Any, Any]],
    nominal: PlantParams,
    n: int,
    seed: int,
    jobs: int | None = None,
    scenario: Any = None,
    progress: Callable[[int, int], None] | None = None,
    scheduler: str | None = None,
    samples: Sequence[McSample] | None = None,
    vehicle: VehicleSpec | None = None,
    substeps: int | None = None,
    engine: str = "pygen",
    limits: Any = None,
) -> dict[str, McResult]:
    """Fly every controller of ``cases`` on the same ``n`` sampled plants and seeds, on dask.

    Parameters
    ----------
    cases : mapping
        ``name -> (code, discrete)``: a :class:`pygen.codegen.render.GeneratedCode`
        and the :class:`pygen.design.discretise.DiscreteController` it was generated
        from (``design.discrete``, for the linearised check).
    nominal : PlantParams
        The plant the controllers were designed for; ``d`` scales the damping range.
    n, seed : int
        Samples per controller and the seed they are drawn from.
    jobs : int, optional
        Worker processes of the LocalCluster (default: the machine's cores); ignored
        with ``scheduler``.
    scenario : Scenario, optional
        Default: the built-in ``wind`` scenario; its seed is replaced per sample.
    progress : callable, optional
        ``progress(done, total)`` as batches finish (``total = n * len(cases)``).
    scheduler : str, optional
        Address of an existing dask scheduler (``tcp://host:8786``); its workers must
        import this pygen. Unreachable: :class:`ConfigError`.
    samples : sequence of McSample, optional
        Fly these instead of ``draw_samples(n, seed, nominal)`` (``n`` is then ignored).
    vehicle : VehicleSpec, optional
        A ``quadrotor``: every sample flies it with its own attitude bandwidth, motor
        lag and delay (:func:`sample_vehicle`). Default (or ``ideal``): the force acts at once.
    substeps : int, optional
        RK4 steps per controller period; default :data:`QUADROTOR_SUBSTEPS` with a
        quadrotor, :func:`host_sim.simulate.default_substeps` (1 ms) without.
    engine : {"pygen", "mujoco"}
        ``mujoco``: fly the quadrotor ``vehicle`` (required) through MuJoCo, with the
        design's ``limits`` (:class:`pygen.core.config.LimitsSpec`, required).

    Returns
    -------
    dict
        ``name -> McResult``, samples in draw order whatever the number of workers.
    """
    jobs = (os.cpu_count() or 1) if jobs is None else jobs
    if jobs < 1:
        raise ConfigError(f"--jobs: need at least 1 worker, got {jobs}")
    scenario = scenario or get_scenario("wind")
    if vehicle is not None and vehicle.model == "ideal":
        vehicle = None
    if substeps is None and vehicle is not None:
        substeps = QUADROTOR_SUBSTEPS
    if substeps is not None and substeps < 1:
        raise ConfigError(f"Monte Carlo substeps: need at least 1, got {substeps}")
    if engine == "mujoco" and (vehicle is None or limits is None):
        raise ConfigError("a MuJoCo Monte Carlo needs a quadrotor vehicle and the design's limits")
    campaign = _Campaign(nominal=nominal, scenario=scenario, vehicle=vehicle, substeps=substeps, engine=engine,
                         limits=limits)
    samples = list(samples) if samples is not None else draw_samples(n, seed, nominal)
    start = time.perf_counter()
    setup = {name: (dict(code.files), code.manifest, discrete.sys, float(discrete.dt))
             for name, (code, discrete) in cases.items()}
    tasks = [(name, s) for name in cases for s in samples]
    outcomes: dict[str, list[McOutcome | None]] = {name: [None] * len(samples) for name in cases}
    position = {s.index: i for i, s in enumerate(samples)}
    total, done = len(tasks), 0
    if progress:
        progress(0, total)
    with local_or_remote_client(jobs, scheduler) as (client, workers):
        [shared] = client.scatter([setup], broadcast=True, hash=False)
        key = uuid.uuid4().hex
        futures = {client.submit(_run_batch, key, shared, campaign, batch, pure=False): batch
                   for batch in _batches(tasks, workers)}
        from distributed import as_completed

        for fut in as_completed(futures, loop=client.loop):
            for name, index, outcome in _batch_result(fut, futures[fut]):
                outcomes[name][position[index]] = outcome
                done += 1
            if progress:
                progress(done, total)
    seconds = time.perf_counter() - start
    return {
        name: McResult(outcomes=tuple(outs), seed=seed, jobs=workers, scenario=scenario.name,  # type: ignore[arg-type]
                       nominal=nominal, seconds=seconds,
                       vehicle="ideal" if vehicle is None else ("mujoco" if engine == "mujoco" else vehicle.model))
        for name, outs in outcomes.items()
    }


def fly_samples(code: Any, discrete: Any, nominal: PlantParams, samples: Sequence[McSample],
                vehicle: VehicleSpec | None = None, scenario: Any = None, seed: int = 0) -> McResult:
    """:func:`run_monte_carlo`'s runs of one controller, in this process (a task that is itself on a
    worker: ``pygen tune`` flies a candidate's campaign inside its evaluation); same outcomes."""
    vehicle = None if vehicle is None or vehicle.model == "ideal" else vehicle
    scenario = scenario or get_scenario("wind")
    start = time.perf_counter()
    campaign = _Campaign(nominal, scenario, vehicle, QUADROTOR_SUBSTEPS if vehicle is not None else None)
    with _INIT_LOCK:  # the worker's state is this campaign's until it is done
        saved = dict(_WORKER)
        try:
            _init_worker({"c": (dict(code.files), code.manifest, discrete.sys, float(discrete.dt))}, nominal, scenario,
                         vehicle, campaign.substeps)
            outcomes = tuple(_run_guarded("c", s) for s in samples)
        finally:
            _WORKER.clear()
            _WORKER.update(saved)
    return McResult(outcomes=outcomes, seed=seed, jobs=1, scenario=scenario.name, nominal=nominal,
                    seconds=time.perf_counter() - start, vehicle="ideal" if vehicle is None else vehicle.model)


def percentiles(values: np.ndarray, q: tuple[float, ...] = (5, 50, 95, 100)) -> tuple[float, ...]:
    """Percentiles of the finite ``values`` (``nan`` for none)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return tuple(float("nan") for _ in q)
    return tuple(float(x) for x in np.percentile(v, q))
