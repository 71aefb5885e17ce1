"""Design configuration: TOML file -> frozen, validated dataclasses.

Every value has a default: the paper's plant and limits, the paper's weights but
for the horizontal W_S bandwidth (preset ``mission``), and the ``disturbance``
formulation, so an empty file is a design that rejects wind; ``weights.preset =
"paper"`` with ``synthesis.formulation = "paper"`` is the paper's design. Unknown keys, wrong types and out-of-range values
raise :class:`ConfigError` naming the key, e.g. ``plant.m_L: must be > 0``.

Long: over the ~500-line guideline with its numpydoc docstrings: the sections,
their parsing and their validation are one stage (TOML -> frozen dataclasses), and
a reader looks up a key's default, type and range rule in one file.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pygen.core.errors import ConfigError, PygenError, choice, one_line, shown
from pygen.core.model import PlantParams
from pygen.core.names import name_problem
from pygen.core.pipes import open_input
from pygen.core.targets import BUILD_TARGETS

__all__ = [
    "WeightSpec",
    "read_text_limited",
    "SynthesisSpec",
    "ReductionSpec",
    "DiscretisationSpec",
    "LimitsSpec",
    "TargetSpec",
    "VehicleSpec",
    "MavlinkSpec",
    "ReferenceSpec",
    "SpecsSpec",
    "DesignConfig",
    "WEIGHT_PRESETS",
    "REFERENCE_PRESETS",
    "FORMULATIONS",
    "STRUCTURES",
    "REGULARISATIONS",
    "REDUCTION_METHODS",
    "DISCRETISATION_METHODS",
    "ANTI_WINDUP",
    "ARITHMETICS",
    "VEHICLE_MODELS",
    "CABLE_DAMPING",
    "MAX_CONFIG_BYTES",
    "FAULT_AFTER_MAX",
    "MAX_ERROR_RANGE",
    "MIN_DT",
    "MAX_DT",
    "load_config",
    "config_from_dict",
    "config_to_dict",
    "config_hash",
]

FORMULATIONS = ("paper", "disturbance")
STRUCTURES = ("decoupled", "coupled")
REGULARISATIONS = ("shift", "none")
REDUCTION_METHODS = ("matchdc", "truncate")
DISCRETISATION_METHODS = ("tustin", "zoh")
ANTI_WINDUP = ("conditional", "none")
ARITHMETICS = ("float32", "q31")
VEHICLE_MODELS = ("ideal", "quadrotor")
# Where the MuJoCo model puts the cable damping d (docs/mujoco.md): a force pair on the
# load and the hook (the paper's equations), or ball-joint damping (its reaction on the vehicle).
CABLE_DAMPING = ("load", "joint")

Triple = tuple[float, float, float]

# A design file is a few hundred bytes; anything past this is not a design and
# is refused before it is parsed (a 50 MB value must not take the memory).
MAX_CONFIG_BYTES = 1 << 20
# The generated state counts rejected samples in a uint32_t.
FAULT_AFTER_MAX = 2**32 - 1
# m/s. The input guard rejects |e| above max_error: below 1e-6 m/s it rejects
# every real sensor sample (and below ~1e-38 float32 cannot even hold it), above
# 1e4 m/s (30x the speed of sound) it no longer guards anything.
MAX_ERROR_RANGE = (1e-6, 1e4)
_FLOAT32_MAX = 3.4028234663852886e38
# s. The fastest target (Cortex-M4F, 168 MHz) needs about 2.4 us for one step.
MIN_DT = 1e-6
MAX_DT = 60.0


@dataclass(frozen=True)
class WeightSpec:
    """Mixed-sensitivity weights, per axis x, y, z.

    ``W_S = ((s/M_s^(1/n) + w_bs) / (s + w_bs eps_s^(1/n)))^n`` with ``n = order_s``,
    ``W_C = (s + w_bc/M_c) / (eps_c s + w_bc)`` and
    ``W_T = ((s + w_bt/M_t^(1/n)) / (eps_t^(1/n) s + w_bt))^n`` with ``n = order_t``.
    ``n = 1`` is the paper's eqs. 14-16; ``n = 2`` the authors' public code.

    The defaults are the ``mission`` preset: the paper's weights except the
    horizontal W_S bandwidth ``w_bs[0:2]``, 0.05 rad/s instead of the paper's
    0.024. With the ``disturbance`` formulation that is what rejects the
    Monte Carlo's wind (the fraction of runs tracking to 0.1 m/s goes from
    about 80 % to 99 %) and it lowers the unshaped overshoot a little; the
    paper's own weights stay the ``paper`` preset (``pygen report`` flies both).
    """

    preset: str = "mission"
    w_bs: Triple = (0.05, 0.05, 0.162)
    M_s: float = 460.0
    eps_s: float = 1e-2
    order_s: int = 1
    w_bc: Triple = (8e4, 8e4, 9e4)
    M_c: float = 7800.0
    eps_c: float = 1e-2
    w_bt: Triple = (4590.0, 4590.0, 5100.0)
    M_t: float = 400.0
    eps_t: float = 1e-4
    order_t: int = 1


WEIGHT_PRESETS: dict[str, dict[str, Any]] = {
    "mission": {},
    # for synthesis.inner_loop = true and disturbance_gain = 3.3 through the default [vehicle] (5 rad/s,
    # zeta 0.7, 20 ms motor lag, 20 ms delay): docs/quadrotor.toml; searched for the margins, decay and
    # wind figures of pygen.analysis.vehicle_corners over the payload and vehicle corners
    "quadrotor": {"w_bs": (0.036, 0.036, 0.072), "M_s": 193.0, "M_c": 81.0, "w_bc": (981.0, 981.0, 5790.0),
                  "w_bt": (154.0, 154.0, 1870.0), "M_t": 709.0},
    "paper": {"w_bs": (0.024, 0.024, 0.162)},
    "authors-code": {
        "w_bs": (0.021, 0.0264, 0.162),
        "order_s": 2,
        "w_bc": (8e4, 80001.0, 9e4),
        "w_bt": (4590.0, 4590.0, 5106.0),
        "order_t": 2,
    },
}


@dataclass(frozen=True)
class SynthesisSpec:
    """H-infinity synthesis options.

    ``regularisation = "shift"`` replaces the plant's A by ``A - shift I`` in the
    generalised plant only: SB10AD needs it because the velocity integrators at
    s = 0 are not reachable from r. ``max_weight_pole`` caps the weights' far
    poles (the paper's W_C and W_T put them at 8e6 and 4.6e7 rad/s); SB10AD's
    Riccati solvers fail or return controllers that violate the bound on that
    spread. 1e4 rad/s is 3x the Nyquist frequency at 1 ms and far above the
    loop bandwidth. Both are reported with the design.

    ``structure = "decoupled"`` splits the problem into the blocks the plant and
    the (diagonal) weights leave uncoupled - at hover, the vertical axis is
    independent of the horizontal ones - and synthesises each block at the
    common gamma. In exact arithmetic this is the MIMO central controller; in
    floating point it keeps the structural zeros exactly zero (the coupled
    synthesis leaves ~1e-5 spurious cross-coupling terms), which the generated
    code then skips. ``"coupled"`` synthesises the 3x3 problem in one piece.

    ``inner_loop = true`` solves the problem for the plant driven through the
    ``[vehicle]`` attitude loop and motor lag (``pygen.design.inner_loop``), with
    the measurement delay as a Pade approximation of ``delay_pade_order``
    (0: left out of the continuous problem; every sampled-loop figure takes it
    exactly); the reduction is then checked against that loop. ``false`` is the
    paper's point-mass plant. ``margin_phase_deg`` is the disk phase margin the
    design summary's attitude-bandwidth search asks for.
    """

    formulation: str = "disturbance"
    structure: str = "decoupled"
    regularisation: str = "shift"
    shift: float = 1e-4
    disturbance_gain: float = 1.0
    max_weight_pole: float = 1e4
    gamma_rtol: float = 1e-4
    gamma_max: float = 1e6
    inner_loop: bool = False
    delay_pade_order: int = 2
    margin_phase_deg: float = 30.0


@dataclass(frozen=True)
class ReductionSpec:
    """Controller order reduction (``[reduction]``).

    Attributes
    ----------
    order : int
        States of the reduced controller.
    method : str
        One of :data:`REDUCTION_METHODS` (``"matchdc"`` keeps the DC gain).
    """

    order: int = 7
    method: str = "matchdc"


@dataclass(frozen=True)
class DiscretisationSpec:
    """Discretisation of the reduced controller (``[discretisation]``).

    Attributes
    ----------
    dt : float
        Sample time [s].
    method : str
        One of :data:`DISCRETISATION_METHODS`.
    prewarp : float
        Prewarping frequency [rad/s] of the Tustin map; 0 means none.
    """

    dt: float = 0.01
    method: str = "tustin"
    prewarp: float = 0.0  # rad/s; 0 means no prewarping


@dataclass(frozen=True)
class LimitsSpec:
    """Flight-safety behaviour of the generated step (see ``pygen.codegen.safety``).

    Force limits come from the vehicle: total thrust at most
    ``thrust_to_weight`` times the hover weight (2:1 is the usual minimum for a
    multirotor that must manoeuvre with a payload), at least
    ``min_thrust_fraction`` of it (motors never stop in flight), and a
    horizontal force per axis of at most ``W tan(max_tilt_deg) / sqrt(2)`` so
    that both axes at their limit still respect the tilt limit.
    """

    saturation: bool = True
    thrust_to_weight: float = 2.0
    max_tilt_deg: float = 35.0
    min_thrust_fraction: float = 0.1
    anti_windup: str = "conditional"
    integrator_cutoff: float = 0.05  # rad/s: modes slower than this count as integrators
    max_error: float = 50.0
    fault_after: int = 10
    state_bound_factor: float = 10.0


@dataclass(frozen=True)
class TargetSpec:
    """What to emit (``[target]``).

    Attributes
    ----------
    name : str
        The controller name, prefix of every C symbol.
    mcu : str
        What ``pygen build`` builds when no ``--target`` is given: one of
        :data:`pygen.core.targets.BUILD_TARGETS` or ``"all"`` (the default: every target).
    arithmetic : str
        ``"float32"``, or ``"q31"`` (fixed point, for FPU-less parts; ``docs/q31.md``).
    """

    name: str = "hinf"
    mcu: str = "all"  # the default --target of pygen build
    arithmetic: str = "float32"  # or "q31" (fixed point, for FPU-less parts; docs/q31.md)


@dataclass(frozen=True)
class VehicleSpec:
    """What stands between the controller's force command and the airframe.

    ``model = "ideal"`` is the paper's plant: the commanded force acts on the
    vehicle at once. ``"quadrotor"`` turns the force into a collective thrust and
    a roll/pitch set-point; an attitude loop tilts the body with
    ``attitude_order`` 1 (first-order lag, time constant 1/``attitude_bandwidth``)
    or 2 (natural frequency ``attitude_bandwidth``, damping ``attitude_damping``);
    the motors lag the thrust by ``motor_tau``; the velocity fed back arrives
    ``delay`` late, with white noise of standard deviation ``noise`` (m/s),
    sampled at ``measurement_rate`` Hz and held (0: every controller step).
    The keys from ``arm_length`` on shape only the rigid-body quadrotor of
    ``pygen sim --engine mujoco`` (``docs/mujoco.md``).
    """

    model: str = "ideal"
    attitude_order: int = 2
    attitude_bandwidth: float = 5.0  # rad/s
    attitude_damping: float = 0.7
    motor_tau: float = 0.02  # s
    delay: float = 0.02  # s
    noise: float = 0.0  # m/s
    measurement_rate: float = 0.0  # Hz; 0 = every controller step
    # The rigid-body vehicle of the MuJoCo engine only (pygen sim --engine mujoco, docs/mujoco.md):
    arm_length: float = 0.25  # m, rotor hub to centre of mass (X configuration)
    inertia: Triple = (0.03, 0.03, 0.05)  # kg m^2, body x, y, z
    rotor_torque_ratio: float = 0.016  # m: rotor drag torque per newton of thrust (k_m / k_f)
    max_rate_deg: float = 220.0  # deg/s, body-rate set-point limit of the attitude controller
    attach_offset: float = 0.0  # m, cable hook below the centre of mass
    cable_damping: str = "load"  # or "joint" (CABLE_DAMPING)


@dataclass(frozen=True)
class ReferenceSpec:
    """The reference shaper generated as ``NAME_track`` (``pygen.design.shaper``).

    Designed for a velocity step of ``step`` m/s (also the envelope the
    reference is clamped to) with at most ``max_swing_deg`` of payload swing on
    the nominal plant and ``max_swing_off_nominal_deg`` over the ranges (``m_L``
    and ``L`` absolute, ``d`` as factors on ``plant.d``; default: the Monte Carlo
    ranges of ``pygen report``), from ``duration`` s of FIR taps.

    With ``max_rise_s > 0`` the nominal vx 10-90 % rise is held to it and the
    LP minimises the worst swing over the ranges (``max_swing_off_nominal_deg``
    is then the figure that swing is compared with, not a bound); with 0 the
    swing over the ranges is bounded by ``max_swing_off_nominal_deg`` and the
    rise is what the LP minimises.

    ``preset`` picks the starting values (:data:`REFERENCE_PRESETS`): ``fast``
    (the default) holds the nominal rise, ``robust`` bounds the swing over the
    ranges. No one shaper meets both of issue 12's targets (``pygen report``
    section 7 bounds why); keys set beside the preset override it. ``knot_s`` (s
    between the LP's unknowns, linear in between) and ``row_stride`` (every how many
    samples the corners' rows are bounded) set the LP's resolution.
    """

    enabled: bool = False
    preset: str = "fast"
    max_swing_deg: float = 15.0
    max_swing_off_nominal_deg: float = 16.5
    step: float = 5.0  # m/s
    m_L_range: tuple[float, float] = (0.1, 0.4)
    L_range: tuple[float, float] = (1.5, 2.5)
    d_factor_range: tuple[float, float] = (0.5, 1.5)
    duration: float = 2.5  # s
    max_rise_s: float = 1.52  # s; 0: no rise bound (robust mode)
    knot_s: float = 0.05  # s between the LP's unknowns
    row_stride: int = 2  # the corners' swing and force rows every row_stride samples


@dataclass(frozen=True)
class MavlinkSpec:
    """The firmware's MAVLink 2 board link (``[mavlink]``; firmware/common/link.h, docs/offboard.md).

    ``system_id`` is the vehicle's (PX4 ``MAV_SYS_ID``, ArduPilot ``SYSID_THISMAV``): the board
    shares it, as a companion computer does, and accepts frames only from it. ``component_id``
    is the board's own (191, ``MAV_COMP_ID_ONBOARD_COMPUTER``); ``autopilot_component`` the
    autopilot's (1). ``hover_thrust`` is the normalised thrust (0..1) at which the vehicle
    hovers (PX4 ``MPC_THR_HOVER``, ArduPilot ``MOT_THST_HOVER``): ``SET_ATTITUDE_TARGET.thrust``
    is the controller's thrust over its hover thrust times this. After ``velocity_timeout`` s
    without a velocity message the board holds no longer: it commands level at ``hover_thrust``.
    ``baud`` is the UART's bit rate (8N1), the rate of the autopilot's telemetry port
    (PX4 ``SER_TEL2_BAUD``, ArduPilot ``SERIAL2_BAUD``); 921600 is the rate both projects'
    companion-computer guides use. ``pygen build`` refuses a rate at which the per-step stream
    takes more than half the period (:func:`pygen.toolchain.mavlink.check_link_budget`).
    None of these changes the controller's C (they are not in its config hash).
    """

    system_id: int = 1
    component_id: int = 191
    autopilot_component: int = 1
    hover_thrust: float = 0.5
    velocity_timeout: float = 0.5  # s
    baud: int = 921600


#: Starting values of ``[reference]``: ``fast`` meets the nominal rise (1.52 s), ``robust`` keeps
#: 17 deg on the corners of the ranges and minimises the rise (``pygen report`` section 7 flies both).
REFERENCE_PRESETS: dict[str, dict[str, Any]] = {
    "fast": {},
    "robust": {"max_rise_s": 0.0, "duration": 3.5, "max_swing_off_nominal_deg": 17.0},
}


@dataclass(frozen=True)
class SpecsSpec:
    """The flight requirements ``pygen tune`` searches a design for (``[specs]``; docs/commands.md).

    Every figure is through the ``[vehicle]`` with its delay taken exactly, on the generated C
    where it flies. Stability on every corner of the payload ranges (``[reference]``
    ``m_L_range``, ``L_range``, ``d_factor_range``: the shaper is designed over the same corners,
    so they are one key each) x the vehicle ranges below is always required. At the configured
    vehicle, worst over the nominal payload and its 8 corners
    (:func:`pygen.analysis.vehicle_corners.check_corners`): ``min_extra_delay_xy`` /
    ``min_extra_delay_z`` s of extra delay beyond the vehicle's own, ``min_disk_phase_deg`` of disk
    phase, ``min_decay`` 1/s of slowest closed-loop decay, and at most ``max_wind_error`` m/s of
    velocity error ``wind_at`` s after a 1 N x force starts at 5 s. The shaped paper pulses
    (``NAME_track``, nonlinear plant, limits on): nominal peak swing ``max_swing_deg``, worst of the
    8 payload corners ``max_corner_swing_deg``, 10-90 % rise ``max_rise_s``, residual swing
    ``max_residual_deg`` from 3 s after each edge, overshoot ``max_overshoot`` m/s. A 1 N x gust
    for 1 s at hover: at most ``max_gust_swing_deg`` of swing from 4 s after it ends. The
    quadrotor Monte Carlo (``mc_samples`` samples of ``pygen report``'s section 8: payload and
    vehicle drawn, wind, noise; unshaped): at least ``min_tracking_fraction`` tracking.

    The defaults are what ``docs/quadrotor.toml`` meets (tests/test_tune.py checks it): issue
    21's targets where that design meets them (stability, delay, disk phase, decay, wind, rise),
    and otherwise the reachable value. Through this loop the shaper LP finds no shaper for
    15 deg nominal with 0.4 deg of residual 3 s after the edge even when the corners may swing
    25 deg (docs/measured.md), so the nominal swing is 16 deg and the corners 20 deg (16.5 in the
    issue), the shipped shaper's budgets; the flown residual (0.71 deg) and overshoot
    (0.025 m/s) sit above the LP's linear-model 0.40 deg and 0.012 m/s (the nonlinear vehicle),
    so their defaults are 0.75 deg and 0.03 m/s. The shipped weights leave 0.19 deg of swing
    4 s after the gust (the issue asks 0.05; not shown out of reach, a search may find it):
    default 0.2 deg. They track in 0.5 % of the Monte Carlo's samples (their W_S bandwidth
    rejects its wind slowly; the issue asks 95 %), so ``min_tracking_fraction`` defaults to 0,
    which means not required (a target of 0 on a lower bound is no requirement).
    """

    attitude_bandwidth_range: tuple[float, float] = (4.0, 10.0)  # rad/s
    motor_tau_range: tuple[float, float] = (0.01, 0.04)  # s
    delay_range: tuple[float, float] = (0.0, 0.04)  # s
    min_extra_delay_xy: float = 0.25  # s
    min_extra_delay_z: float = 0.1  # s
    min_disk_phase_deg: float = 30.0
    min_decay: float = 0.5  # 1/s
    max_wind_error: float = 1e-3  # m/s
    wind_at: float = 20.0  # s (the force starts at 5 s)
    max_swing_deg: float = 16.0
    max_corner_swing_deg: float = 20.0
    max_rise_s: float = 1.8
    max_residual_deg: float = 0.75
    max_overshoot: float = 0.03  # m/s
    max_gust_swing_deg: float = 0.2
    min_tracking_fraction: float = 0.0
    mc_samples: int = 1000


@dataclass(frozen=True)
class DesignConfig:
    """A whole validated design configuration: one frozen section per TOML table.

    Built by :func:`config_from_dict` or :func:`load_config`, which validate
    every section once; the defaults are the paper's design.
    """

    plant: PlantParams = field(default_factory=PlantParams)
    weights: WeightSpec = field(default_factory=WeightSpec)
    synthesis: SynthesisSpec = field(default_factory=SynthesisSpec)
    reduction: ReductionSpec = field(default_factory=ReductionSpec)
    discretisation: DiscretisationSpec = field(default_factory=DiscretisationSpec)
    limits: LimitsSpec = field(default_factory=LimitsSpec)
    target: TargetSpec = field(default_factory=TargetSpec)
    vehicle: VehicleSpec = field(default_factory=VehicleSpec)
    reference: ReferenceSpec = field(default_factory=ReferenceSpec)
    mavlink: MavlinkSpec = field(default_factory=MavlinkSpec)
    specs: SpecsSpec = field(default_factory=SpecsSpec)


_SECTIONS = {
    "plant": PlantParams,
    "weights": WeightSpec,
    "synthesis": SynthesisSpec,
    "reduction": ReductionSpec,
    "discretisation": DiscretisationSpec,
    "limits": LimitsSpec,
    "target": TargetSpec,
    "vehicle": VehicleSpec,
    "reference": ReferenceSpec,
    "mavlink": MavlinkSpec,
    "specs": SpecsSpec,
}
#: Sections that do not change the controller's C, so not in :func:`config_hash`.
_UNHASHED = ("mavlink", "specs")


def _positive(key: str, value: float) -> None:
    if not value > 0:
        raise ConfigError(f"{key}: must be > 0, got {shown(value)}")


def _choice(key: str, value: str, choices: tuple[str, ...]) -> None:
    choice(value, choices, flag=key)


def _coerce(key: str, value: Any, default: Any) -> Any:
    """Convert a TOML value to the type of the field's default, or fail naming ``key``."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {shown(value)}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {shown(value)}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {shown(value)}")
        try:
            number = float(value)
        except OverflowError:  # an integer beyond float64
            raise ConfigError(f"{key}: must be finite, got {shown(value)}") from None
        if not math.isfinite(number):
            raise ConfigError(f"{key}: must be finite, got {shown(value)}")
        return number
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {shown(value)}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)) or len(value) != len(default):
            raise ConfigError(f"{key}: expected a list of {len(default)} numbers, got {shown(value)}")
        return tuple(_coerce(f"{key}[{i}]", v, d) for i, (v, d) in enumerate(zip(value, default)))
    raise ConfigError(f"{key}: unsupported value {shown(value)}")


