"""The designs a report compares and the fresh closed-loop runs of their generated C.

:func:`make_study` runs the main design, one per other weight preset and one
with the other synthesis formulation; :class:`Study` caches the C generated
for each (with force limits on or off) and runs it against the linear or the
nonlinear plant. :func:`time_domain_runs` flies the paper's pulses for every
design, limit setting and plant: the runs sections 2-4 share.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from host_sim.metrics import Metrics, compute_metrics
from host_sim.plant_fast import linear_plant, nonlinear_plant
from host_sim.scenarios import Scenario, get_scenario
from host_sim.controllers import CController
from host_sim.simulate import simulate
from pygen.analysis.report.paper import RECOVERY_BAND
from pygen.codegen.render import GeneratedCode, generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import WEIGHT_PRESETS, DesignConfig, config_from_dict, config_to_dict
from pygen.core.limits import force_limits
from pygen.core.linearise import LinearPlant, numeric_jacobians, reduce_to_velocity_model
from pygen.core.model import PlantParams
from pygen.design.pipeline import Design, run_design

__all__ = [
    "Study", "Runs", "make_study", "design_table", "time_domain_runs", "variant", "limits_label",
    "zero_thrust_plant", "recovery_time", "swing", "pulse",
]

#: One fresh closed-loop run: the simulation and its metrics.
Run = tuple[Any, Metrics]  # (host_sim.simulate.SimResult, Metrics)


@dataclass
class Study:
    """The report's designs, keyed ``main``, each other preset's name and ``alt_form``.

    ``presets`` lists the main preset first; ``preset_key`` maps a preset to
    its design's key. C code is generated once per (key, saturation).
    """

    cfg: DesignConfig
    designs: dict[str, Design]
    presets: list[str]
    preset_key: dict[str, str]
    _codes: dict[tuple[str, bool], GeneratedCode] = field(default_factory=dict, repr=False)

    def code(self, key: str, saturation: bool) -> GeneratedCode:
        """The generated C of design ``key`` with force limits on or off (cached)."""
        k = (key, saturation)
        if k not in self._codes:
            self._codes[k] = generate(spec_from_design(_with_limits(self.designs[key], saturation)))
        return self._codes[k]

    def run_c(self, key: str, saturation: bool, plant_kind: str, scenario: Scenario,
              params: PlantParams | None = None) -> Run:
        """A fresh run of design ``key``'s C on the ``linear`` or ``nonlinear`` plant."""
        design = self.designs[key]
        params = params or design.config.plant
        plant = nonlinear_plant(params) if plant_kind == "nonlinear" else linear_plant(design.plant, params)
        result = simulate(CController.from_code(self.code(key, saturation)), plant, scenario)
        return result, compute_metrics(result, params)


@dataclass
class Runs:
    """The paper-pulse runs: ``by_preset[(preset, saturation, plant)]`` for every
    preset's design and ``paper_form[(saturation, plant)]`` for the paper's own
    formulation when the main design uses another one (empty otherwise)."""

    by_preset: dict[tuple[str, bool, str], Run]
    paper_form: dict[tuple[bool, str], Run]


def variant(cfg: DesignConfig, preset: str | None = None, **sections: dict) -> DesignConfig:
    """``cfg`` with a weight preset's defaults and/or section values replaced."""
    raw = config_to_dict(cfg)
    if preset is not None and preset != cfg.weights.preset:
        raw["weights"] = {"preset": preset}
    for name, values in sections.items():
        raw[name].update(values)
    return config_from_dict(raw)


def _with_limits(design: Design, saturation: bool) -> Design:
    cfg = design.config
    lim = dataclasses.replace(cfg.limits, saturation=saturation)
    return dataclasses.replace(design, config=dataclasses.replace(cfg, limits=lim))


def make_study(cfg: DesignConfig) -> Study:
    """Run the main design, one per other weight preset and the other formulation's."""
    other_form = "disturbance" if cfg.synthesis.formulation == "paper" else "paper"
    presets = [cfg.weights.preset] + [p for p in WEIGHT_PRESETS if p != cfg.weights.preset]
    designs: dict[str, Design] = {"main": run_design(cfg)}
    # The other designs fly the paper's pulses unshaped (section 7 shapes the main one): no shaper LP.
    unshaped = {"enabled": False}
    for p in presets[1:]:
        designs[p] = run_design(variant(cfg, preset=p, reference=unshaped))
    # The paper's own design beside a default that is not it: its weights and its formulation.
    alt = (variant(cfg, preset="paper", synthesis={"formulation": "paper"}, reference=unshaped)
           if other_form == "paper" else variant(cfg, synthesis={"formulation": other_form}, reference=unshaped))
    designs["alt_form"] = run_design(alt)
    preset_key = {presets[0]: "main", **{p: p for p in presets[1:]}}
    return Study(cfg=cfg, designs=designs, presets=presets, preset_key=preset_key)


