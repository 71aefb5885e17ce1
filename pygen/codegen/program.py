"""The complete step program: the realisation's sums plus the safety sums.

:class:`StepProgram` is what the C templates print and what the numpy float32
reference (:class:`host_sim.reference.Float32Reference`) executes, term by
term in the same order; it is built whole by :func:`program_of`.
"""
from __future__ import annotations

from dataclasses import dataclass

from pygen.codegen.realise import Assignment, Realisation, step_sums
from pygen.codegen.safety import Safety, SafetyProgram, safety_program

__all__ = ["StepProgram", "program_of"]


@dataclass(frozen=True)
class StepProgram:
    """Ordered sums that make up one step: outputs first (from the old state), then states.

    Attributes
    ----------
    outputs : tuple of Assignment
        ``u[i] = C[i] x + D[i] e`` per output.
    states : tuple of Assignment
        ``x[i] = F[i] x + B[i] e`` per state (plus ``x[i]`` when ``incremental``).
    incremental : bool
        The realisation's update is ``x+ = x + (F x + B e)``.
    safety : SafetyProgram
        The limits and the anti-windup and set-output sums.
    """

    outputs: tuple[Assignment, ...]
    states: tuple[Assignment, ...]
    incremental: bool
    safety: SafetyProgram


def program_of(r: Realisation, style: str, safety: Safety) -> StepProgram:
    """The step program of ``r`` for the code ``style``, with its safety sums.

    Parameters
    ----------
    r : Realisation
        Coordinates and tables.
    style : str
        ``"loops"`` multiplies every table entry (zeros kept); ``"straight"``
        only the non-zeros.
    safety : Safety
        Limits, anti-windup and state bound (:func:`pygen.codegen.safety.safety_for`).

    Returns
    -------
    StepProgram
    """
    keep = style == "loops"
    outputs, states = step_sums(r, keep_zeros=keep)
    return StepProgram(outputs=outputs, states=states, incremental=r.incremental,
                       safety=safety_program(r, safety, keep_zeros=keep))