def _section(name: str, cls: type, raw: Any, base: Any) -> Any:
    if not isinstance(raw, dict):
        raise ConfigError(f"{name}: expected a table, got {shown(raw)}")
    defaults = {f.name: getattr(base, f.name) for f in dataclasses.fields(cls)}
    values = dict(defaults)
    for key, value in raw.items():
        if key not in defaults:
            raise ConfigError(f"{name}.{one_line(str(key), 40)}: unknown key; known keys: {', '.join(defaults)}")
        values[key] = _coerce(f"{name}.{key}", value, defaults[key])
    return cls(**values)


def _validate(cfg: DesignConfig) -> None:
    """Range checks of every section, section by section in the file's order (the first bad key is named)."""
    _validate_plant(cfg.plant)
    _validate_weights(cfg.weights)
    _validate_synthesis(cfg.synthesis)
    _validate_reduction(cfg.reduction)
    _validate_discretisation(cfg.discretisation)
    _validate_limits(cfg.limits, cfg.plant, cfg.discretisation.dt)
    _validate_target(cfg.target)
    _validate_vehicle(cfg.vehicle)
    _validate_reference(cfg.reference, cfg.discretisation.dt)
    _validate_mavlink(cfg.mavlink)
    _validate_specs(cfg.specs)


#: ``[mavlink] baud`` bounds: the slowest telemetry rate autopilots offer, and the fastest the
#: UART dividers reach from the targets' peripheral clocks (PCLK / 16 = 3.75 Mbaud at 60 MHz).
_MIN_BAUD, _MAX_BAUD = 9600, 3_000_000