def design_table(study: Study) -> dict[str, dict[str, Any]]:
    """Per design: gamma, preset, formulation, orders, dt and the uncapped norm (JSON-able)."""
    return {
        k: {"gamma": d.synthesis.gamma, "preset": d.config.weights.preset,
            "formulation": d.config.synthesis.formulation, "order_full": d.synthesis.controller.nstates,
            "order_reduced": d.reduction.controller.nstates, "dt": d.discrete.dt,
            "norm_uncapped": d.norm_uncapped}
        for k, d in study.designs.items()
    }


def time_domain_runs(study: Study) -> Runs:
    """The paper's pulses for every preset, both limit settings and both plants."""
    scenario = get_scenario("paper")
    saturations = (study.cfg.limits.saturation, not study.cfg.limits.saturation)
    by_preset: dict[tuple[str, bool, str], Run] = {}
    for preset in study.presets:
        key = study.preset_key[preset]
        for sat in saturations:
            for plant in ("linear", "nonlinear"):
                by_preset[(preset, sat, plant)] = study.run_c(key, sat, plant, scenario)
    # the paper's own formulation, side by side with a default that is not it (issue 12)
    paper_form: dict[tuple[bool, str], Run] = {}
    if study.cfg.synthesis.formulation != "paper":
        for sat in saturations:
            for plant in ("linear", "nonlinear"):
                paper_form[(sat, plant)] = study.run_c("alt_form", sat, plant, scenario)
    return Runs(by_preset=by_preset, paper_form=paper_form)


def limits_label(cfg: DesignConfig, saturation: bool) -> str:
    """``off`` or ``on (x, y ±F N; z [lo, hi] N)`` for the configured vehicle."""
    if not saturation:
        return "off"
    lo, hi = force_limits(cfg.plant, cfg.limits)
    return f"on (x, y ±{hi[0]:.1f} N; z [{lo[2]:.1f}, {hi[2]:.1f}] N)"


def zero_thrust_plant(params: PlantParams, step: float = 1e-6) -> LinearPlant:
    """7-state Jacobian of the nonlinear model at rest with zero force (free fall).

    The authors' code linearises there (``shared/reference/NOTES.md``); the
    state is not an equilibrium (it falls at g), and the pendulum has no
    gravity stiffness. Central differences of :func:`pygen.core.model.state_derivative`.

    Parameters
    ----------
    params : PlantParams
        The vehicle and payload.
    step : float
        Central-difference step.

    Returns
    -------
    LinearPlant
        The velocity model, with a zero trim force.
    """
    F0 = np.zeros(3)
    A, B = numeric_jacobians(params, step, force=F0)
    plant = reduce_to_velocity_model(A, B, params)
    return dataclasses.replace(plant, trim_force=F0)


def recovery_time(time_s: np.ndarray, error: np.ndarray, onset: float, band: float = RECOVERY_BAND) -> float | None:
    """Time after ``onset`` from which ``error`` stays below ``band`` until the end.

    Parameters
    ----------
    time_s, error : ndarray
        Sample times [s] and the error at each.
    onset : float
        When the disturbance starts [s].
    band : float
        The error bound.

    Returns
    -------
    float or None
        Seconds after ``onset`` (0.0 when the error never leaves the band);
        ``None`` when it is still outside the band at the last sample.
    """
    idx = np.nonzero((time_s >= onset) & (error >= band))[0]
    if len(idx) == 0:
        return 0.0
    k = int(idx[-1])
    if k == len(time_s) - 1:
        return None
    return float(time_s[k + 1] - onset)


def swing(m: Metrics) -> float:
    """Largest |phi_L| or |theta_L| of a run's metrics [deg]."""
    return max(abs(a.peak_deg) for a in m.angles)


def pulse(m: Metrics, axis: str) -> Any:
    """The metrics of the reference pulse on ``axis`` (``x``, ``y`` or ``z``)."""
    return next(p for p in m.pulses if p.axis == axis)
