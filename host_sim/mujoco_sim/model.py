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
#: The slow pole the rate integrator brings, in attitude bandwidths.
_INTEGRATOR_CORNER = 0.02
#: The extra pole of the attitude loop, in attitude bandwidths, per attitude_order ...
_EXTRA_POLE = {1: 10.0, 2: 40.0}
#: ... but at most this fraction of MuJoCo's step rate (the rate loop runs once a step).
_EXTRA_POLE_RATE = 0.25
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
    extra_pole: float  # rad/s, the loop's pole beyond the model's


@dataclass(frozen=True)
class Rotors:
    """The rotor layout: positions (4 x 2, FRD body x, y) [m], spin signs, the mixer and its limits."""

    position: np.ndarray
    spin: np.ndarray
    mixer: np.ndarray  # [T, tau_x, tau_y, tau_z] = mixer @ f
    mixer_inv: np.ndarray
    thrust_max: float  # N per rotor
    torque_max: tuple[float, float, float]  # N m per axis, one rotor pair at full thrust


def attitude_gains(vehicle: VehicleSpec, timestep: float = TIMESTEP) -> AttitudeGains:
    """Gains that place the linearised attitude loop's poles at the ``[vehicle]`` model's.

    Per axis, with the body ``J s w = tau``, the rotors' lag ``1 / (tau_m s + 1)`` on the
    torque and the controller ``rate_sp = k_att theta_e``, ``tau = J (kp e_w + ki int e_w -
    kd s w)`` with ``e_w = rate_sp - w``, the closed loop is

        theta / theta_sp = k_att (kp s + ki) / (tau_m s^4 + (1 + kd) s^3 + kp s^2 + (ki + k_att kp) s + k_att ki).

    Its denominator is made ``tau_m c(s)``, ``c(s) = D(s) (s + p) (s + z)``, where ``D`` is
    the model's (``s^2 + 2 zeta wn s + wn^2`` for ``attitude_order = 2``, ``wn =
    attitude_bandwidth``; ``(s + wn) (s + p)`` for order 1), ``z = wn / 50`` the slow pole
    the integrator brings (its zero, ``ki / kp``, lands close to it and nearly cancels it)
    and ``p`` the pole the motor lag brings: 40 ``wn`` (10 ``wn`` for order 1) but no
    faster than a quarter of MuJoCo's step rate ``1 / timestep``, and no slower than
    ``kd >= 0`` allows. Matching coefficients: ``kd = tau_m c_3 - 1``, ``kp = tau_m
    c_2``, and ``k_att`` the larger root of ``kp k^2 - tau_m c_1 k + tau_m c_0 = 0`` with ``ki
    = tau_m c_1 - k_att kp``. Without a motor lag the loop is cubic, ``kd = 0``, and the same
    matching runs on ``c(s) = D(s) (s + z)``. The loop is then the model followed by a lag of
    ``1 / p``.

    Parameters
    ----------
    vehicle : VehicleSpec
    timestep : float
        MuJoCo's step [s] (the rate loop's period).

    Returns
    -------
    AttitudeGains
    """
    wn, zeta, tau = vehicle.attitude_bandwidth, vehicle.attitude_damping, vehicle.motor_tau
    z = _INTEGRATOR_CORNER * wn

    def fast(order: int) -> float:
        return min(_EXTRA_POLE[order] * wn, _EXTRA_POLE_RATE / timestep)

    if vehicle.attitude_order == 2:
        model = np.array([1.0, 2.0 * zeta * wn, wn * wn])
        p = max(1.0 / tau - 2.0 * zeta * wn - z, fast(2)) if tau > 0 else 0.0
    else:
        # (s + wn)(s + p)^2 (s + z): s^3 coefficient wn + 2 p + z
        p = max((1.0 / tau - wn - z) / 2.0, fast(1)) if tau > 0 else fast(1)
        model = np.polymul([1.0, wn], [1.0, p])
    c = np.polymul(model, [1.0, z])
    if tau > 0:
        c = np.polymul(c, [1.0, p])
        kd, kp, s1, s0 = max(0.0, tau * c[1] - 1.0), tau * c[2], tau * c[3], tau * c[4]
    else:
        kd, kp, s1, s0 = 0.0, c[1], c[2], c[3]
    k_att = (s1 + math.sqrt(max(0.0, s1 * s1 - 4.0 * kp * s0))) / (2.0 * kp)
    ki = max(0.0, s1 - k_att * kp)
    three = lambda v: (float(v), float(v), float(v))  # noqa: E731
    return AttitudeGains(k_att=three(k_att), kp=three(kp), ki=three(ki), kd=three(kd),
                         max_rate=math.radians(vehicle.max_rate_deg), extra_pole=float(p))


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
    hover = (params.m_c + params.m_L) * params.g / 4.0
    hover_ctrl = " ".join([_num(hover)] * 4)
    hover_key = f'ctrl="{hover_ctrl}" act="{hover_ctrl}"' if vehicle.motor_tau > 0 else f'ctrl="{hover_ctrl}"'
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
  <keyframe>
    <!-- at rest, every rotor at hover thrust: the viewer's "hover" key -->
    <key name="hover" {hover_key}/>
  </keyframe>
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