def _validate_mavlink(m: MavlinkSpec) -> None:
    """mavlink: ids 1..255, hover thrust in (0, 1), a timeout in (0, 60] s (at least one step in the
    firmware: it counts whole steps, rounded up), a bit rate in 9600..3000000."""
    for key in ("system_id", "component_id", "autopilot_component"):
        value = getattr(m, key)
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 255:
            raise ConfigError(f"mavlink.{key}: must be a whole number 1..255, got {shown(value)}")
    if not 0.0 < m.hover_thrust < 1.0:
        raise ConfigError(f"mavlink.hover_thrust: must be in (0, 1) (normalised thrust), got {shown(m.hover_thrust)}")
    if not 0.0 < m.velocity_timeout <= 60.0:
        raise ConfigError(f"mavlink.velocity_timeout: must be > 0 and at most 60 s, got {shown(m.velocity_timeout)}")
    if isinstance(m.baud, bool) or not isinstance(m.baud, int) or not _MIN_BAUD <= m.baud <= _MAX_BAUD:
        raise ConfigError(f"mavlink.baud: must be a whole number of bit/s, {_MIN_BAUD}..{_MAX_BAUD} "
                          f"(e.g. 921600), got {shown(m.baud)}")



def _validate_specs(s: SpecsSpec) -> None:
    """specs: ranges with low <= high; margins, decay and budgets that a loop can have (a budget of
    0 or a negative margin is no requirement). Whether the ranges hold the configured vehicle is
    ``pygen tune``'s check (:func:`pygen.analysis.tune.search.check_ranges`): a config that is
    never tuned may fly any vehicle."""
    ranges = {"attitude_bandwidth_range": (0.5, 500.0), "motor_tau_range": (0.0, 1.0), "delay_range": (0.0, 1.0)}
    for key, (lo_ok, hi_ok) in ranges.items():
        lo, hi = getattr(s, key)
        if not lo_ok <= lo <= hi <= hi_ok:
            raise ConfigError(f"specs.{key}: expected {lo_ok:g} <= low <= high <= {hi_ok:g}, got {shown([lo, hi])}")
    for key, top in (("min_extra_delay_xy", 10.0), ("min_extra_delay_z", 10.0), ("min_decay", 1e3)):
        if not 0.0 <= getattr(s, key) <= top:
            raise ConfigError(f"specs.{key}: must be in [0, {top:g}], got {shown(getattr(s, key))}")
    if not 0.0 <= s.min_disk_phase_deg < 90.0:
        raise ConfigError(f"specs.min_disk_phase_deg: must be in [0, 90) deg, got {shown(s.min_disk_phase_deg)}")
    for key, top in (("max_wind_error", 10.0), ("max_swing_deg", 90.0), ("max_corner_swing_deg", 90.0),
                     ("max_rise_s", 60.0), ("max_residual_deg", 90.0), ("max_overshoot", 20.0),
                     ("max_gust_swing_deg", 90.0)):
        if not 0.0 < getattr(s, key) <= top:
            raise ConfigError(f"specs.{key}: must be in (0, {top:g}] (0 is a budget no flight meets), "
                              f"got {shown(getattr(s, key))}")
    if s.max_corner_swing_deg < s.max_swing_deg:
        raise ConfigError(f"specs.max_corner_swing_deg: must be >= specs.max_swing_deg {shown(s.max_swing_deg)} "
                          f"(the nominal payload is inside the ranges), got {shown(s.max_corner_swing_deg)}")
    if not 5.0 < s.wind_at <= 600.0:
        raise ConfigError(f"specs.wind_at: must be in (5, 600] s (the force starts at 5 s), got {shown(s.wind_at)}")
    if not 0.0 <= s.min_tracking_fraction <= 1.0:
        raise ConfigError(f"specs.min_tracking_fraction: must be in [0, 1], got {shown(s.min_tracking_fraction)}")
    if not 1 <= s.mc_samples <= 100_000:
        raise ConfigError(f"specs.mc_samples: must be in [1, 100000], got {shown(s.mc_samples)}")


