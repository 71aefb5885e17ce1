"""Thrust and attitude set-points from the force command: the constants of ``NAME_force_to_setpoint``.

A multirotor cannot apply the force ``f`` (NED, world frame) that ``NAME_step``
outputs: it applies a collective thrust ``T`` along its body axis ``-z_b`` and
tilts that axis with its attitude loop. ``NAME_force_to_setpoint`` turns ``f``
and the current yaw into ``T`` and the roll/pitch set-points (ZYX Euler angles,
``R = Rz(yaw) Ry(pitch) Rx(roll)``, body z down, so ``f = -T R e_z``).

Its limits are those the force limits already imply:

- thrust in ``[T_min, T_max] = [-u_max_z, -u_min_z]`` (for the vehicle limits:
  ``min_thrust_fraction`` and ``thrust_to_weight`` times the hover weight);
- tilt at most ``limits.max_tilt_deg``, the angle the horizontal force limit
  ``W tan(max_tilt_deg) / sqrt(2)`` per axis was made from. The per-axis box does
  not bound the tilt by itself when the vertical force is below the weight, so the
  set-point enforces it.

The C uses only ``+ - * /``, comparisons and bit operations (no libm): a Newton
square root from a bit-pattern guess, sine and cosine of the yaw after a
Cody-Waite reduction by pi/2, and an arctangent reduced to ``|t| <= tan(pi/12)``,
each a Taylor polynomial whose truncation error is below float32 rounding. Every
operation is one IEEE float32 operation, so the numpy twin
(``host_sim.setpoint``) executes the same sequence with the same constants and
agrees bit for bit. Everything here is the plain data both read.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pygen.codegen.c_printer import bits_literal, float_literal, horner

__all__ = ["SetpointConstants", "setpoint_constants", "setpoint_for", "setpoint_context", "setpoint_manifest", "THRUST_CAP", "YAW_MAX"]

#: Largest accepted |yaw| [rad]: the reduction by pi/2 is exact up to 2^12 quadrants.
YAW_MAX = 4096.0
#: Largest thrust [N] the set-point handles: 2^60, so T^2 + T^2 stays below FLT_MAX.
THRUST_CAP = 2.0 ** 60
#: Newton iterations of the square root from the bit-pattern guess (error 4 % -> 2e-14).
SQRT_ITERATIONS = 3
_SQRT_MAGIC = 0x1FBD1DF5  # bits of sqrt(x) ~ 0x1fbd1df5 + bits(x) / 2 (within 4 %)
_SMALL = 2.0 ** -64  # below it the square root rescales by 2^64 (subnormal inputs)


def _round_bits(x: float, bits: int) -> float:
    """``x`` rounded to ``bits`` significant bits (so ``k * x`` is exact for |k| < 2^(24 - bits))."""
    e = math.frexp(x)[1]
    scale = 2.0 ** (bits - e)
    return round(x * scale) / scale


def _pio2_split() -> tuple[float, float, float]:
    hi = _round_bits(math.pi / 2, 12)
    mid = _round_bits(math.pi / 2 - hi, 12)
    lo = float(np.float32(math.pi / 2 - hi - mid))
    return hi, mid, lo


@dataclass(frozen=True)
class SetpointConstants:
    """Every float32 constant of ``NAME_force_to_setpoint`` (float64 values of float32 numbers)."""

    thrust_min: float
    thrust_max: float
    tan_tilt_sq: float
    thrust_hover: float  # the safe thrust for an invalid input: hover weight clamped to the thrust range
    max_tilt_deg: float
    yaw_max: float = YAW_MAX
    two_over_pi: float = float(np.float32(2.0 / math.pi))
    pio2: tuple[float, float, float] = _pio2_split()
    pi_2: float = float(np.float32(math.pi / 2))
    pi_6: float = float(np.float32(math.pi / 6))
    tan_pi_12: float = float(np.float32(math.tan(math.pi / 12)))
    sqrt3: float = float(np.float32(math.sqrt(3.0)))
    # Taylor coefficients: sin r = r + r z (s3 + z (s5 + ...)), cos r = 1 + z (c2 + ...), z = r^2;
    # |r| <= pi/4: truncation below 2e-9 (sin) and 1e-10 (cos).
    sin_coef: tuple[float, ...] = tuple(float(np.float32((-1) ** k / math.factorial(2 * k + 1))) for k in range(1, 5))
    cos_coef: tuple[float, ...] = tuple(float(np.float32((-1) ** k / math.factorial(2 * k))) for k in range(1, 6))
    # atan u = u + u z (a3 + z (a5 + ...)) for |u| <= tan(pi/12): truncation below 3e-9.
    atan_coef: tuple[float, ...] = tuple(float(np.float32((-1) ** k / (2 * k + 1))) for k in range(1, 6))
    small: float = _SMALL
    small_scale: float = 2.0 ** 64
    small_unscale: float = 2.0 ** -32
    sqrt_magic: int = _SQRT_MAGIC
    sqrt_iterations: int = SQRT_ITERATIONS


def setpoint_constants(trim: np.ndarray, u_min: np.ndarray, u_max: np.ndarray, max_tilt_deg: float) -> SetpointConstants:
    """The set-point limits implied by the force limits ``u_min``/``u_max`` (NED) and the tilt limit.

    ``T_max = -u_min_z`` and ``T_min = -u_max_z``, each at least 0 (a limit that allows no
    upward force gives the thrust range {0}) and at most ``THRUST_CAP`` = 2^60 N (derived
    bounds of a bare controller can reach 1e36; below the cap no square overflows); the safe thrust is the hover weight ``-trim_z``
    clamped to that range.
    """
    f = lambda v: float(np.float32(v))  # noqa: E731
    t_max = f(min(max(0.0, -float(u_min[2])), THRUST_CAP))
    t_min = f(min(max(0.0, -float(u_max[2])), t_max))
    hover = f(min(max(-float(trim[2]), t_min), t_max))
    tan_tilt = math.tan(math.radians(max_tilt_deg))
    return SetpointConstants(
        thrust_min=t_min, thrust_max=t_max,
        tan_tilt_sq=f(tan_tilt * tan_tilt), thrust_hover=hover, max_tilt_deg=float(max_tilt_deg),
    )


def setpoint_for(nu: int, trim: np.ndarray, u_min: np.ndarray, u_max: np.ndarray,
                 max_tilt_deg: float) -> SetpointConstants | None:
    """The constants for a 3-output (force) controller; ``None`` for any other (no set-point function)."""
    if nu != 3:
        return None
    return setpoint_constants(trim, u_min, u_max, max_tilt_deg)


def setpoint_context(k: SetpointConstants | None) -> dict:
    """Template context of ``setpoint.c.j2`` / ``setpoint.h.j2``: every number already a C literal.

    ``{"setpoint": False}`` when there is no set-point function (``k`` is None).
    """
    if k is None:
        return {"setpoint": False}
    lit = float_literal
    return {
        "setpoint": True,
        "sp_thrust_min": lit(k.thrust_min),
        "sp_thrust_max": lit(k.thrust_max),
        "sp_tan_tilt_sq": lit(k.tan_tilt_sq),
        "sp_thrust_hover": lit(k.thrust_hover),
        "sp_max_tilt_text": f"{k.max_tilt_deg:g}",
        "sp_thrust_range_text": f"[{k.thrust_min:.6g}, {k.thrust_max:.6g}]",
        "sp_hover_text": f"{k.thrust_hover:.6g}",
        "sp_yaw_max": lit(k.yaw_max),
        "sp_yaw_max_bits": bits_literal(k.yaw_max),
        "sp_yaw_max_text": f"{k.yaw_max:g}",
        "sp_two_over_pi": lit(k.two_over_pi),
        "sp_pio2": [lit(v) for v in k.pio2],
        "sp_pi_2": lit(k.pi_2),
        "sp_pi_6": lit(k.pi_6),
        "sp_tan_pi_12": lit(k.tan_pi_12),
        "sp_sqrt3": lit(k.sqrt3),
        "sp_sin_poly": horner("z", k.sin_coef),
        "sp_cos_poly": horner("z", k.cos_coef),
        "sp_atan_poly": horner("z", k.atan_coef),
        "sp_small": lit(k.small),
        "sp_small_scale": lit(k.small_scale),
        "sp_small_unscale": lit(k.small_unscale),
        "sp_sqrt_magic": f"0x{k.sqrt_magic:08x}u",
        "sp_sqrt_iterations": k.sqrt_iterations,
    }


def setpoint_manifest(k: SetpointConstants) -> dict:
    """The set-point limits as the manifest records them (float32 values as float64 numbers)."""
    return {
        "thrust_min": k.thrust_min, "thrust_max": k.thrust_max, "thrust_hover": k.thrust_hover,
        "max_tilt_deg": k.max_tilt_deg, "tan_tilt_sq": k.tan_tilt_sq, "yaw_max": k.yaw_max,
    }
