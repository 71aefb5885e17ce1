"""One target end to end: build the FIL image, boot it, close the loop, compare.

The comparison replays the controller inputs the firmware formed (``r - v`` of the
setpoint it says it used, in float32) through the host C build of the same generated
code and counts differing force bits and statuses.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pygen.core.errors import ConfigError, choice
from pygen.toolchain.firmware import TARGETS

from host_sim.plant_fast import nonlinear_plant
from host_sim.scenarios import get_scenario, scenario_signals
from host_sim.controllers import CController
from host_sim.fil.lpc2148 import run_unicorn
from host_sim.fil.images import TRANSPORTS, FilImage, SlowStep, build_fil_image
from host_sim.fil.plant import HostLoop, LinkFault, LoopRecord
from host_sim.fil.protocol import HostLink
from host_sim.fil.qemu import EmulatorRun, run_qemu

__all__ = ["FilResult", "run_fil", "write_controller", "trace_digest", "host_forces"]


@dataclass(frozen=True)
class FilResult:
    """Figures of one FIL run (``summary()`` is what ``pygen fil`` prints)."""

    target: str
    transport: str
    emulator: str
    steps: int
    differing_force_bits: int
    differing_steps: int
    status_mismatches: int
    boot_wall_s: float
    boot_instructions: int | None
    latency_counts: tuple[int, int, int]  # min, median, max tick timer counts, tick -> force write
    latency_instructions: tuple[int, int, int]
    overruns: int
    late_ticks: int
    bad_frames: int
    missing_frames: int
    host_bad_frames: int
    tx_interrupt_bytes: int | None  # UART bytes sent from the transmit interrupt (lpc2148 model)
    clock_fault: int
    wall_s: float
    digest: str
    differences: str
    identical_objects: tuple[str, ...]
    record: LoopRecord = field(repr=False, compare=False)

    def summary(self) -> dict[str, Any]:
        """The figures as plain JSON-able data (what ``pygen fil`` prints)."""
        return {
            "target": self.target, "transport": self.transport, "emulator": self.emulator,
            "steps": self.steps, "differing_force_bits": self.differing_force_bits,
            "differing_steps": self.differing_steps, "status_mismatches": self.status_mismatches,
            "boot_wall_ms": round(self.boot_wall_s * 1e3, 1), "boot_instructions": self.boot_instructions,
            "latency_counts": list(self.latency_counts), "latency_instructions": list(self.latency_instructions),
            "overruns": self.overruns, "late_ticks": self.late_ticks, "bad_frames": self.bad_frames,
            "missing_frames": self.missing_frames, "host_bad_frames": self.host_bad_frames,
            "tx_interrupt_bytes": self.tx_interrupt_bytes,
            "clock_fault": self.clock_fault, "wall_s": round(self.wall_s, 3),
            "steps_per_s": round(self.steps / self.wall_s) if self.wall_s > 0 else None,
            "trace_sha256": self.digest, "image_differences": self.differences,
            "identical_objects": list(self.identical_objects),
        }


def write_controller(code: Any, directory: Path) -> Path:
    """Write the generated files as ``pygen build`` does; returns the folder."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    for fname, text in code.files.items():
        (directory / fname).write_text(text, encoding="utf-8")
    return directory


def trace_digest(rec: LoopRecord) -> str:
    """SHA-256 of forces, statuses, tick numbers and latencies: equal digests, equal runs."""
    h = hashlib.sha256()
    for arr in (rec.force.view(np.uint32), rec.target.view(np.uint32), rec.status, rec.tick, rec.tick_now,
                rec.tick_age, rec.in_seq, rec.flags, rec.overruns, rec.bad_frames, rec.missing_frames):
        h.update(np.ascontiguousarray(arr, dtype=np.int64).tobytes())
    return h.hexdigest()