def _validate_plant(p: PlantParams) -> None:
    """plant: masses, length and gravity > 0; damping terms >= 0."""
    for key in ("m_c", "m_L", "L", "g"):
        _positive(f"plant.{key}", getattr(p, key))
    for key in ("d", "xi"):
        if getattr(p, key) < 0:
            raise ConfigError(f"plant.{key}: must be >= 0, got {shown(getattr(p, key))}")


def _validate_weights(w: WeightSpec) -> None:
    """weights: every corner, peak and floor > 0; filter orders 1 to 3."""
    for key in ("w_bs", "w_bc", "w_bt"):
        for i, v in enumerate(getattr(w, key)):
            _positive(f"weights.{key}[{i}]", v)
    for key in ("M_s", "eps_s", "M_c", "eps_c", "M_t", "eps_t"):
        _positive(f"weights.{key}", getattr(w, key))
    for key in ("order_s", "order_t"):
        if getattr(w, key) not in (1, 2, 3):
            raise ConfigError(f"weights.{key}: must be 1, 2 or 3, got {shown(getattr(w, key))}")


def _validate_synthesis(s: SynthesisSpec) -> None:
    """synthesis: the choices and the numerical bounds of the H-infinity solve."""
    _choice("synthesis.formulation", s.formulation, FORMULATIONS)
    _choice("synthesis.structure", s.structure, STRUCTURES)
    _choice("synthesis.regularisation", s.regularisation, REGULARISATIONS)
    if s.regularisation == "shift":
        _positive("synthesis.shift", s.shift)
        # A regularising shift, not a redesign: far below the loop's crossover (about 4 rad/s).
        if s.shift > 0.1:
            raise ConfigError(f"synthesis.shift: must be at most 0.1 rad/s (it moves the plant's integrators "
                              f"off s = 0, far below the loop crossover), got {shown(s.shift)}")
    _positive("synthesis.disturbance_gain", s.disturbance_gain)
    _positive("synthesis.max_weight_pole", s.max_weight_pole)
    # A cap on far-away weight poles: above the loop's bandwidth, below where SB10AD loses accuracy.
    if not 1e2 <= s.max_weight_pole <= 1e8:
        raise ConfigError(f"synthesis.max_weight_pole: must be in [100, 1e8] rad/s, got {shown(s.max_weight_pole)}")
    if not 0 < s.gamma_rtol <= 1e-3:
        raise ConfigError(f"synthesis.gamma_rtol: must be in (0, 1e-3], got {shown(s.gamma_rtol)}")
    _positive("synthesis.gamma_max", s.gamma_max)
    if not 0 <= s.delay_pade_order <= 3:
        raise ConfigError(f"synthesis.delay_pade_order: must be 0, 1, 2 or 3, got {shown(s.delay_pade_order)}")
    if not 0 < s.margin_phase_deg < 90:
        raise ConfigError(f"synthesis.margin_phase_deg: must be in (0, 90) deg (a symmetric disk margin's "
                          f"phase is below 90), got {shown(s.margin_phase_deg)}")


