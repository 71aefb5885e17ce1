"""Report section 9: the C flown through MuJoCo's rigid-body quadrotor beside pygen's own vehicle model.

:func:`mujoco_data` flies the paper pulses with the C of section 8's two designs
(:func:`pygen.analysis.report.vehicle.vehicle_designs`) and the paper's design
(``alt_form`` when the main design is not it) through MuJoCo (``docs/mujoco.md``) and
through pygen's nonlinear plant with its ``[vehicle]`` quadrotor model, and runs a
Monte Carlo of the one solved through the vehicle through MuJoCo on the same dask cluster and samples as section 8's quadrotor campaign
(each sample its own payload, cable, damping, attitude bandwidth, motor lag and delay).
:func:`mujoco_prose` writes the section.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable

from host_sim.metrics import compute_metrics
from host_sim.mujoco_sim.flight import CSetpoint, fly
from host_sim.plant_fast import nonlinear_plant
from host_sim.scenarios import get_scenario
from host_sim.controllers import CController
from host_sim.simulate import SimulationError, simulate
from pygen.analysis.closed_loop import divergence
from pygen.analysis.mujoco_flight import mujoco_vehicle
from pygen.analysis.report.document import Doc, triple
from pygen.analysis.report.paper import AXES
from pygen.analysis.report.study import Study, swing
from pygen.analysis.report.vehicle import TARGET_STABLE, quadrotor, vehicle_designs
from pygen.analysis.robustness import STABILITY_RULE, TRACKING_RULE, McResult, percentiles, run_monte_carlo
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.design.pipeline import Design

__all__ = ["MujocoData", "mujoco_data", "mujoco_prose"]



@dataclass
class MujocoData:
    """Section 9: ``data`` for ``report.json`` and the MuJoCo Monte Carlo's result."""

    data: dict[str, Any]
    monte_carlo: McResult


def _row(result: Any, params: Any) -> dict[str, Any]:
    why = divergence(result)
    if why:
        return {"diverged": why}
    m = compute_metrics(result, params)
    by = {p.axis: p for p in m.pulses}
    return {"diverged": None, "overshoot": [by[a].overshoot for a in AXES],
            "settling": [by[a].settling_time for a in AXES], "peak_swing": swing(m)}


def _pulses(design: Design) -> dict[str, Any]:
    """The paper pulses by ``design``'s C through MuJoCo and through pygen's vehicle model."""
    cfg = design.config
    code = generate(spec_from_design(design))
    sc = get_scenario("paper")
    out = {}
    for engine in ("mujoco", "pygen"):
        try:
            if engine == "mujoco":
                r = fly(CController.from_code(code), CSetpoint.from_code(code), mujoco_vehicle(cfg), sc)
            else:
                r = simulate(CController.from_code(code), nonlinear_plant(cfg.plant, quadrotor(cfg)), sc)
        except SimulationError as exc:
            out[engine] = {"diverged": str(exc)}
            continue
        out[engine] = _row(r, cfg.plant)
    return out


def mujoco_data(study: Study, mc: int, seed: int, jobs: int,
                progress: Callable[[int, int], None] | None = None, scheduler: str | None = None,
                pair: tuple[dict[str, Design], dict[str, str], str] | None = None) -> MujocoData:
    """Pulses of the three designs in both engines and the MuJoCo Monte Carlo (see the module).
    ``pair`` is section 8's :attr:`~pygen.analysis.report.vehicle.VehicleData.designs` (designed
    here when not given)."""
    cfg = study.cfg
    pair, labels, flown = vehicle_designs(study) if pair is None else pair
    designs = {**pair, "alt_form": study.designs["alt_form"]}
    labels = {**labels, "alt_form": "paper's design"}
    inner = designs[flown]
    cases = {flown: (generate(spec_from_design(inner)), inner.discrete)}
    result = run_monte_carlo(cases, cfg.plant, mc, seed, jobs, progress=progress, scheduler=scheduler,
                             vehicle=quadrotor(cfg), engine="mujoco", limits=cfg.limits)[flown]
    data = {
        "vehicle": dataclasses.asdict(quadrotor(cfg)),
        "designs": labels,
        "flown": flown,
        "pulses": {k: _pulses(d) for k, d in designs.items()},
        "monte_carlo": {"n": result.n, "fraction_stable": result.fraction_stable,
                        "fraction_tracking": result.fraction_tracking, "target_stable": TARGET_STABLE,
                        **{f"{k}_pct": percentiles(result.column(k)) for k in
                           ("peak_swing_deg", "rms_swing_deg", "final_error", "rms_error", "max_abs_z")},
                        "failed": [o.sample.index for o in result.failed],
                        "not_stable": [o.sample.index for o in result.outcomes if not o.stable],
                        "jobs": result.jobs, "seconds": result.seconds},
    }
    return MujocoData(data=data, monte_carlo=result)