def host_forces(code: Any, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The host C controller's forces and statuses for inputs ``e`` (float32, from reset)."""
    ctrl = CController.from_code(code)
    ctrl.reset()
    u = np.empty((len(e), 3), dtype=np.float32)
    st = np.empty(len(e), dtype=np.int32)
    for k, row in enumerate(e):
        u[k] = ctrl.step(row)
        st[k] = ctrl.last_status
    return u, st


def _run_emulator(target: str, image: FilImage, loop: HostLoop, workdir: Path, pll_locks: bool) -> EmulatorRun:
    if target == "lpc2148":
        return run_unicorn(image.image.elf, image.transport, loop, pll_locks=pll_locks)
    return run_qemu(target, image.image.elf, image.transport, loop, workdir)


def run_fil(target: str, code: Any, design: Any, workdir: Path, *, transport: str = "semihosting",
            steps: int | None = None, scenario: str = "paper", faults: dict[int, LinkFault] | None = None,
            slow: SlowStep | None = None, pll_locks: bool = True) -> FilResult:
    """Build, boot and fly ``target`` for ``steps`` controller steps of ``scenario``.

    Parameters
    ----------
    target : str
        ``lpc2148``, ``cortex-m3`` or ``cortex-m4f``.
    code : pygen.codegen.render.GeneratedCode
        The generated controller (as ``pygen build`` emits it).
    design : pygen.design.pipeline.Design
        Its design (plant parameters for the host nonlinear plant).
    workdir : pathlib.Path
        Build and run folder.
    transport : str
        ``semihosting`` (deterministic) or ``mavlink`` (MAVLink on the shipped UART driver).
    steps : int, optional
        Controller steps to run (default: the whole scenario).
    scenario : str
        A :data:`host_sim.scenarios.SCENARIOS` name.
    faults : dict, optional
        Row -> ``"drop"`` or a bad-frame class (:data:`host_sim.fil.protocol.BAD_FRAMES`) for
        that row's velocity frame.
    slow : SlowStep, optional
        Build the deliberately slow variant (overrun test).
    pll_locks : bool
        lpc2148 only: ``False`` models a PLL that never locks (clock fallback test).

    Returns
    -------
    FilResult
    """
    if target not in TARGETS:  # "all" is expanded by the caller (pygen fil), one target per run here
        raise ConfigError(f"unknown target {target!r}; choose one of {', '.join(TARGETS)}, all")
    choice(transport, TRANSPORTS, "transport")
    workdir = Path(workdir)
    name = code.manifest.name
    dt = float(code.manifest.dt)
    flown = get_scenario(scenario)
    signals = scenario_signals(flown, dt)
    steps = signals.n if steps is None else int(steps)
    link = design.config.mavlink
    loop = HostLoop(nonlinear_plant(design.config.plant), signals, steps, faults, scenario=flown,
                    link=HostLink(link.system_id, link.autopilot_component, link.component_id))
    controller_dir = write_controller(code, workdir / "controller")
    image = build_fil_image(target, controller_dir, name, dt, workdir / target / transport, transport, slow,
                            mavlink=link)
    run = _run_emulator(target, image, loop, workdir / target / transport / "run", pll_locks)
    rec = loop.record(run.host_bad_frames)
    u, st = host_forces(code, rec.e)
    xor = u.view(np.uint32) ^ rec.force.view(np.uint32)
    bits = int(np.unpackbits(xor.view(np.uint8)).sum())
    # status and latency come with the board's status round, one item per step
    known = rec.reported == "st"
    age = rec.tick_age[rec.reported == "lat"]
    if age.size == 0:
        age = np.zeros(1, dtype=np.int64)
    lat = (int(age.min()), int(np.median(age)), int(age.max()))
    return FilResult(
        target=target, transport=transport, emulator=run.command.split()[0] if run.command else "",
        steps=len(rec.tick), differing_force_bits=bits, differing_steps=int(np.count_nonzero(xor.any(axis=1))),
        status_mismatches=int(np.count_nonzero((st != rec.status) & known)), boot_wall_s=run.boot_wall_s,
        boot_instructions=run.boot_instructions, latency_counts=lat,
        latency_instructions=tuple(int(round(v / run.counts_per_instruction)) for v in lat),
        overruns=int(rec.overruns[-1]), late_ticks=rec.late_ticks, bad_frames=int(rec.bad_frames[-1]),
        missing_frames=int(rec.missing_frames[-1]), host_bad_frames=run.host_bad_frames,
        tx_interrupt_bytes=run.tx_interrupt_bytes, clock_fault=rec.clock_fault, wall_s=run.wall_s, digest=trace_digest(rec),
        differences=image.differences, identical_objects=image.identical_objects, record=rec,
    )