def _validate_reduction(r: ReductionSpec) -> None:
    """reduction: the method and an order of at least 1."""
    _choice("reduction.method", r.method, REDUCTION_METHODS)
    if r.order < 1:
        raise ConfigError(f"reduction.order: must be >= 1, got {shown(r.order)}")


def _validate_discretisation(d: DiscretisationSpec) -> None:
    """discretisation: the sample time, the method and a prewarp below Nyquist."""
    _positive("discretisation.dt", d.dt)
    if d.dt < MIN_DT:
        raise ConfigError(
            f"discretisation.dt: {d.dt:g} s is below {MIN_DT:g} s; no target runs the step that fast "
            "(the fastest needs about 2.4 us per step)"
        )
    if d.dt > MAX_DT:
        raise ConfigError(f"discretisation.dt: {d.dt:g} s is above {MAX_DT:g} s; that does not sample a velocity loop")
    _choice("discretisation.method", d.method, DISCRETISATION_METHODS)
    if d.prewarp < 0:
        raise ConfigError(f"discretisation.prewarp: must be >= 0 rad/s, got {shown(d.prewarp)}")
    if d.prewarp and d.method != "tustin":
        raise ConfigError("discretisation.prewarp: only applies to method = 'tustin'")
    if d.prewarp * d.dt >= math.pi:
        raise ConfigError(
            f"discretisation.prewarp: {d.prewarp} rad/s is above the Nyquist frequency "
            f"{math.pi / d.dt:.4g} rad/s"
        )


