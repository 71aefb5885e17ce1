"""The requirements of ``[specs]``: what each measures, which stage measures it, and its margin.

A requirement is met when its figure is on the right side of its ``[specs]`` target. Its
*margin* is the distance to the target relative to the target (``value / target - 1`` for a
lower bound, ``1 - value / target`` for an upper bound; a lower bound of 0 is no requirement:
its margin is infinite when the figure is not negative), so the margins of a decay in 1/s and a wind error in m/s compare: the
search maximises the smallest margin, and the requirement with the smallest margin *binds*.
Stability on every corner is a gate, not a margin: an unstable candidate is rejected.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from pygen.core.config import SpecsSpec

__all__ = ["Requirement", "REQUIREMENTS", "CHEAP", "FULL", "margin", "margins", "smallest_margin", "unmet"]

#: The stage that measures a requirement: ``cheap`` (synthesis and the corner check, seconds) or
#: ``full`` (shaper LP, C flights, Monte Carlo, a minute or more).
CHEAP, FULL = "cheap", "full"


@dataclass(frozen=True)
class Requirement:
    """One ``[specs]`` target.

    Attributes
    ----------
    key : str
        The ``[specs]`` key holding the target.
    label : str
        What is measured, for the table.
    bound : str
        ``"min"`` (the figure must be at least the target) or ``"max"`` (at most).
    stage : str
        :data:`CHEAP` or :data:`FULL`.
    unit : str
    shaped : bool
        Measured on the shaped pulses (not measured when ``[reference] enabled = false``).
    """

    key: str
    label: str
    bound: str
    stage: str
    unit: str
    shaped: bool = False

    def target(self, specs: SpecsSpec) -> float:
        """The target in ``specs``."""
        return float(getattr(specs, self.key))


REQUIREMENTS: tuple[Requirement, ...] = (
    Requirement("min_extra_delay_xy", "extra delay x/y (worst payload)", "min", CHEAP, "s"),
    Requirement("min_extra_delay_z", "extra delay z (worst payload)", "min", CHEAP, "s"),
    Requirement("min_disk_phase_deg", "disk phase (worst axis and payload)", "min", CHEAP, "deg"),
    Requirement("min_decay", "slowest decay (worst axis and payload)", "min", CHEAP, "1/s"),
    Requirement("max_wind_error", "1 N wind: velocity error", "max", CHEAP, "m/s"),
    Requirement("max_swing_deg", "shaped pulses: nominal peak swing", "max", FULL, "deg", shaped=True),
    Requirement("max_corner_swing_deg", "shaped pulses: worst payload corner swing", "max", FULL, "deg",
                shaped=True),
    Requirement("max_rise_s", "shaped pulses: 10-90 % rise", "max", FULL, "s", shaped=True),
    Requirement("max_residual_deg", "shaped pulses: residual swing 3 s after the edge", "max", FULL, "deg",
                shaped=True),
    Requirement("max_overshoot", "shaped pulses: overshoot", "max", FULL, "m/s", shaped=True),
    Requirement("max_gust_swing_deg", "1 N gust for 1 s: swing 4 s after", "max", FULL, "deg"),
    Requirement("min_tracking_fraction", "quadrotor Monte Carlo: tracking fraction", "min", FULL, ""),
)


def margin(req: Requirement, value: float, specs: SpecsSpec) -> float:
    """The margin of ``value`` against ``req``'s target (>= 0: met; ``-inf`` for a figure that is nan).

    Examples
    --------
    >>> r = next(r for r in REQUIREMENTS if r.key == "min_decay")
    >>> round(margin(r, 0.55, SpecsSpec()), 6)
    0.1
    """
    if not math.isfinite(value):
        # an infinite figure is on one side of any target (an infinite delay margin is met)
        if math.isnan(value):
            return -math.inf
        return math.inf if (value > 0) == (req.bound == "min") else -math.inf
    target = req.target(specs)
    if target == 0:  # only a lower bound may be 0 ([specs] validation): not required
        return math.inf if value >= 0 else -math.inf
    return (value - target) / target if req.bound == "min" else (target - value) / target


def margins(figures: Mapping[str, float], specs: SpecsSpec) -> dict[str, float]:
    """Key -> margin of every requirement that ``figures`` has a value for."""
    return {r.key: margin(r, figures[r.key], specs) for r in REQUIREMENTS if r.key in figures}


def smallest_margin(figures: Mapping[str, float], specs: SpecsSpec) -> tuple[float, str]:
    """``(smallest margin, the requirement that has it)`` over the measured figures
    (``(-inf, "")`` when none was measured); ties go to the first in :data:`REQUIREMENTS`."""
    m = margins(figures, specs)
    if not m:
        return -math.inf, ""
    key = min(m, key=lambda k: m[k])
    return m[key], key


def unmet(figures: Mapping[str, float], specs: SpecsSpec) -> list[str]:
    """The keys of the measured requirements that ``figures`` does not meet, in table order."""
    return [k for k, v in margins(figures, specs).items() if v < 0]
