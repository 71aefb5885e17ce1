"""Float32 twin of ``NAME_force_to_setpoint`` (templates/setpoint.c.j2), vectorised over forces.

Every line below is the C's operation on numpy float32 arrays, in the C's order,
with the constants of :mod:`pygen.codegen.setpoint`: IEEE float32 ``+ - * /``
are correctly rounded in both, and the C calls no libm, so the two agree bit for
bit. A C branch is both sides computed and one chosen with ``np.where``; the side
not chosen may hold inf or NaN, which never reaches a chosen lane.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pygen.codegen.manifest import Manifest
from pygen.codegen.setpoint import SetpointConstants
from pygen.core.errors import BuildError

__all__ = ["Setpoint", "force_to_setpoint", "rebuild_force", "constants_from_manifest"]

_F = np.float32
_STATUS_OK, _STATUS_SATURATED, _STATUS_INVALID = 0, 1, 2


@dataclass(frozen=True)
class Setpoint:
    """Outputs of :func:`force_to_setpoint` (float32 arrays) and the status codes (int)."""

    thrust: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    status: np.ndarray


def constants_from_manifest(manifest: Manifest) -> SetpointConstants:
    """The constants of a generated controller, from its manifest's ``setpoint`` record."""
    sp = manifest.setpoint
    if sp is None:
        raise BuildError(f"{manifest.name}: the generated C has no {manifest.name}_force_to_setpoint")
    return SetpointConstants(
        thrust_min=sp["thrust_min"], thrust_max=sp["thrust_max"],
        tan_tilt_sq=sp["tan_tilt_sq"], thrust_hover=sp["thrust_hover"], max_tilt_deg=sp["max_tilt_deg"],
        yaw_max=sp["yaw_max"],
    )


def _bits(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=_F).view(np.uint32)


def _sqrt(x: np.ndarray, k: SetpointConstants) -> np.ndarray:
    small = x < _F(k.small)
    scaled = np.where(small, x * _F(k.small_scale), x)
    unscale = np.where(small, _F(k.small_unscale), _F(1.0))
    y = ((_bits(scaled) >> np.uint32(1)) + np.uint32(k.sqrt_magic)).astype(np.uint32).view(_F)
    for _ in range(k.sqrt_iterations):
        y = _F(0.5) * (y + (scaled / y))
    return np.where(x <= _F(0.0), _F(0.0), y * unscale)


def _poly(z: np.ndarray, coefs: tuple[float, ...]) -> np.ndarray:
    """The Horner sum of ``setpoint._horner``: c0 + z (c1 + z (c2 + ...))."""
    acc = np.full_like(z, _F(coefs[-1]))
    for c in reversed(coefs[:-1]):
        acc = _F(c) + (z * acc)
    return acc


def _angle(num: np.ndarray, den: np.ndarray, k: SetpointConstants) -> np.ndarray:
    t = num / den
    a = np.where(t < _F(0.0), -t, t)
    invert = a > _F(1.0)
    a = np.where(invert, _F(1.0) / a, a)
    reduce = a > _F(k.tan_pi_12)
    a = np.where(reduce, ((a * _F(k.sqrt3)) - _F(1.0)) / (a + _F(k.sqrt3)), a)
    offset = np.where(reduce, _F(k.pi_6), _F(0.0))
    z = a * a
    r = offset + (a + ((a * z) * _poly(z, k.atan_coef)))
    r = np.where(invert, _F(k.pi_2) - r, r)
    r = np.where(t < _F(0.0), -r, r)
    return np.where(den <= _F(0.0), _F(0.0), r)


def _sincos(yaw: np.ndarray, k: SetpointConstants) -> tuple[np.ndarray, np.ndarray]:
    fk = yaw * _F(k.two_over_pi)
    rounded = fk + np.where(fk < _F(0.0), _F(-0.5), _F(0.5))
    q = rounded.astype(np.int32)  # truncation toward zero, as the C cast
    kf = q.astype(_F)
    hi, mid, lo = (_F(v) for v in k.pio2)
    r = ((yaw - (kf * hi)) - (kf * mid)) - (kf * lo)
    z = r * r
    s = r + ((r * z) * _poly(z, k.sin_coef))
    c = _F(1.0) + (z * _poly(z, k.cos_coef))
    quadrant = q.astype(np.uint32) & np.uint32(3)
    sn = np.select([quadrant == 0, quadrant == 1, quadrant == 2], [s, c, -s], -c)
    cs = np.select([quadrant == 0, quadrant == 1, quadrant == 2], [c, -s, -c], s)
    return sn, cs


