"""Firmware in the loop for a design: ``pygen fil``'s work.

:func:`firmware_in_the_loop` designs the controller, emits its C and flies
each target's firmware image in its emulator against the host nonlinear plant
(:func:`host_sim.fil.run.run_fil`), in a temporary folder or in a kept work
directory that follows the output-directory rules of ``pygen build --out``.
"""
from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from host_sim.fil.run import run_fil
from host_sim.scenarios import Scenario
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import DesignConfig
from pygen.core.output_dir import OutputDir, write_output_dir
from pygen.design.pipeline import run_design

__all__ = ["FilReport", "MAX_STEPS", "firmware_in_the_loop"]

#: Most controller steps one target may fly, per transport: semihosting runs about 2,000-4,000
#: steps/s here (60,000: half a minute per target); over the UART QEMU sleeps in real time and
#: cortex-m3 managed about 25 steps/s (6,000, the paper scenario at 10 ms: about 4 minutes).
MAX_STEPS = {"semihosting": 60_000, "mavlink": 6_000}


@dataclass(frozen=True)
class FilReport:
    """The controller's C name and dt, and one ``FilResult.summary()`` per target."""

    name: str
    dt: float
    results: list[dict[str, Any]]


def _keep_only_files(tree: Path) -> None:
    """Drop the FIFOs and sockets a run leaves in its work folder: only its files are kept."""
    for path in sorted(tree.rglob("*"), reverse=True):
        if not (path.is_dir() or path.is_file()) or path.is_symlink():
            path.unlink()


def firmware_in_the_loop(cfg: DesignConfig, scenario: Scenario, targets: list[str], *, transport: str,
                         steps: int, keep: OutputDir | None = None,
                         log: Callable[[str], None] | None = None) -> FilReport:
    """Design ``cfg`` and fly ``steps`` steps of ``scenario`` on each target's firmware.

    Parameters
    ----------
    cfg : DesignConfig
        The design (its ``target.name`` names the C).
    scenario : Scenario
        What to fly.
    targets : list of str
        Firmware targets (:data:`pygen.toolchain.firmware.TARGETS`).
    transport : str
        ``semihosting`` or ``mavlink`` (the UART).
    steps : int
        Controller steps per target.
    keep : OutputDir, optional
        Keep builds and logs here (from :func:`pygen.core.output_dir.prepare_output_dir`);
        a temporary folder otherwise.
    log : callable, optional
        Called with the name of each stage as it starts (the design, then each target).

    Returns
    -------
    FilReport
        Per target: steps, differing force bits, latency, frames, wall time.
    """
    log = log or (lambda stage: None)
    log("designing")
    design = run_design(cfg)
    code = generate(spec_from_design(design, name=cfg.target.name))
    results: list[dict[str, Any]] = []

    def fly(work: Path) -> None:
        for t in targets:
            log(f"{t}: building the image, booting it and flying {steps} steps over {transport}")
            results.append(run_fil(t, code, design, work, transport=transport, steps=steps,
                                   scenario=scenario.name).summary())
        _keep_only_files(work)

    if keep is not None:
        write_output_dir(keep, fly)  # like build --out: only pygen's own files are ever replaced
    else:
        with tempfile.TemporaryDirectory(prefix="pygen-fil-") as work:
            fly(Path(work))
    return FilReport(name=code.manifest.name, dt=code.manifest.dt, results=results)