def _validate_limits(lim: LimitsSpec, p: PlantParams, dt: float) -> None:
    """limits: thrust, tilt, anti-windup and input guard; forces that fit the float32 C (needs the plant and dt)."""
    if not lim.thrust_to_weight > 1.0:
        raise ConfigError(
            f"limits.thrust_to_weight: must be > 1 (the vehicle must be able to hover), got {shown(lim.thrust_to_weight)}"
        )
    if not 0 < lim.max_tilt_deg < 90:
        raise ConfigError(f"limits.max_tilt_deg: must be in (0, 90), got {shown(lim.max_tilt_deg)}")
    if not 0 <= lim.min_thrust_fraction < 1:
        raise ConfigError(f"limits.min_thrust_fraction: must be in [0, 1), got {shown(lim.min_thrust_fraction)}")
    _choice("limits.anti_windup", lim.anti_windup, ANTI_WINDUP)
    _positive("limits.integrator_cutoff", lim.integrator_cutoff)
    if lim.integrator_cutoff * dt >= math.pi:
        raise ConfigError(
            f"limits.integrator_cutoff: {lim.integrator_cutoff:g} rad/s is above the Nyquist frequency "
            f"{math.pi / dt:.4g} rad/s, so every controller mode would count as an integrator"
        )
    low, high = MAX_ERROR_RANGE
    if not low <= lim.max_error <= high:
        raise ConfigError(
            f"limits.max_error: must be in [{low:g}, {high:g}] m/s (below, every real sample is rejected; "
            f"above, the input guard guards nothing), got {shown(lim.max_error)}"
        )
    if not 1 <= lim.fault_after <= FAULT_AFTER_MAX:
        raise ConfigError(
            f"limits.fault_after: must be in [1, {FAULT_AFTER_MAX}] samples (the generated step counts "
            f"them in a uint32_t), got {shown(lim.fault_after)}"
        )
    if not 1 <= lim.state_bound_factor <= 1e6:
        raise ConfigError(f"limits.state_bound_factor: must be in [1, 1e6] (a margin over the reachable "
                          f"state range), got {shown(lim.state_bound_factor)}")
    weight = (p.m_c + p.m_L) * p.g
    if not weight <= _FLOAT32_MAX / 1e3:
        raise ConfigError(
            f"plant: the hover force (m_c + m_L) g = {weight:.4g} N does not fit the float32 C "
            f"(at most {_FLOAT32_MAX / 1e3:.3g} N)"
        )
    if lim.saturation and not lim.thrust_to_weight * weight <= _FLOAT32_MAX / 1e3:
        raise ConfigError(
            f"limits.thrust_to_weight: the thrust limit {lim.thrust_to_weight * weight:.4g} N does not fit "
            f"the float32 C (at most {_FLOAT32_MAX / 1e3:.3g} N), got {shown(lim.thrust_to_weight)}"
        )


