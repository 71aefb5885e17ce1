"""Template context of the reference shaper (``templates/track*.j2``): float32 tap tables.

:func:`track_context` turns a :class:`pygen.design.shaper.Shaper` into the plain
data the templates loop over. Every tap is checked to be a normal float32 (or
zero) like the controller's own tables; the three axes are padded with zero
taps to one length, so the C holds one ``[NE][TAPS]`` table per filter.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from pygen.codegen.c_printer import float_literal, float_literals
from pygen.codegen.float32 import f32_hex
from pygen.codegen.safety import FLOAT32_TINY
from pygen.core.errors import BuildError
from pygen.design.shaper import Shaper

__all__ = ["track_tables", "track_context"]

# One LP per design and process: spec_from_design is called several times per run.


def track_tables(shaper: Shaper) -> tuple[np.ndarray, np.ndarray, np.float32]:
    """``(h_r, h_f, step)`` as the C holds them: float32 ``(3, taps)`` tables and the envelope."""
    n = max(len(t) for t in shaper.taps + shaper.ff_taps)
    h_r = np.zeros((3, n))
    h_f = np.zeros((3, n))
    for a in range(3):
        h_r[a, : len(shaper.taps[a])] = shaper.taps[a]
        h_f[a, : len(shaper.ff_taps[a])] = shaper.ff_taps[a]
    for label, m in (("reference", h_r), ("feed-forward", h_f)):
        mag = np.abs(m)
        if not np.all(np.isfinite(m)) or np.any((mag > 0) & (mag < FLOAT32_TINY)) or np.any(mag > 1e30):
            raise BuildError(f"reference shaper: a {label} tap is not a normal float32 number; redesign the shaper")
    step = np.float32(shaper.spec.step)
    return h_r.astype(np.float32), h_f.astype(np.float32), step


def track_context(shaper: Shaper | None) -> dict[str, Any] | None:
    """What ``track.h.j2`` / ``track.c.j2`` render; None when no shaper is generated."""
    if shaper is None:
        return None
    h_r, h_f, step = track_tables(shaper)
    p = shaper.predicted
    doc = (
        f"linear nominal loop: peak {p['peak_swing_deg']:.2f} deg, vx 10-90 % rise {p['rise_s']:.2f} s; "
        f"worst over the ranges {p['off_nominal_swing_deg']:.2f} deg"
        if p else "taps supplied without design figures"
    )
    return {
        "taps": h_r.shape[1],
        "h_r": [float_literals(row) for row in h_r],
        "h_f": [float_literals(row) for row in h_f],
        "step_literal": float_literal(step),
        "step_bits": f32_hex(float(step)),
        "step_text": f"{float(step):g}",
        "swing_text": f"{shaper.spec.max_swing_deg:g}",
        "doc": doc,
    }
