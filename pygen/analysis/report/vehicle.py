"""Report section 8: the controller between a velocity loop and a real quadrotor.

Two designs side by side (:func:`vehicle_designs`): when the main design is solved
through the ``[vehicle]`` attitude loop and motor lag (``synthesis.inner_loop =
true``, the default), beside it the point-mass design of the ``mission`` weights;
when the main design is a point-mass one, beside it an inner-loop design that
lowers the horizontal W_S bandwidth to :data:`INNER_LOOP_W_BS_XY` (0.05 rad/s
leaves the x/y disk phase margin through the default inner loop at 22 deg, the
paper's 0.024 at 30.1 deg, 0.012 at 36.6 deg). The inner-loop one of the two is
the one the quadrotor Monte Carlo flies, and the one set beside the per-axis PID
baseline (:mod:`pygen.analysis.pid`, its stored gains) over the payload x vehicle
corners (:func:`pygen.analysis.vehicle_corners.check_corners`).

:func:`vehicle_data` measures, per design: the sampled-loop margins per axis
without and with the inner loop (:mod:`pygen.design.margins`, as ``pygen
design`` prints them), the paper pulses flown by the C on the nonlinear plant
through the quadrotor of ``[vehicle]``, and a quadrotor Monte Carlo of the
inner-loop design, every sample with its own attitude bandwidth, motor lag
and delay (:func:`pygen.analysis.robustness.run_monte_carlo` with ``vehicle``).
:func:`vehicle_prose` writes the section from that data.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable

from host_sim.metrics import compute_metrics
from host_sim.plant_fast import nonlinear_plant
from host_sim.scenarios import get_scenario
from host_sim.controllers import CController
from host_sim.simulate import SimulationError, simulate
from pygen.analysis.report.document import Doc, fmt, triple
from pygen.analysis.report.paper import AXES
from pygen.analysis.pid import DELAY_FLOOR, PHASE_FLOOR_DEG, TUNED, pid_controller
from pygen.analysis.report.study import Study, swing, variant
from pygen.analysis.vehicle_corners import check_corners
from pygen.analysis.robustness import (
    QUADROTOR_SUBSTEPS, STABILITY_RULE, TRACKING_RULE, VEHICLE_RANGES, McResult, percentiles, run_monte_carlo,
)
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import DesignConfig, SynthesisSpec, VehicleSpec
from pygen.design.pipeline import Design, run_design
from pygen.design.summary import margins_to_json

__all__ = ["INNER_LOOP_W_BS_XY", "TARGET_STABLE", "VehicleData", "inner_loop_config", "quadrotor", "vehicle_designs",
           "vehicle_data", "vehicle_prose"]

#: Horizontal W_S bandwidth [rad/s] of the report's inner-loop design (see the module docstring).
INNER_LOOP_W_BS_XY = 0.012
#: The issue's target for the quadrotor Monte Carlo: fraction of samples stable.
TARGET_STABLE = 0.99
#: The point-mass design set beside a main design that is solved through the vehicle.
POINT_MASS_PRESET = "mission"


def inner_loop_config(cfg: DesignConfig) -> DesignConfig:
    """``cfg`` itself when it already designs with the inner loop, else ``cfg`` with
    ``synthesis.inner_loop = true`` and the horizontal W_S bandwidth :data:`INNER_LOOP_W_BS_XY`."""
    if cfg.synthesis.inner_loop:
        return cfg
    w_bs = [INNER_LOOP_W_BS_XY, INNER_LOOP_W_BS_XY, float(cfg.weights.w_bs[2])]
    return variant(cfg, synthesis={"inner_loop": True}, weights={"w_bs": w_bs})


def vehicle_designs(study: Study) -> tuple[dict[str, Design], dict[str, str], str]:
    """The section's two designs by key, their labels, and the key of the one solved through the vehicle.

    A main design solved through the vehicle is set beside the point-mass design of the
    :data:`POINT_MASS_PRESET` weights (key ``point_mass``); a point-mass main design beside
    :func:`inner_loop_config` (key ``inner_loop``).
    """
    main = study.designs["main"]
    if main.config.synthesis.inner_loop:
        point_mass = {"inner_loop": False, "disturbance_gain": SynthesisSpec().disturbance_gain}
        other = run_design(variant(study.cfg, preset=POINT_MASS_PRESET, synthesis=point_mass,
                                   reference={"enabled": False}))
        return ({"main": main, "point_mass": other},
                {"main": "default design (through the vehicle)",
                 "point_mass": f"point-mass design ('{POINT_MASS_PRESET}' weights)"}, "main")
    return ({"main": main, "inner_loop": run_design(inner_loop_config(study.cfg))},
            {"main": "default design (ideal plant)", "inner_loop": "inner-loop design"}, "inner_loop")


def quadrotor(cfg: DesignConfig) -> VehicleSpec:
    """The config's ``[vehicle]`` as a quadrotor (whatever its ``model``)."""
    return dataclasses.replace(cfg.vehicle, model="quadrotor")


