"""The design pipeline: config -> plant -> synthesis -> reduction -> discretisation.

:func:`run_design` returns a frozen :class:`Design` holding every stage's
result; :mod:`pygen.design.summary` turns it into the plain data other tools
read and the text ``pygen design`` prints.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from pygen.core.config import DesignConfig
from pygen.design.discretise import DiscreteController, discretise
from pygen.core.linearise import LinearPlant, check_minimal, hover_linearisation, reduce_to_velocity_model, velocity_plant
from pygen.design.block_reduction import reduce_blocks_symmetric
from pygen.core.config import SynthesisSpec
from pygen.core.errors import DesignError
from pygen.design.inner_loop import point_mass_input, with_inner_loop
from pygen.design.margins import BandwidthSearch, LoopMargins, loop_margins, sampled_radius, smallest_bandwidth
from pygen.design.shaper import Shaper, shaper_for
from pygen.design.reduction import ReductionResult, hankel_singular_values, is_stable, loop_poles, reduce_controller
from pygen.design.structure import Block, assemble_controller, plant_blocks, sub_plant
from pygen.design.synthesis import (
    GeneralisedPlant,
    SynthesisResult,
    central_controller,
    check_gamma_max,
    closed_loop_hinf_norm,
    generalised_plant,
    synthesise,
)
from pygen.core.stages import describe, numerical_stage
from pygen.design.weights import WeightSet, build_weights
from pygen.core.ss import SS, ss_freqresp, to_control

if TYPE_CHECKING:  # the python-control views below import it when first used (pygen.core.ss.to_control)
    import control as ct

__all__ = ["Design", "LoopMetrics", "run_design", "loop_metrics"]

_W_NORM = np.logspace(-6, 8, 1200)
_W_LOOP = np.logspace(-4, 4, 800)


@dataclass(frozen=True)
class LoopMetrics:
    """Frequency-domain facts of the loop with the true (unregularised) plant."""

    peak_S: float
    peak_T: float
    peak_S_freq: float
    peak_T_freq: float
    gain_margin: float  # disk-based lower bound from peak |S|, as a factor
    phase_margin_deg: float  # disk-based lower bound from peak |S|


@dataclass(frozen=True)
class Design:
    """Everything one design run produced, stage by stage (the input of code generation and reports).

    Attributes
    ----------
    config : DesignConfig
    plant : LinearPlant
        The 7-state hover linearisation.
    weights : WeightSet
    generalised : GeneralisedPlant
    synthesis : SynthesisResult
    norm_uncapped : float
        ``||T_zw||`` of the loop with the weights before their poles were capped.
    full_loop_poles : ndarray
        Loop poles with the full-order controller and the true plant.
    blocks : tuple of Block
        The decoupled blocks of the plant (one for structure ``"full"``).
    reduction : ReductionResult
    discrete : DiscreteController
    loop : LoopMetrics
    seconds : float
        Wall time of the run.
    """

    config: DesignConfig
    plant: LinearPlant
    weights: WeightSet
    generalised: GeneralisedPlant
    synthesis: SynthesisResult
    norm_uncapped: float  # ||T_zw|| of the loop with the weights before capping
    full_loop_poles: np.ndarray
    blocks: tuple[Block, ...]
    reduction: ReductionResult
    discrete: DiscreteController
    loop: LoopMetrics
    seconds: float
    synthesis_plant: LinearPlant  # the plant the problem was solved for (= plant unless synthesis.inner_loop)
    shaper: Shaper | None = None  # the [reference] shaper (feed-forward + prefilter) when reference.enabled
    # with synthesis.inner_loop: the margins through the inner loop, computed by the design's check
    checked_inner_loop: LoopMargins | None = None

    # python-control views of the design's systems (the boundary: the stages keep SS)
    @property
    def controller(self) -> ct.StateSpace:
        """The discrete controller that is emitted as C (``dt`` its period), as ``control.StateSpace``."""
        return to_control(self.discrete.sys, self.discrete.dt)

    @property
    def controller_continuous(self) -> ct.StateSpace:
        """The reduced continuous controller (before discretisation), as ``control.StateSpace``."""
        return to_control(self.reduction.controller)

    @property
    def controller_full(self) -> ct.StateSpace:
        """The full-order continuous H-infinity controller, as ``control.StateSpace``."""
        return to_control(self.synthesis.controller)

    @property
    def plant_statespace(self) -> ct.StateSpace:
        """The hover linearisation (force deviation in, velocity out), as ``control.StateSpace``."""
        return to_control(SS(self.plant.A, self.plant.B, self.plant.C, self.plant.D))

    @property
    def gamma(self) -> float:
        """The H-infinity norm bound the synthesis reached."""
        return float(self.synthesis.gamma)

    # The margins and the bandwidth search are analysis, not inputs of the controller: only
    # `pygen design` and the reports read them, so they are computed on first use (the search
    # alone costs about 40 % of a design, paid by every Monte Carlo and test design otherwise).
    @functools.cached_property
    def margins(self) -> tuple[LoopMargins, ...]:
        """Sampled-loop margins: the ideal plant, then through the [vehicle] inner loop with its delay."""
        # computed late, but under the same guard as the design's other stages: a numerical
        # failure is a DesignError naming [vehicle], not a traceback from whoever reads it first
        with numerical_stage("margins", describe("vehicle", self.config.vehicle)):
            return _margins(self.config, self.plant, self.discrete, self.checked_inner_loop)

    @functools.cached_property
    def bandwidth(self) -> BandwidthSearch:
        """Smallest attitude bandwidth keeping ``synthesis.margin_phase_deg`` on every axis."""
        with numerical_stage("bandwidth search", describe("vehicle", self.config.vehicle)):
            return smallest_bandwidth(self.plant, self.config.vehicle, self.discrete.sys, self.discrete.dt,
                                      self.config.synthesis.margin_phase_deg)


def loop_metrics(plant: LinearPlant, K: SS, w: np.ndarray = _W_LOOP) -> LoopMetrics:
    """Peak sensitivities and disk margins of the loop ``plant``-``K``.

    Parameters
    ----------
    plant : LinearPlant
        The true (unregularised) plant.
    K : SS
        The continuous controller.
    w : ndarray
        Frequency grid [rad/s].

    Returns
    -------
    LoopMetrics
    """
    G = ss_freqresp(SS(plant.A, plant.B, plant.C, plant.D), w)
    Kf = ss_freqresp(K, w)
    eye = np.eye(G.shape[1])
    S = np.linalg.inv(eye + G @ Kf)
    s_peak = np.linalg.svd(S, compute_uv=False)[:, 0]
    t_peak = np.linalg.svd(eye - S, compute_uv=False)[:, 0]
    ms = float(s_peak.max())
    gm = ms / (ms - 1) if ms > 1 else math.inf
    pm = math.degrees(2 * math.asin(min(1.0, 1 / (2 * ms))))
    return LoopMetrics(
        peak_S=ms,
        peak_T=float(t_peak.max()),
        peak_S_freq=float(w[np.argmax(s_peak)]),
        peak_T_freq=float(w[np.argmax(t_peak)]),
        gain_margin=gm,
        phase_margin_deg=pm,
    )


def _at_common_gamma(P: GeneralisedPlant, own: SynthesisResult, gamma: float) -> SynthesisResult:
    """A block's central controller at the common ``gamma``, or its own optimum's when there is none.

    Blocks that pose the same problem (x and y) reach optima a few ulps apart, in an order that
    depends on the BLAS kernel, and a central controller just above a block's optimum is nearly
    singular: at the other block's gamma the Riccati solutions can come out not admissible. The
    block's own controller meets its own, lower, gamma, so the loop still meets the common one.
    """
    try:
        return central_controller(P, gamma)
    except DesignError:
        return own


def _synthesise_blocks(cfg: DesignConfig, plant: LinearPlant, blocks: tuple[Block, ...],
                       disturbance_input: np.ndarray | None) -> tuple[SynthesisResult, list[SS]]:
    """Optimal gamma per block, then every block's central controller at the largest."""
    n_axes = plant.B.shape[1]
    problems = []
    for block in blocks:
        w = build_weights(cfg.weights, cfg.synthesis.max_weight_pole, axes=block.axes)
        bd = None if disturbance_input is None else disturbance_input[np.ix_(block.states, block.axes)]
        problems.append(generalised_plant(sub_plant(plant, block), w, cfg.synthesis, bd))
    # gamma_max bounds the common gamma, the largest block's: check it once all blocks are known
    ceiling = max(cfg.synthesis.gamma_max, SynthesisSpec().gamma_max)
    per_block = dataclasses.replace(cfg.synthesis, gamma_max=ceiling)
    results = [synthesise(P, per_block) for P in problems]
    worst = int(np.argmax([r.gamma for r in results]))
    gamma = results[worst].gamma
    check_gamma_max(gamma, cfg.synthesis)
    final = [r if i == worst or r.gamma == gamma else _at_common_gamma(P, r, gamma)
             for i, (r, P) in enumerate(zip(results, problems))]
    parts = [r.controller for r in final]
    combined = SynthesisResult(
        controller=assemble_controller(blocks, parts, n_axes),
        gamma=gamma,
        gamma_lower=results[worst].gamma_lower,
        iterations=sum(r.iterations for r in results) + sum(f is not r for f, r in zip(final, results)),
        rcond=tuple(float(min(r.rcond[k] for r in final)) for k in range(4)),
        closed_loop_poles=np.concatenate([r.closed_loop_poles for r in final]),
        block_gammas=tuple(r.gamma for r in results),
    )
    return combined, parts


