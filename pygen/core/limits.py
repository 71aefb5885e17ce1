"""The vehicle's force limits, from its mass and the configured tilt and thrust limits."""
from __future__ import annotations

import math

import numpy as np

from pygen.core.config import LimitsSpec
from pygen.core.model import PlantParams

__all__ = ["force_limits"]


def force_limits(p: PlantParams, lim: LimitsSpec) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis NED force box ``(u_min, u_max)`` for the vehicle of ``p``.

    Parameters
    ----------
    p : PlantParams
        The vehicle (its masses set the hover weight W).
    lim : LimitsSpec
        Thrust-to-weight ratio, minimum thrust fraction and tilt limit.

    Returns
    -------
    u_min, u_max : ndarray
        Absolute force limits [N], NED (x, y, z); horizontal axes
        ``+-W tan(max_tilt) / sqrt(2)``, vertical from the thrust range.
    """
    weight = (p.m_c + p.m_L) * p.g
    horizontal = weight * math.tan(math.radians(lim.max_tilt_deg)) / math.sqrt(2.0)
    u_min = np.array([-horizontal, -horizontal, -lim.thrust_to_weight * weight])
    u_max = np.array([horizontal, horizontal, -lim.min_thrust_fraction * weight])
    return u_min, u_max
