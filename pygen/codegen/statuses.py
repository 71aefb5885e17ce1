"""The status codes of the generated step: the one list the C enum, its strings,
the cffi declarations, the manifest and the host references come from."""
from __future__ import annotations

__all__ = ["STATUSES"]

# (suffix, value, meaning): the single list the enum, its strings and the cdef come from.
STATUSES = (
    ("OK", 0, "step computed normally"),
    ("SATURATED", 1, "step computed; at least one output was clamped (anti-windup active)"),
    ("INVALID_INPUT", 2, "input rejected (NaN, infinity or out of range): last output held, state kept"),
    ("FAULT", 3, "too many rejected inputs in a row: safe output (hover trim), state reset"),
    ("STATE_RESET", 4, "state left its bound (corruption): state reset, output of this step valid"),
)