@dataclass
class VehicleData:
    """Section 8: ``data`` for ``report.json``, the quadrotor Monte Carlo's result and the section's
    designs as :func:`vehicle_designs` gave them (section 9 flies the same ones)."""

    data: dict[str, Any]
    monte_carlo: McResult
    designs: tuple[dict[str, Design], dict[str, str], str]


def _pulse_row(design: Design, vehicle: VehicleSpec) -> dict[str, Any]:
    """The paper pulses flown by ``design``'s C through ``vehicle`` (nonlinear plant, 1 ms steps)."""
    params = design.config.plant
    ctrl = CController.from_code(generate(spec_from_design(design)))
    try:
        result = simulate(ctrl, nonlinear_plant(params, vehicle), get_scenario("paper"))
    except SimulationError as exc:
        return {"diverged": str(exc)}
    m = compute_metrics(result, params)
    by = {p.axis: p for p in m.pulses}
    return {"diverged": None, "overshoot": [by[a].overshoot for a in AXES],
            "settling": [by[a].settling_time for a in AXES], "peak_swing": swing(m), "peak_force": m.peak_force}


def _mc_entry(r: McResult) -> dict[str, Any]:
    return {"n": r.n, "fraction_stable": r.fraction_stable, "fraction_tracking": r.fraction_tracking,
            "target_stable": TARGET_STABLE, "meets_target": r.fraction_stable >= TARGET_STABLE,
            "peak_swing_pct": percentiles(r.column("peak_swing_deg")),
            "rms_swing_pct": percentiles(r.column("rms_swing_deg")),
            "final_error_pct": percentiles(r.column("final_error")),
            "rms_error_pct": percentiles(r.column("rms_error")),
            "max_abs_z_pct": percentiles(r.column("max_abs_z")),
            "failed": [o.sample.index for o in r.failed], "not_stable": [o.sample.index for o in r.outcomes
                                                                          if not o.stable],
            "jobs": r.jobs, "seconds": r.seconds, "substeps": QUADROTOR_SUBSTEPS,
            "samples": [dataclasses.asdict(o) for o in r.outcomes]}


def vehicle_data(study: Study, mc: int, seed: int, jobs: int,
                 progress: Callable[[int, int], None] | None = None, scheduler: str | None = None) -> VehicleData:
    """Margins, quadrotor paper pulses of both designs and the quadrotor Monte Carlo (see the module)."""
    cfg = study.cfg
    designs, labels, flown = vehicle_designs(study)
    vehicle = quadrotor(cfg)
    inner = designs[flown]
    cases = {flown: (generate(spec_from_design(inner)), inner.discrete)}
    result = run_monte_carlo(cases, cfg.plant, mc, seed, jobs, progress=progress, scheduler=scheduler,
                             vehicle=vehicle)[flown]
    v = dataclasses.asdict(vehicle)
    data = {
        "vehicle": v,
        "designs": labels,
        "flown": flown,
        "inner_loop_w_bs": list(inner.config.weights.w_bs),
        "margins": {k: margins_to_json(d) for k, d in designs.items()},
        "pulses": {k: _pulse_row(d, vehicle) for k, d in designs.items()},
        "baselines": _baselines(inner, vehicle),
        "monte_carlo": _mc_entry(result),
    }
    return VehicleData(data=data, monte_carlo=result, designs=(designs, labels, flown))


