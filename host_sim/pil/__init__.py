"""Processor-in-the-loop: run a target's controller object in the unicorn emulator.

=============  ======================================================================
``elf``        reading ELF32 files (sections, segments, symbols, mapping symbols)
``image``      the PIL image: ``pil_harness.c`` + the controller object + ``pil.ld.in``
``counter``    the native block counter (``pil_counter.c``) for the timed runs
``runner``     :class:`PilRunner`: the image in unicorn, bit-identity and timed runs
``inputs``     recorded closed-loop inputs and the bitwise comparison of outputs
=============  ======================================================================

Example
-------
>>> img = build_image("cortex-m4f", obj, include_dir, "hinf", out)   # doctest: +SKIP
>>> run = PilRunner(img, timing=True)                                # doctest: +SKIP
>>> times = run.run_timed(e)                                         # doctest: +SKIP
>>> times.summary()["cycles"]                                        # doctest: +SKIP
"""
from __future__ import annotations

from host_sim.pil.elf import ElfFile, ElfSection, ObjectSizes, object_sizes, read_elf
from host_sim.pil.error import PilError
from host_sim.pil.image import PilImage, build_image, compile_controller, step_stack_bytes
from host_sim.pil.inputs import RecordedInputs, first_difference, paper_inputs
from host_sim.pil.runner import PilRunner, StepTimes

__all__ = [
    "PilError",
    "ObjectSizes",
    "PilImage",
    "StepTimes",
    "RecordedInputs",
    "PilRunner",
    "ElfSection",
    "ElfFile",
    "read_elf",
    "object_sizes",
    "step_stack_bytes",
    "compile_controller",
    "build_image",
    "paper_inputs",
    "first_difference",
]