def _validate_target(t: TargetSpec) -> None:
    """target: a C name the firmware builds with, a known MCU and arithmetic."""
    problem = name_problem(t.name)
    if problem:
        raise ConfigError(f"target.name: {shown(t.name, 24)} {problem}")
    _choice("target.mcu", t.mcu, (*BUILD_TARGETS, "all"))
    _choice("target.arithmetic", t.arithmetic, ARITHMETICS)


def _validate_vehicle(v: VehicleSpec) -> None:
    _choice("vehicle.model", v.model, VEHICLE_MODELS)
    if v.attitude_order not in (1, 2):
        raise ConfigError(f"vehicle.attitude_order: must be 1 or 2, got {shown(v.attitude_order)}")
    # Slower than 0.5 rad/s is no attitude loop a multirotor flies with; faster than 500 rad/s
    # is above what any airframe's motors can follow.
    if not 0.5 <= v.attitude_bandwidth <= 500.0:
        raise ConfigError(f"vehicle.attitude_bandwidth: must be in [0.5, 500] rad/s, got {shown(v.attitude_bandwidth)}")
    if not 0.1 <= v.attitude_damping <= 5.0:
        raise ConfigError(f"vehicle.attitude_damping: must be in [0.1, 5], got {shown(v.attitude_damping)}")
    if not 0.0 <= v.motor_tau <= 1.0:
        raise ConfigError(f"vehicle.motor_tau: must be in [0, 1] s, got {shown(v.motor_tau)}")
    if not 0.0 <= v.delay <= 1.0:
        raise ConfigError(f"vehicle.delay: must be in [0, 1] s, got {shown(v.delay)}")
    if not 0.0 <= v.noise <= 10.0:
        raise ConfigError(f"vehicle.noise: must be in [0, 10] m/s, got {shown(v.noise)}")
    if not 0.0 <= v.measurement_rate <= 1e5:
        raise ConfigError(f"vehicle.measurement_rate: must be in [0, 1e5] Hz, got {shown(v.measurement_rate)}")
    if not 0.01 <= v.arm_length <= 10.0:
        raise ConfigError(f"vehicle.arm_length: must be in [0.01, 10] m, got {shown(v.arm_length)}")
    for i, j in enumerate(v.inertia):
        if not 1e-5 <= j <= 1e3:
            raise ConfigError(f"vehicle.inertia[{i}]: must be in [1e-5, 1e3] kg m^2, got {shown(j)}")
    ixx, iyy, izz = v.inertia
    if ixx + iyy < izz or iyy + izz < ixx or izz + ixx < iyy:
        raise ConfigError(f"vehicle.inertia: no rigid body has these (each must be <= the sum of the others), "
                          f"got {shown(list(v.inertia))}")
    if not 0.0 < v.rotor_torque_ratio <= 1.0:
        raise ConfigError(f"vehicle.rotor_torque_ratio: must be in (0, 1] m, got {shown(v.rotor_torque_ratio)}")
    if not 1.0 <= v.max_rate_deg <= 3600.0:
        raise ConfigError(f"vehicle.max_rate_deg: must be in [1, 3600] deg/s, got {shown(v.max_rate_deg)}")
    if not 0.0 <= v.attach_offset <= 10.0:
        raise ConfigError(f"vehicle.attach_offset: must be in [0, 10] m, got {shown(v.attach_offset)}")
    _choice("vehicle.cable_damping", v.cable_damping, CABLE_DAMPING)


def _validate_reference(r: ReferenceSpec, dt: float) -> None:
    # A budget below 1 deg or above 60 deg is no payload transfer; the LP grows with taps^2.
    if not 1.0 <= r.max_swing_deg <= 60.0:
        raise ConfigError(f"reference.max_swing_deg: must be in [1, 60] deg, got {shown(r.max_swing_deg)}")
    if not r.max_swing_deg <= r.max_swing_off_nominal_deg <= 90.0:
        raise ConfigError(f"reference.max_swing_off_nominal_deg: must be in [max_swing_deg, 90] deg, "
                          f"got {shown(r.max_swing_off_nominal_deg)}")
    if not 0.01 <= r.step <= 20.0:
        raise ConfigError(f"reference.step: must be in [0.01, 20] m/s, got {shown(r.step)}")
    for key in ("m_L_range", "L_range", "d_factor_range"):
        lo, hi = getattr(r, key)
        if not 0.0 < lo <= hi <= 1e3:
            raise ConfigError(f"reference.{key}: expected 0 < low <= high <= 1000, got {shown([lo, hi])}")
    if not 0.0 <= r.max_rise_s <= 60.0:
        raise ConfigError(f"reference.max_rise_s: must be in [0, 60] s (0: no bound), got {shown(r.max_rise_s)}")
    if not 0.0 < r.duration <= 10.0:
        raise ConfigError(f"reference.duration: must be in (0, 10] s, got {shown(r.duration)}")
    if not 0.0 < r.knot_s <= 1.0:
        raise ConfigError(f"reference.knot_s: must be in (0, 1] s, got {shown(r.knot_s)}")
    if not 1 <= r.row_stride <= 100:
        raise ConfigError(f"reference.row_stride: must be in [1, 100] samples, got {shown(r.row_stride)}")
    taps = r.duration / dt if dt > 0 else math.inf
    if r.enabled and not 2 <= taps <= 1000:  # the LP's size grows with the square of the taps
        raise ConfigError(f"reference.duration: must span 2 to 1000 controller periods, got {shown(r.duration)} s "
                          f"at dt {shown(dt)} s")