def _baselines(inner: Design, vehicle: VehicleSpec) -> dict[str, Any]:
    """The inner-loop design and the stored PID gains through ``vehicle`` at the payload x vehicle corners."""
    cfg = dataclasses.replace(inner.config, vehicle=vehicle)
    dt = inner.discrete.dt
    gains = (TUNED["x"], TUNED["x"], TUNED["z"])
    return {"hinf": dataclasses.asdict(check_corners(cfg, inner.discrete.sys, dt)),
            "pid": dataclasses.asdict(check_corners(cfg, pid_controller(gains, dt), dt)),
            "pid_gains": {a: dataclasses.asdict(TUNED[a]) for a in ("x", "z")},
            "delay_floor": dict(DELAY_FLOOR), "phase_floor_deg": PHASE_FLOOR_DEG}


def _margin_rows(data: dict[str, Any]) -> list[list[str]]:
    rows = []
    for key, label in data["designs"].items():
        for loop in data["margins"][key]["loops"]:
            for a in loop["axes"]:
                rows.append([label, loop["label"], a["axis"], "yes" if a["stable"] else "**no**",
                             fmt(a["disk_phase_margin_deg"], ".1f"), fmt(a["disk_gain_margin"], ".2f"),
                             fmt(_ms(a["delay_margin"]), ".1f"), fmt(_ms(a["critical_delay"]), ".1f")])
    return rows


def _ms(v: float | None) -> float | None:
    return None if v is None else 1e3 * v


def vehicle_prose(doc: Doc, vd: VehicleData, mc: int, seed: int) -> None:
    """Section 7: the vehicle, the margins table, the quadrotor pulses, the quadrotor Monte Carlo."""
    data, v = vd.data, vd.data["vehicle"]
    doc.h(2, "8. Through a quadrotor's inner loop")
    flown = data["designs"][data["flown"]]
    doc.p(f"The `[vehicle]` quadrotor: attitude loop of order {v['attitude_order']} at {v['attitude_bandwidth']:g} "
          f"rad/s, damping {v['attitude_damping']:g}; motor lag {1e3 * v['motor_tau']:g} ms; velocity measured "
          f"{1e3 * v['delay']:g} ms late. The {flown} is solved for the plant through that inner loop "
          f"(`synthesis.inner_loop = true`, horizontal W_S bandwidth w_bs = {triple(data['inner_loop_w_bs'], 'g')} "
          "rad/s). Margins of the sampled loop per axis, loop broken at each plant input (symmetric disk; delay "
          "margin PM / crossover; critical delay: the smallest extra delay the exact sampled loop does not survive):")
    doc.table(["design", "loop", "axis", "stable", "disk phase [deg]", "disk gain [x]", "delay margin [ms]",
               "critical delay [ms]"], _margin_rows(data))
    rows = []
    for key, label in data["designs"].items():
        p = data["pulses"][key]
        if p["diverged"]:
            rows.append([label, f"diverged: {p['diverged']}", "-", "-"])
        else:
            rows.append([label, triple(p["overshoot"], ".3f"), triple(p["settling"], ".1f"), f"{p['peak_swing']:.1f}"])
    doc.p("The paper pulses flown by the C through that quadrotor (nonlinear plant, force limits as configured, "
          "1 ms plant steps):")
    doc.table(["design", "overshoot x / y / z [m/s]", "2 % settling x / y / z [s]", "peak swing [deg]"], rows)
    _baseline_prose(doc, data["baselines"], flown)
    _monte_carlo_prose(doc, data["monte_carlo"], vd.monte_carlo, mc, seed, flown)


