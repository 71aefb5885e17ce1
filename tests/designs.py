"""Design configurations the tests share beside the default (an empty file).

The default design flies the quadrotor of the default ``[vehicle]``: synthesised through it, with
the reference shaper designed through it. Tests of the paper's point-mass design (its figures, its
golden C, the point-mass shaper presets) say so with :data:`POINT_MASS`: the ``mission`` weights
and their point-mass synthesis on the paper's plant (``vehicle.model = "ideal"``), shaper off
unless a test turns it on (then the point-mass ``fast`` preset).
"""
from __future__ import annotations

import copy
from typing import Any

__all__ = ["POINT_MASS", "POINT_MASS_TOML", "point_mass"]

POINT_MASS: dict[str, dict[str, Any]] = {
    "weights": {"preset": "mission"},
    "vehicle": {"model": "ideal"},
    "reference": {"preset": "fast", "enabled": False},
}

POINT_MASS_TOML = ('[weights]\npreset = "mission"\n[vehicle]\nmodel = "ideal"\n'
                   '[reference]\npreset = "fast"\nenabled = false\n')


def point_mass(**sections: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """:data:`POINT_MASS` with ``sections``' keys set (a new dict; a section's keys merge)."""
    raw = copy.deepcopy(POINT_MASS)
    for name, values in sections.items():
        raw.setdefault(name, {}).update(values)
    return raw