def force_to_setpoint(f: np.ndarray, yaw: np.ndarray, k: SetpointConstants) -> Setpoint:
    """Thrust, roll and pitch for forces ``f`` (n, 3) (NED, world frame) at yaws ``yaw`` (n,).

    Bit-identical to ``NAME_force_to_setpoint`` of the controller whose constants are ``k``
    (:func:`constants_from_manifest`); see ``setpoint.h.j2`` for what it does.
    """
    f = np.atleast_2d(np.asarray(f, dtype=_F))
    yaw = np.broadcast_to(np.asarray(yaw, dtype=_F), f.shape[:1]).copy()
    t_min, t_max = _F(k.thrust_min), _F(k.thrust_max)
    with np.errstate(all="ignore"):
        finite = np.all((_bits(f) & np.uint32(0x7FFFFFFF)) < np.uint32(0x7F800000), axis=1)
        valid = finite & ((_bits(yaw) & np.uint32(0x7FFFFFFF)) <= np.uint32(_bits(np.array([k.yaw_max]))[0]))
        fx, fy, v = f[:, 0].copy(), f[:, 1].copy(), -f[:, 2]
        clamped = (v < t_min) | (v > t_max)
        v = np.where(v < t_min, t_min, np.where(v > t_max, t_max, v))
        m = np.where(fx < _F(0.0), -fx, fx)
        t = np.where(fy < _F(0.0), -fy, fy)
        m = np.where(t > m, t, m)
        big = m > t_max
        t = t_max / m
        fx, fy = np.where(big, fx * t, fx), np.where(big, fy * t, fy)
        clamped |= big
        v2 = v * v
        h2 = (fx * fx) + (fy * fy)
        lim2 = v2 * _F(k.tan_tilt_sq)
        top = (t_max - v) * (t_max + v)
        lim2 = np.where(top < lim2, top, lim2)
        level = lim2 <= _F(0.0)
        scale = ~level & (h2 > lim2)
        clamped |= (level & (m > _F(0.0))) | scale
        t = _sqrt(lim2, k) / _sqrt(h2, k)
        fx = np.where(level, _F(0.0), np.where(scale, fx * t, fx))
        fy = np.where(level, _F(0.0), np.where(scale, fy * t, fy))
        h2 = np.where(level, _F(0.0), np.where(scale, (fx * fx) + (fy * fy), h2))
        t = _sqrt(h2 + v2, k)
        t = np.where(t < t_min, t_min, np.where(t > t_max, t_max, t))
        sn, cs = _sincos(yaw, k)
        bx = (cs * fx) + (sn * fy)
        by = (cs * fy) - (sn * fx)
        pitch = _angle(-bx, v, k)
        roll = _angle(by, _sqrt((bx * bx) + v2, k), k)
    zero = _F(0.0)
    return Setpoint(
        thrust=np.where(valid, t, _F(k.thrust_hover)).astype(_F),
        roll=np.where(valid, roll, zero).astype(_F),
        pitch=np.where(valid, pitch, zero).astype(_F),
        status=np.where(valid, np.where(clamped, _STATUS_SATURATED, _STATUS_OK), _STATUS_INVALID),
    )


def rebuild_force(thrust: np.ndarray, roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """``f = -T Rz(yaw) Ry(pitch) Rx(roll) e_z`` in float64 (n, 3): the force the set-points produce."""
    T, r, p, y = (np.asarray(a, dtype=np.float64) for a in (thrust, roll, pitch, yaw))
    a = np.stack([np.sin(p) * np.cos(r), -np.sin(r), np.cos(p) * np.cos(r)], axis=-1)
    world = np.stack([np.cos(y) * a[..., 0] - np.sin(y) * a[..., 1],
                      np.sin(y) * a[..., 0] + np.cos(y) * a[..., 1], a[..., 2]], axis=-1)
    return -T[..., None] * world