def mujoco_prose(doc: Doc, md: MujocoData, mc: int, seed: int, quadrotor_mc: McResult | None = None) -> None:
    """Section 9: both engines on the paper pulses, and the MuJoCo Monte Carlo beside section 8's."""
    data = md.data
    v = data["vehicle"]
    doc.h(2, "9. Through MuJoCo's rigid-body quadrotor")
    doc.p("The same C flown through MuJoCo (`pygen sim --engine mujoco`, `docs/mujoco.md`): a rigid body of "
          f"{v['inertia'][0]:g} / {v['inertia'][1]:g} / {v['inertia'][2]:g} kg m^2 with four rotors "
          f"({v['arm_length']:g} m arms, first-order lag {1e3 * v['motor_tau']:g} ms, mixer), an attitude controller "
          "(quaternion error, rate PI with D on the measured rate, gains placed at the `[vehicle]` model's poles: "
          f"{v['attitude_bandwidth']:g} rad/s, damping {v['attitude_damping']:g}), the cable a ball-jointed rigid "
          f"link, its damping a force on the load ({v['cable_damping']}), the velocity measured "
          f"{1e3 * v['delay']:g} ms late; MuJoCo steps at 1 ms. Beside it, pygen's nonlinear plant through its "
          "`[vehicle]` quadrotor model (section 8). The paper pulses:")
    rows = []
    for key, label in data["designs"].items():
        for engine, name in (("mujoco", "MuJoCo"), ("pygen", "pygen vehicle model")):
            p = data["pulses"][key][engine]
            if p["diverged"]:
                rows.append([label, name, f"diverged: {p['diverged']}", "-", "-"])
            else:
                rows.append([label, name, triple(p["overshoot"], ".3f"), triple(p["settling"], ".1f"),
                             f"{p['peak_swing']:.1f}"])
    doc.table(["design", "engine", "overshoot x / y / z [m/s]", "2 % settling x / y / z [s]", "peak swing [deg]"],
              rows)
    r = md.monte_carlo
    verdict = "meets" if r.fraction_stable >= TARGET_STABLE else "**misses**"
    doc.p(f"MuJoCo Monte Carlo: the {data['designs'][data['flown']]}'s C on {mc} samples drawn as in section 8 (seed {seed}; the "
          "same payloads, cables, damping, inner loops, wind and noise when the counts are equal), each flown "
          "through MuJoCo with "
          f"its own attitude bandwidth, motor lag and delay (rounded to 1 ms). **Stable**: {STABILITY_RULE}. "
          f"**Tracking**: {TRACKING_RULE}. Fraction stable {r.fraction_stable:.3f}: {verdict} the target of "
          f"{TARGET_STABLE:.0%}. {r.n} runs in {r.seconds:.1f} s with {r.jobs} worker process(es) "
          f"({r.n / max(r.seconds, 1e-9):.1f} samples/s, cluster start included).")
    if r.failed:
        doc.p(f"**{len(r.failed)} sample(s) failed**: "
              + "; ".join(f"sample {o.sample.index}: {o.reason}" for o in r.failed[:5]))
    header = ["engine", "samples", "fraction stable", "fraction tracking", "peak swing [deg] p5 / p50 / p95 / max",
              "RMS swing [deg] p5 / p50 / p95 / max", "final error [m/s] p5 / p50 / p95 / max",
              "RMS velocity error [m/s] p5 / p50 / p95 / max"]
    rows = []
    for label, res in (("MuJoCo", r), ("pygen vehicle model (section 8)", quadrotor_mc)):
        if res is None:
            continue
        rows.append([label, f"{res.n}", f"{res.fraction_stable:.3f}", f"{res.fraction_tracking:.3f}",
                     triple(percentiles(res.column("peak_swing_deg")), ".1f"),
                     triple(percentiles(res.column("rms_swing_deg")), ".1f"),
                     triple(percentiles(res.column("final_error")), ".3f"),
                     triple(percentiles(res.column("rms_error")), ".3f")])
    doc.table(header, rows)