def _keep_blocks_whole(cfg: DesignConfig, plant: LinearPlant, blocks: tuple[Block, ...], parts: list[SS]) -> ReductionResult:
    """reduction.order = the full order: every block as synthesised (also when one is unstable,
    where balanced reduction does not apply)."""
    Kr = assemble_controller(blocks, parts, plant.B.shape[1])
    hsvs = [hankel_singular_values(K) if is_stable(K) else np.zeros(0) for K in parts]
    return ReductionResult(
        controller=Kr,
        hankel_singular_values=np.sort(np.concatenate(hsvs))[::-1],
        error_bound=0.0,
        method=cfg.reduction.method,
        closed_loop_poles=loop_poles(plant, Kr),
        block_orders=tuple(K.nstates for K in parts),
        block_methods=tuple("kept whole" for _ in parts),
        rejected=(),
    )


def _exact_delay_check(cfg: DesignConfig, vehicle_plant: LinearPlant, blocks: tuple[Block, ...]):
    """``(block, reduced controller) -> None or why not``: the candidate, discretised as the design
    will be, keeps the sampled loop through the inner loop and the exact delay stable."""
    by_axes = {b.axes: b for b in plant_blocks(vehicle_plant)}
    delay = cfg.vehicle.delay

    def check(b: int, Kr: SS) -> str | None:
        sub = sub_plant(vehicle_plant, by_axes[blocks[b].axes])
        try:
            Kd = discretise(Kr, sub, cfg.discretisation).sys
        except DesignError:
            return "sampled loop unstable"
        radius = sampled_radius(sub, Kd, cfg.discretisation.dt, delay)
        return None if radius < 1.0 else f"sampled loop with the {delay:g} s delay unstable (|z| = {radius:.6g})"

    return check


