"""The MuJoCo model of the vehicle, its rotors and the payload (MJCF), and the attitude controller's gains.

The model (``docs/mujoco.md`` says what each part means):

- the vehicle: a rigid body of mass ``plant.m_c`` and principal inertia
  ``vehicle.inertia`` on a free joint;
- four rotors in X configuration at ``vehicle.arm_length`` from the centre of
  mass, each a MuJoCo actuator on a site whose force (the rotor thrust, along the
  body's up axis) follows its command with MuJoCo's first-order filter of time
  constant ``vehicle.motor_tau`` (exactly integrated; none when 0), with the
  rotor's drag torque ``rotor_torque_ratio`` times its thrust about the same axis,
  alternating in sign; each rotor within ``[0, thrust_to_weight W / 4]``;
- the cable: a massless rigid link of length ``plant.L`` on a ball joint at the
  hook, ``vehicle.attach_offset`` below the centre of mass;
- the payload: a point-like body of mass ``plant.m_L`` at the cable's end;
- the cable damping ``plant.d``: with ``vehicle.cable_damping = "load"`` a force
  ``-c (v_L - v_hook)``, ``c = d / L^2``, on the load with its reaction at the hook
  (applied by :mod:`host_sim.mujoco_sim.flight`, the model has none); with
  ``"joint"`` MuJoCo's damping ``d`` of the ball joint.

MuJoCo's world is x north, y west, z up and gravity ``-plant.g`` along z; the
flight converts to and from pygen's NED. Contacts are off (nothing touches).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pygen.core.config import LimitsSpec, VehicleSpec
from pygen.core.model import PlantParams

__all__ = ["TIMESTEP", "AttitudeGains", "Rotors", "attitude_gains", "rotors", "mjcf"]

#: MuJoCo's time step [s] unless asked otherwise.
TIMESTEP = 1e-3
#: Rate-loop integrator corner, as a fraction of the rate-loop bandwidth.
_INTEGRATOR_CORNER = 0.1
#: Rate-loop bandwidth of the first-order attitude model, in attitude bandwidths.
_FIRST_ORDER_RATE_RATIO = 10.0
#: Largest share of an axis' torque authority the rate integrator may hold (PX4's MC_*_INT_LIM is 0.3).
_INTEGRATOR_SHARE = 0.3
#: Payload's rotational inertia [kg m^2]: a point-like body (MuJoCo needs a positive one).
_POINT_INERTIA = 1e-6


@dataclass(frozen=True)
class AttitudeGains:
    """The attitude controller's gains per body axis (FRD x, y, z).

    ``rate_sp = k_att * 2 q_e.xyz`` (limited to ``max_rate``), then
    ``tau = J (kp (rate_sp - w) + ki int(rate_sp - w) - kd dw/dt)``.
    """

    k_att: tuple[float, float, float]  # 1/s
    kp: tuple[float, float, float]  # 1/s
    ki: tuple[float, float, float]  # 1/s^2
    kd: tuple[float, float, float]  # s
    max_rate: float  # rad/s
    rate_bandwidth: float  # rad/s


@dataclass(frozen=True)
class Rotors:
    """The rotor layout: positions (4 x 2, FRD body x, y) [m], spin signs, the mixer and its limits."""

    position: np.ndarray
    spin: np.ndarray
    mixer: np.ndarray  # [T, tau_x, tau_y, tau_z] = mixer @ f
    mixer_inv: np.ndarray
    thrust_max: float  # N per rotor
    torque_max: tuple[float, float, float]  # N m per axis, one rotor pair at full thrust


def attitude_gains(vehicle: VehicleSpec) -> AttitudeGains:
    """Gains that make the closed attitude loop the ``[vehicle]`` model.

    With the rate loop a first-order lag of bandwidth ``w_r``, the attitude loop
    ``theta / theta_sp = k_att w_r / (s^2 + w_r s + k_att w_r)`` is the second-order
    model of natural frequency ``wn = attitude_bandwidth`` and damping ``zeta`` for
    ``w_r = 2 zeta wn`` and ``k_att = wn / (2 zeta)`` (``attitude_order = 2``); the
    first-order model is ``k_att = wn`` with ``w_r = 10 wn``. The rate loop through the
    motor lag ``tau_m``, ``tau_m s^2 + (1 + kd) s + kp``, has its slow pole at about
    ``w_r`` for ``kp = w_r (1 + kd)``; ``kd = max(0, 4 tau_m w_r - 1)`` keeps it at least
    critically damped. The integrator's corner is ``w_r / 10`` (``ki = kp w_r / 10``).

    Parameters
    ----------
    vehicle : VehicleSpec

    Returns
    -------
    AttitudeGains
    """
    wn, zeta = vehicle.attitude_bandwidth, vehicle.attitude_damping
    if vehicle.attitude_order == 2:
        w_r, k_att = 2.0 * zeta * wn, wn / (2.0 * zeta)
    else:
        w_r, k_att = _FIRST_ORDER_RATE_RATIO * wn, wn
    kd = max(0.0, 4.0 * vehicle.motor_tau * w_r - 1.0)
    kp = w_r * (1.0 + kd)
    ki = kp * w_r * _INTEGRATOR_CORNER
    three = lambda v: (float(v), float(v), float(v))  # noqa: E731
    return AttitudeGains(k_att=three(k_att), kp=three(kp), ki=three(ki), kd=three(kd),
                         max_rate=math.radians(vehicle.max_rate_deg), rate_bandwidth=w_r)


def rotors(params: PlantParams, vehicle: VehicleSpec, limits: LimitsSpec) -> Rotors:
    """The X layout: rotor ``i`` at ``45 + 90 i`` deg from the nose, spins alternating.

    Each rotor gives at most a quarter of ``limits.thrust_to_weight`` times the
    weight ``(m_c + m_L) g``, what pygen's force limits assume of the vehicle.
    """
    a = vehicle.arm_length / math.sqrt(2.0)
    pos = np.array([[a, a], [-a, a], [-a, -a], [a, -a]])
    spin = np.array([1.0, -1.0, 1.0, -1.0])
    k = vehicle.rotor_torque_ratio
    # thrust along -z_b at (x, y, 0): torque (-y f, x f, 0); drag torque spin k f about z_b
    mixer = np.vstack([np.ones(4), -pos[:, 1], pos[:, 0], spin * k])
    thrust_max = limits.thrust_to_weight * (params.m_c + params.m_L) * params.g / 4.0
    torque = (2 * a * thrust_max, 2 * a * thrust_max, 2 * k * thrust_max)
    return Rotors(position=pos, spin=spin, mixer=mixer, mixer_inv=np.linalg.inv(mixer), thrust_max=thrust_max,
                  torque_max=torque)


def _num(x: float) -> str:
    return repr(float(x))


def mjcf(params: PlantParams, vehicle: VehicleSpec, limits: LimitsSpec, timestep: float = TIMESTEP) -> str:
    """The MJCF text of the model (see the module docstring); MuJoCo's viewer opens it as is.

    Parameters
    ----------
    params : PlantParams
    vehicle : VehicleSpec
    limits : LimitsSpec
    timestep : float
        MuJoCo's step [s].

    Returns
    -------
    str
    """
    r = rotors(params, vehicle, limits)
    ixx, iyy, izz = vehicle.inertia
    arm = vehicle.arm_length
    damping = params.d if vehicle.cable_damping == "joint" else 0.0
    if vehicle.motor_tau > 0:
        dyn = f'dyntype="filterexact" dynprm="{_num(vehicle.motor_tau)}"'
    else:
        dyn = 'dyntype="none"'
    sites = []
    motors = []
    for i in range(4):
        x, y = r.position[i]
        sites.append(f'      <site name="rotor{i}" pos="{_num(x)} {_num(-y)} 0" size="{_num(0.3 * arm)} 0.005" '
                     f'type="cylinder" rgba="0.2 0.2 0.2 0.5"/>')
        # FLU site: the thrust along its z (up); the drag torque spin k f about FRD z is -spin k f about z up
        motors.append(f'    <general name="rotor{i}" site="rotor{i}" gear="0 0 1 0 0 {_num(-r.spin[i] * vehicle.rotor_torque_ratio)}" '
                      f'{dyn} gaintype="fixed" gainprm="1" biastype="none" ctrllimited="true" '
                      f'ctrlrange="0 {_num(r.thrust_max)}"/>')
    L, hook = params.L, vehicle.attach_offset
    payload_size = max(0.05, 0.1 * (params.m_L ** (1.0 / 3.0)))
    sites_text = "\n".join(sites)
    motors_text = "\n".join(motors)
    return f"""<mujoco model="pygen_quadrotor_payload">
  <!-- written by pygen (host_sim.mujoco_sim.model); world x north, y west, z up -->
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{_num(timestep)}" gravity="0 0 {_num(-params.g)}" integrator="Euler">
    <flag contact="disable"/>
  </option>
  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>
  <worldbody>
    <light pos="0 0 30" dir="0 0 -1" directional="true"/>
    <body name="vehicle" pos="0 0 0">
      <freejoint name="vehicle"/>
      <inertial pos="0 0 0" mass="{_num(params.m_c)}" diaginertia="{_num(ixx)} {_num(iyy)} {_num(izz)}"/>
      <geom type="box" size="{_num(0.3 * arm)} {_num(0.3 * arm)} 0.03" rgba="0.3 0.5 0.8 1"/>
      <geom type="capsule" fromto="{_num(-0.7 * arm)} {_num(-0.7 * arm)} 0 {_num(0.7 * arm)} {_num(0.7 * arm)} 0" size="0.01"/>
      <geom type="capsule" fromto="{_num(-0.7 * arm)} {_num(0.7 * arm)} 0 {_num(0.7 * arm)} {_num(-0.7 * arm)} 0" size="0.01"/>
      <camera name="chase" mode="trackcom" pos="{_num(-3 * L - 2)} 0 {_num(0.5)}" xyaxes="0 -1 0 0 0 1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <site name="hook" pos="0 0 {_num(-hook)}" size="0.01"/>
{sites_text}
      <body name="load" pos="0 0 {_num(-hook)}">
        <joint name="cable" type="ball" pos="0 0 0" damping="{_num(damping)}"/>
        <inertial pos="0 0 {_num(-L)}" mass="{_num(params.m_L)}" diaginertia="{_POINT_INERTIA} {_POINT_INERTIA} {_POINT_INERTIA}"/>
        <geom type="capsule" fromto="0 0 0 0 0 {_num(-L)}" size="0.004" rgba="0.1 0.1 0.1 1"/>
        <geom type="sphere" pos="0 0 {_num(-L)}" size="{_num(payload_size)}" rgba="0.8 0.3 0.2 1"/>
        <site name="load" pos="0 0 {_num(-L)}" size="0.01"/>
      </body>
    </body>
  </worldbody>
  <actuator>
{motors_text}
  </actuator>
  <sensor>
    <framepos objtype="site" objname="imu"/>
    <framequat objtype="site" objname="imu"/>
    <framelinvel objtype="site" objname="imu"/>
    <gyro site="imu"/>
    <framepos objtype="site" objname="hook"/>
    <framelinvel objtype="site" objname="hook"/>
    <framepos objtype="site" objname="load"/>
    <framelinvel objtype="site" objname="load"/>
  </sensor>
</mujoco>
"""
