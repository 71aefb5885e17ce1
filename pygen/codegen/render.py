"""Code generation: any discrete controller -> self-contained float32 C + manifest.

Pipeline: :class:`~pygen.codegen.spec.ControllerSpec` (plain matrices +
provenance, :mod:`pygen.codegen.spec`) -> realisation
(:mod:`pygen.codegen.realise`) and safety data (:mod:`pygen.codegen.safety`)
-> the step program (:mod:`pygen.codegen.program`) -> a template context
(:mod:`pygen.codegen.context`; all C text from :mod:`pygen.codegen.c_printer`)
-> jinja2 templates in ``templates/`` that only loop over prepared data, and
the manifest (:mod:`pygen.codegen.manifest`). This module runs those stages.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import jinja2
import numpy as np

from pygen.codegen.context import TEMPLATE_C, TEMPLATE_CDEF, TEMPLATE_H, template_context
from pygen.codegen.fixed_c import fixed_c
from pygen.codegen.manifest import Manifest, build_manifest
from pygen.codegen.program import StepProgram, program_of
from pygen.codegen.q31 import Q31Program
from pygen.codegen.realise import Realisation, realise
from pygen.codegen.render_q31 import render_q31
from pygen.codegen.safety import FLOAT32_MAX, FLOAT32_TINY, Safety, safety_for, spectral_radius
from pygen.codegen.setpoint import setpoint_context, setpoint_for, setpoint_manifest
from pygen.codegen.spec import ControllerSpec
from pygen.core.config import ARITHMETICS
from pygen.core.errors import BuildError, choice
from pygen.core.resources import data_root
from pygen.core.stages import numerical_stage

__all__ = ["GeneratedCode", "generate", "templates_root", "realisation_of", "safety_of"]


@dataclass(frozen=True)
class GeneratedCode:
    """What :func:`generate` produced.

    Attributes
    ----------
    files : dict
        File name -> text (``NAME.h``, ``NAME.c``, ``NAME.cdef.h``).
    manifest : Manifest
        The typed manifest (``manifest.to_json()`` is ``NAME.json``).
    realisation : Realisation
        The coordinates and tables the C uses.
    program : StepProgram
        The step's sums with its safety sums and limits.
    q31 : Q31Program or None
        The fixed-point formats and sums (arithmetic ``"q31"``).
    """

    files: dict[str, str]
    manifest: Manifest
    realisation: Realisation
    program: StepProgram
    q31: Q31Program | None = None

    @property
    def safety(self) -> Safety:
        """The limits, guards and state bound of the step."""
        return self.program.safety.limits


def templates_root() -> Path:
    """Templates shipped in the wheel (``pygen/_data/templates``) or the repo's ``templates/``."""
    return data_root("templates")


def realisation_of(spec: ControllerSpec) -> Realisation:
    """The realisation ``spec.realisation`` of the controller of ``spec``.

    Parameters
    ----------
    spec : ControllerSpec

    Returns
    -------
    Realisation
    """
    return realise(spec.A, spec.B, spec.C, spec.D, spec.trim, spec.realisation)


def safety_of(spec: ControllerSpec, r: Realisation) -> Safety:
    """Limits, anti-windup and state bound; refuses an unstable A unless ``spec.allow_unstable``.

    Parameters
    ----------
    spec : ControllerSpec
        Limits, limit settings and dt.
    r : Realisation
        The realisation the step executes.

    Returns
    -------
    Safety

    Raises
    ------
    DesignError
        For an unstable or marginal A without ``allow_unstable``, or limits that
        cannot be realised (see :func:`pygen.codegen.safety.safety_for`).
    """
    return safety_for(r, spec.limits, spec.u_min, spec.u_max, spec.dt, source=spec.limits_source,
                      allow_unstable=spec.allow_unstable, radius=spectral_radius(spec.A))


def _check_tables(kind: str, tables: dict[str, np.ndarray]) -> None:
    """Every coefficient the C will hold is a normal float32 or zero (none silently flushed or overflowed)."""
    for key, m in tables.items():
        mag = np.abs(np.asarray(m, float))
        bad = (mag > FLOAT32_MAX) | ((mag > 0.0) & (mag < FLOAT32_TINY)) | ~np.isfinite(mag)
        if np.any(bad):
            raise BuildError(
                f"{kind} realisation: coefficient {np.asarray(m, float)[bad].flat[0]:.3g} of table {key} is not a "
                "normal float32 number; scale the controller or choose another realisation"
            )


def _environment() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(templates_root())),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        autoescape=False,
    )
    env.globals["fixed_c"] = fixed_c  # the fixed C of templates/c (pygen.codegen.fixed_c)
    return env


def generate(spec: ControllerSpec) -> GeneratedCode:
    """Render ``NAME.h``, ``NAME.c`` and ``NAME.cdef.h`` plus the manifest for ``spec``.

    Parameters
    ----------
    spec : ControllerSpec
        The checked controller (:func:`pygen.codegen.spec.spec_from_matrices` and friends).

    Returns
    -------
    GeneratedCode

    Raises
    ------
    BuildError
        When a realised coefficient is not a normal float32 number, the
        arithmetic is unknown, q31 is asked for with loop-style code, or a
        numerical stage fails (named, with the controller it was working on).
    DesignError
        From :func:`safety_of` (an unstable A without ``allow_unstable``).
    """
    source = spec.provenance.get("source", "matrices")
    inputs = f"controller {spec.name!r} ({spec.A.shape[0]} states, from {source})"
    with numerical_stage("realisation and safety bounds", inputs, BuildError):
        r = realisation_of(spec)
        _check_tables(r.kind, {"F": r.F, "B": r.B, "C": r.C, "D": r.D, "trim": r.trim[None, :]})
        safety = safety_of(spec, r)
        _check_tables(r.kind, {"Q": safety.Q, "P": safety.P, "u_min": safety.u_min[None, :],
                               "u_max": safety.u_max[None, :]})
        prog = program_of(r, spec.style, safety)
        ctx = template_context(spec, r, prog)
        setpoint = setpoint_for(ctx["nu"], r.trim, safety.u_min, safety.u_max, spec.limits.max_tilt_deg)
        ctx.update(setpoint_context(setpoint if spec.arithmetic == "float32" else None))
    env = _environment()
    qprog = None
    choice(spec.arithmetic, ARITHMETICS, "arithmetic", error=BuildError)
    if spec.arithmetic == "q31":
        if spec.style != "straight":
            raise BuildError("q31 arithmetic is generated as straight-line code only (style 'straight')")
        files, qprog = render_q31(env, ctx, r, safety)
    else:
        files = {
            f"{spec.name}.h": env.get_template(TEMPLATE_H).render(ctx),
            f"{spec.name}.c": env.get_template(TEMPLATE_C).render(ctx),
            f"{spec.name}.cdef.h": env.get_template(TEMPLATE_CDEF).render(ctx),
        }
    setpoint_record = setpoint_manifest(setpoint) if ctx["setpoint"] else None
    manifest = build_manifest(spec, r, prog, files, qprog, setpoint_record)
    return GeneratedCode(files=files, manifest=manifest, realisation=r, program=prog, q31=qprog)