def _reduce_blocks(cfg: DesignConfig, plant: LinearPlant, blocks: tuple[Block, ...], parts: list[SS],
                   vehicle_plant: LinearPlant | None = None) -> ReductionResult:
    """Balanced reduction per block; the split keeps tied Hankel values together
    (``pygen.design.block_reduction``), so identical axes get identical controllers.
    With ``vehicle_plant`` (synthesis.inner_loop) each candidate must also keep the sampled
    loop through it, with the exact measurement delay, stable."""
    full = sum(K.nstates for K in parts)
    if cfg.reduction.order == full:
        return _keep_blocks_whole(cfg, plant, blocks, parts)
    labels = ["/".join("xyz"[a] for a in b.axes) for b in blocks]
    check = None if vehicle_plant is None else _exact_delay_check(cfg, vehicle_plant, blocks)
    br = reduce_blocks_symmetric(parts, [sub_plant(plant, b) for b in blocks], cfg.reduction.order,
                                 cfg.reduction.method, cfg.discretisation.dt, labels, check)
    Kr = assemble_controller(blocks, list(br.controllers), plant.B.shape[1])
    uniform = len(set(br.methods)) == 1
    return ReductionResult(
        controller=Kr,
        hankel_singular_values=np.sort(np.concatenate(br.hankel_singular_values))[::-1],
        # for a block-diagonal error the largest block bound is a valid bound
        error_bound=br.error_bound,
        method=br.methods[0] if uniform else ", ".join(f"{lab} {m}" for lab, m in zip(labels, br.methods)),
        closed_loop_poles=loop_poles(plant, Kr),
        block_orders=br.orders,
        block_methods=br.methods,
        rejected=br.tried,
    )