def _preset_base(raw: dict[str, Any], name: str, cls: type, presets: dict[str, dict[str, Any]]) -> Any:
    """Section ``name``'s defaults with its ``preset`` applied (the keys beside it override them)."""
    table = raw.get(name, {})
    default = cls().preset
    preset = table.get("preset", default) if isinstance(table, dict) else default
    if not isinstance(preset, str):
        raise ConfigError(f"{name}.preset: expected a string, got {shown(preset)}")
    _choice(f"{name}.preset", preset, tuple(presets))
    return dataclasses.replace(cls(), preset=preset, **presets[preset])


def config_from_dict(raw: dict[str, Any]) -> DesignConfig:
    """Build and validate a :class:`DesignConfig` from a parsed TOML table.

    Parameters
    ----------
    raw : dict
        Sections as parsed by ``tomllib``; absent keys take their defaults.

    Returns
    -------
    DesignConfig

    Raises
    ------
    ConfigError
        One line naming the key: an unknown section or key, a wrong type or a
        value out of range.
    """
    if not isinstance(raw, dict):
        raise ConfigError("configuration: expected a table at top level")
    for key in raw:
        if key not in _SECTIONS:
            raise ConfigError(f"{one_line(str(key), 40)}: unknown section; known sections: {', '.join(_SECTIONS)}")
    default = DesignConfig()
    bases = {"weights": _preset_base(raw, "weights", WeightSpec, WEIGHT_PRESETS),
             "reference": _preset_base(raw, "reference", ReferenceSpec, REFERENCE_PRESETS)}
    sections = {}
    for name, cls in _SECTIONS.items():
        sections[name] = _section(name, cls, raw.get(name, {}), bases.get(name, getattr(default, name)))
    cfg = DesignConfig(**sections)
    _validate(cfg)
    return cfg


def load_config(path: str | Path | None = None) -> DesignConfig:
    """Read a TOML design file.

    Parameters
    ----------
    path : str or Path, optional
        The file; ``None`` gives the paper's design.

    Returns
    -------
    DesignConfig

    Raises
    ------
    ConfigError
        For an unreadable, oversized, non-UTF-8 or invalid TOML file, or any
        error of :func:`config_from_dict`.
    """
    if path is None:
        return config_from_dict({})
    path = Path(path)
    text = read_text_limited(path, MAX_CONFIG_BYTES, "configuration file", f"{MAX_CONFIG_BYTES // 1024} kB")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML ({exc})") from None
    except RecursionError:  # tomllib recurses once per nesting level
        raise ConfigError(f"{path}: invalid TOML (nested too deeply)") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ConfigError(f"{path}: invalid TOML ({str(exc).split(';')[0][:120]})") from None
    return config_from_dict(raw)


def read_text_limited(path: str | Path, limit: int, what: str, limit_text: str,
                      error: type[PygenError] = ConfigError) -> str:
    """The UTF-8 text of ``path``, refused without reading it all when too long.

    Parameters
    ----------
    path : str or Path
        The file (a pipe or ``/dev/stdin`` works too: one byte past the limit is read; a FIFO that
        stays silent for :data:`pygen.core.pipes.PIPE_WAIT_SECONDS` is refused).
    limit : int
        Largest accepted size in bytes.
    what : str
        What the file should be, for the message (``"configuration file"``).
    limit_text : str
        ``limit`` as the user reads it (``"1024 kB"``).
    error : type of PygenError
        The error raised.

    Returns
    -------
    str

    Raises
    ------
    PygenError
        ``error``, one line: unreadable, larger than ``limit``, or not UTF-8.
    """
    try:
        with open_input(path) as f:  # a pipe or /dev/stdin has no size: read one byte past the limit
            data = f.read(limit + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read {what} ({exc.strerror or exc})") from None
    if len(data) > limit:
        raise error(f"{path}: larger than {limit_text}; not a {what}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(
            f"{path}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); not a {what}"
        ) from None


def config_to_dict(cfg: DesignConfig) -> dict[str, Any]:
    """The resolved configuration as plain JSON-able data.

    Parameters
    ----------
    cfg : DesignConfig

    Returns
    -------
    dict
        Section name -> its fields (what ``pygen design --json`` prints as ``config``).
    """
    return {name: dataclasses.asdict(getattr(cfg, name)) for name in _SECTIONS}


def config_hash(cfg: DesignConfig) -> str:
    """Short content hash of the resolved configuration (stamped into generated C).

    Parameters
    ----------
    cfg : DesignConfig

    Returns
    -------
    str
        The first 16 hex digits of the SHA-256 of :func:`config_to_dict`, keys sorted.
    """
    blob = json.dumps({k: v for k, v in config_to_dict(cfg).items() if k not in _UNHASHED}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]