def _baseline_prose(doc: Doc, b: dict[str, Any], flown: str) -> None:
    h, p = b["hinf"], b["pid"]
    g = b["pid_gains"]
    doc.p(f"Beside the {flown}, the per-axis PID baseline (`python -m pygen.analysis.pid`: u = kp e + ki int e + kd "
          f"de/dt through a {1e3 * g['x']['tf']:g} ms derivative filter, ZOH-sampled; x/y kp {g['x']['kp']:.4g}, "
          f"ki {g['x']['ki']:.4g}, kd {g['x']['kd']:.4g}; z kp {g['z']['kp']:.4g}, ki {g['z']['ki']:.4g}, kd "
          f"{g['z']['kd']:.4g}; tuned for the slowest decay over the payloads with floors of "
          f"{1e3 * b['delay_floor']['x']:g} / {1e3 * b['delay_floor']['z']:g} ms of extra delay and "
          f"{b['phase_floor_deg']:g} deg of disk phase). Both through the same vehicle, worst over the nominal "
          f"payload and its 8 corners at the configured vehicle; stable corners over the {h['corners']} payload x "
          "vehicle corners. The LQR of section 4 feeds back the swing angles, which this loop does not measure: it "
          "has no row here.")
    rows = [[a, f"{h['decay'][a]:.3f}", f"{p['decay'][a]:.3f}", f"{1e3 * h['extra_delay'][a]:.1f}",
             f"{1e3 * p['extra_delay'][a]:.1f}", f"{h['disk_phase_deg'][a]:.1f}", f"{p['disk_phase_deg'][a]:.1f}"]
            for a in "xyz"]
    doc.table(["axis", "slowest decay H-inf [1/s]", "slowest decay PID [1/s]", "extra delay margin H-inf [ms]",
               "extra delay margin PID [ms]", "disk phase H-inf [deg]", "disk phase PID [deg]"], rows)
    doc.p(f"A 1 N force in x from 5 s leaves |v_x| = {h['wind_error']:.3g} m/s (H-infinity) and "
          f"{p['wind_error']:.3g} m/s (PID) at 20 s; stable payload x vehicle corners: {h['stable_corners']} and "
          f"{p['stable_corners']} of {h['corners']}.")


def _monte_carlo_prose(doc: Doc, e: dict[str, Any], r: McResult, mc: int, seed: int, flown: str) -> None:
    ranges = ", ".join(f"{k} ~ U({lo:g}, {hi:g})" for k, (lo, hi) in VEHICLE_RANGES.items())
    verdict = "meets" if e["meets_target"] else "**misses**"
    doc.p(f"Quadrotor Monte Carlo: the {flown}'s C on {mc} samples drawn as in section 5 "
          f"(seed {seed}; the same plants, wind and noise when the counts are equal), each flown through the quadrotor with its own inner loop "
          f"({ranges}; rad/s and s), plant step dt / {e['substeps']} (the delay rounded to it; the linearised "
          f"check is the exact sampled loop through the linear inner loop with that delay). **Stable**: "
          f"{STABILITY_RULE}. **Tracking**: {TRACKING_RULE}. Fraction stable {r.fraction_stable:.3f}: {verdict} "
          f"the target of {TARGET_STABLE:.0%}. {r.n} runs in {r.seconds:.1f} s with {r.jobs} worker process(es) "
          f"({r.n / max(r.seconds, 1e-9):.0f} samples/s, cluster start included; issue 13 asks for 10,000 "
          "samples in at most 2 min on two cores).")
    if r.failed:
        doc.p(f"**{len(r.failed)} sample(s) failed**: "
              + "; ".join(f"sample {o.sample.index}: {o.reason}" for o in r.failed[:5]))
    doc.table(["samples", "fraction stable", "fraction tracking", "peak swing [deg] p5 / p50 / p95 / max",
               "RMS swing [deg] p5 / p50 / p95 / max", "final error [m/s] p5 / p50 / p95 / max",
               "RMS velocity error [m/s] p5 / p50 / p95 / max"],
              [[f"{r.n}", f"{r.fraction_stable:.3f}", f"{r.fraction_tracking:.3f}", triple(e["peak_swing_pct"], ".1f"),
                triple(e["rms_swing_pct"], ".1f"), triple(e["final_error_pct"], ".3f"),
                triple(e["rms_error_pct"], ".3f")]])