def _design_plants(cfg: DesignConfig, plant: LinearPlant) -> tuple[LinearPlant, LinearPlant, np.ndarray | None]:
    """(plant the problem is solved and the reduction checked for, plant the sampled loop is
    checked with, where the disturbance enters): the point mass, or with ``synthesis.inner_loop``
    the point mass through the [vehicle] inner loop (with the Pade delay for the continuous problem;
    the sampled check takes the delay exactly, in the margins)."""
    if not cfg.synthesis.inner_loop:
        return plant, plant, None
    synth = with_inner_loop(plant, cfg.vehicle, cfg.synthesis.delay_pade_order)
    return synth, with_inner_loop(plant, cfg.vehicle), point_mass_input(plant, synth)


def _vehicle_label(v) -> str:
    order = "first-order" if v.attitude_order == 1 else f"second-order zeta {v.attitude_damping:g}"
    return (f"inner loop ({order}, {v.attitude_bandwidth:g} rad/s; motor {v.motor_tau * 1e3:g} ms), "
            f"delay {v.delay * 1e3:g} ms")


def _vehicle_margins(cfg: DesignConfig, plant: LinearPlant, disc: DiscreteController) -> LoopMargins:
    return _through_vehicle(cfg, plant, disc.sys, disc.dt)


def _through_vehicle(cfg: DesignConfig, plant: LinearPlant, Kd: SS, dt: float) -> LoopMargins:
    v = cfg.vehicle
    return loop_margins(with_inner_loop(plant, v), Kd, dt, v.delay, _vehicle_label(v), True)


def _hover_plant(cfg: DesignConfig) -> LinearPlant:
    with numerical_stage("hover linearisation", describe("plant", cfg.plant)):
        return velocity_plant(cfg.plant)


def point_mass_loop_margins(cfg: DesignConfig, Kd: SS, dt: float) -> LoopMargins:
    """The sampled loop of ``Kd`` around the hover plant of ``cfg.plant``, no inner loop, no delay
    (what a design checks before it returns; ``pygen build`` re-checks it for a lock's numbers)."""
    plant = _hover_plant(cfg)
    with numerical_stage("margins", describe("plant", cfg.plant)):
        return loop_margins(plant, Kd, dt, 0.0, "ideal plant, no delay", False)


def vehicle_loop_margins(cfg: DesignConfig, Kd: SS, dt: float) -> LoopMargins:
    """The sampled loop of ``Kd`` through ``cfg``'s ``[vehicle]`` (attitude loop, motor lag, exact
    delay) around the hover plant of ``cfg.plant``: what ``pygen build`` checks before it emits.

    Parameters
    ----------
    cfg : DesignConfig
    Kd : SS
        The discrete controller.
    dt : float
        Its sample time [s].

    Returns
    -------
    LoopMargins
    """
    plant = _hover_plant(cfg)
    with numerical_stage("margins", describe("vehicle", cfg.vehicle)):
        return _through_vehicle(cfg, plant, Kd, dt)


def _margins(cfg: DesignConfig, plant: LinearPlant, disc: DiscreteController,
             vehicle: LoopMargins | None = None) -> tuple[LoopMargins, ...]:
    """Sampled-loop margins without and with the [vehicle] inner loop and delay (``vehicle``:
    the latter when already measured)."""
    ideal = loop_margins(plant, disc.sys, disc.dt, 0.0, "ideal plant, no delay", False)
    return ideal, vehicle if vehicle is not None else _vehicle_margins(cfg, plant, disc)


def _check_inner_loop(cfg: DesignConfig, plant: LinearPlant, disc: DiscreteController) -> LoopMargins:
    """A design for the inner loop must be stable through it, with the delay taken exactly;
    returns those margins."""
    v = cfg.vehicle
    vehicle = _vehicle_margins(cfg, plant, disc)
    if not vehicle.stable:
        bad = ", ".join(a.axis for a in vehicle.axes if not a.stable)
        raise DesignError(f"synthesis.inner_loop: the sampled loop through the vehicle's inner loop with its "
                          f"{v.delay:g} s delay is unstable on {bad} (|z| = {vehicle.spectral_radius:.6g}); "
                          "try synthesis.delay_pade_order = 2 or a lower weights.w_bs")
    return vehicle


def _stage(log: Callable[[str], None] | None, stage: str, inputs: str):
    """``numerical_stage(stage, inputs)``, after telling ``log`` that ``stage`` starts."""
    if log is not None:
        log(stage)
    return numerical_stage(stage, inputs)


def run_design(cfg: DesignConfig, log: Callable[[str], None] | None = None) -> Design:
    """Run every design stage for ``cfg``.

    Each stage runs inside :func:`pygen.core.stages.numerical_stage`, so values that
    make numpy, scipy or SLICOT fail give one line naming the stage and its
    config section instead of a traceback.

    Parameters
    ----------
    cfg : DesignConfig
    log : callable, optional
        Called with each stage's name as it starts (``"H-infinity synthesis"``, ...).

    Returns
    -------
    Design

    Raises
    ------
    DesignError
        On any failed check (infeasible synthesis, unstable loop, ...).
    """
    start = time.perf_counter()
    plant_in = describe("plant", cfg.plant)
    design_in = f"{describe('weights', cfg.weights)} {describe('synthesis', cfg.synthesis)}"
    with _stage(log, "hover linearisation", plant_in):
        A10, B10 = hover_linearisation(cfg.plant)
        plant = reduce_to_velocity_model(A10, B10, cfg.plant)
        check_minimal(plant)
    with _stage(log, "H-infinity synthesis", f"{design_in} {describe('vehicle', cfg.vehicle)}"):
        synth_plant, sampled_check, dist_in = _design_plants(cfg, plant)
        weights = build_weights(cfg.weights, cfg.synthesis.max_weight_pole)
        P = generalised_plant(synth_plant, weights, cfg.synthesis, dist_in)
        if cfg.synthesis.structure == "decoupled":
            blocks = plant_blocks(synth_plant)
        else:
            blocks = (Block(tuple(range(synth_plant.A.shape[0])), tuple(range(synth_plant.B.shape[1]))),)
        if len(blocks) > 1:
            syn, parts = _synthesise_blocks(cfg, synth_plant, blocks, dist_in)
        else:
            syn = synthesise(P, cfg.synthesis)
    with _stage(log, "controller reduction", describe("reduction", cfg.reduction)):
        if len(blocks) > 1:
            red = _reduce_blocks(cfg, synth_plant, blocks, parts,
                                 sampled_check if cfg.synthesis.inner_loop else None)
        else:
            red = reduce_controller(syn.controller, synth_plant, cfg.reduction)
    with _stage(log, "closed-loop analysis", design_in):
        P_uncapped = generalised_plant(synth_plant, build_weights(cfg.weights, None), cfg.synthesis, dist_in)
        norm_uncapped = closed_loop_hinf_norm(P_uncapped, syn.controller, _W_NORM)
        full_poles = loop_poles(synth_plant, syn.controller)
        loop = loop_metrics(synth_plant, red.controller)
    with _stage(log, "discretisation", describe("discretisation", cfg.discretisation)):
        disc = discretise(red.controller, sampled_check, cfg.discretisation)
    checked = None
    if cfg.synthesis.inner_loop:
        with _stage(log, "margins", describe("vehicle", cfg.vehicle)):
            checked = _check_inner_loop(cfg, plant, disc)
    shaper = None
    if cfg.reference.enabled:
        with _stage(log, "reference shaper", describe("reference", cfg.reference)):
            shaper = shaper_for(cfg, disc.sys, disc.dt)
    return Design(
        config=cfg,
        plant=plant,
        weights=weights,
        generalised=P,
        synthesis=syn,
        norm_uncapped=norm_uncapped,
        full_loop_poles=full_poles,
        blocks=blocks,
        reduction=red,
        discrete=disc,
        loop=loop,
        seconds=time.perf_counter() - start,
        synthesis_plant=synth_plant,
        shaper=shaper,
        checked_inner_loop=checked,
    )
