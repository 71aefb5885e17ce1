"""Assemble the report: run each section's data function, write its prose, draw its figures.

:func:`build_report` is the one entry point: it keeps the document's order
(sections 1-7, each heading before its table and figures), logs each section
as it starts, and gathers the sections' data into the JSON-able ``data``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from pygen.analysis.report import data as section_data
from pygen.analysis.report import figures, prose
from pygen.analysis.report.differences import differences_data
from pygen.analysis.report.document import Doc, Report
from pygen.analysis.report.figures import Figure
from pygen.analysis.report.mujoco import mujoco_data, mujoco_prose
from pygen.analysis.report.paper import PAPER
from pygen.analysis.report.prose_differences import differences_prose
from pygen.analysis.report.shaping import shaping_data, shaping_figure, shaping_prose
from pygen.analysis.report.study import Runs, Study, design_table, make_study, time_domain_runs
from pygen.analysis.report.vehicle import vehicle_data, vehicle_prose
from pygen.core.config import DesignConfig

__all__ = ["build_report"]

_TIME_FIGURES = (("linear", "fig6_7_linear.png", "Figs. 6-7"), ("nonlinear", "fig8_9_nonlinear.png", "Figs. 8-9"))


def build_report(
    cfg: DesignConfig,
    out: Path,
    mc: int = 200,
    seed: int = 0,
    jobs: int = 2,
    log: Callable[[str], None] | None = None,
    progress: Callable[[int, int], None] | None = None,
    scheduler: str | None = None,
    vehicle_mc: int | None = None,
    mujoco_mc: int | None = None,
) -> Report:
    """Run every analysis, draw the figures into ``out`` and return the document and its data.

    Parameters
    ----------
    cfg : DesignConfig
        The main design (its weight preset is listed first; the other presets
        and the other synthesis formulation are derived from it).
    out : Path
        Existing directory for the figures.
    mc, seed, jobs : int
        Monte Carlo samples per controller, their seed, worker processes.
    log, progress : callable, optional
        ``log(section)`` and ``progress(done, total)`` for the Monte Carlo.
    scheduler : str, optional
        Address of an existing dask scheduler for the Monte Carlo (``jobs`` is then unused).
    vehicle_mc : int, optional
        Samples of the quadrotor Monte Carlo (section 8; default ``mc``).
    mujoco_mc : int, optional
        Samples of the MuJoCo Monte Carlo (section 9; default ``mc``).

    Returns
    -------
    Report
        The document, its numbers (``data``) and the figure files, in order.
    """
    start = time.perf_counter()
    log = log or (lambda s: None)
    page = _Page(out=Path(out))
    log("designs")
    study = make_study(cfg)
    page.data["designs"] = design_table(study)
    prose.intro_prose(page.doc, study)
    runs = _paper_sections(page, study, log)
    workers = _baseline_sections(page, study, runs, log, mc, seed, jobs, progress, scheduler)
    log("reference shaper")  # section 7 (issue 12): its own module, its own data key
    shaping = shaping_data(study, min(mc, 100), seed)
    page.data["shaping"] = shaping.data
    shaping_prose(page.doc, shaping)
    page.show(shaping_figure(shaping, page.out))
    vehicle_mc = mc if vehicle_mc is None else vehicle_mc  # section 8
    log(f"quadrotor inner loop, Monte Carlo {vehicle_mc} samples")
    vehicle = vehicle_data(study, vehicle_mc, seed, jobs, progress, scheduler)
    page.data["vehicle"] = vehicle.data
    vehicle_prose(page.doc, vehicle, vehicle_mc, seed)
    mujoco_mc = mc if mujoco_mc is None else mujoco_mc  # section 9
    log(f"MuJoCo, Monte Carlo {mujoco_mc} samples")
    mj = mujoco_data(study, mujoco_mc, seed, jobs, progress, scheduler, pair=vehicle.designs)
    page.data["mujoco"] = mj.data
    mujoco_prose(page.doc, mj, mujoco_mc, seed, vehicle.monte_carlo)
    elapsed = time.perf_counter() - start
    page.doc.p(f"Analyses, simulations and figures took {elapsed:.1f} s (Monte Carlo with {workers} worker process(es)).")
    page.data["seconds"] = elapsed
    page.data["figures"] = list(page.drawn)
    return Report(doc=page.doc, data=page.data, figures=list(page.drawn), seconds=elapsed)


@dataclass
class _Page:
    """The document being written, its data and the figures drawn so far (in order)."""

    out: Path
    doc: Doc = field(default_factory=Doc)
    data: dict[str, Any] = field(default_factory=dict)
    drawn: list[str] = field(default_factory=list)

    def show(self, fig: Figure) -> None:
        self.drawn.append(fig[0])
        self.doc.img(*fig)


def _paper_sections(page: _Page, study: Study, log: Callable[[str], None]) -> Runs:
    """Sections 1-3: frequency domain, time domain, paper vs pygen and why they differ."""
    doc, data, out = page.doc, page.data, page.out
    log("frequency domain")
    prose.frequency_heading(doc)
    freq = section_data.frequency_data(study)
    data["frequency"] = freq.data
    prose.frequency_prose(doc, study, freq)
    for fig in figures.frequency_figures(freq, out):
        page.show(fig)

    log("time domain")
    runs = time_domain_runs(study)
    prose.time_domain_prose(doc, study)
    for plant, fname, figs in _TIME_FIGURES:
        page.show(figures.time_figure(study, runs, plant, fname,
                                      f"{figs} analogue: velocities and load angles, {plant} plant, C controller", out))
    data["paper_vs_pygen"] = section_data.comparison_data(study, runs)
    data["paper_quoted"] = PAPER
    prose.comparison_prose(doc, study, runs, data["paper_vs_pygen"])

    log("differences")
    data["differences"] = differences_data(study, runs)
    differences_prose(doc, study, runs, data["differences"], freq.data)
    return runs


def _baseline_sections(page: _Page, study: Study, runs: Runs, log: Callable[[str], None], mc: int, seed: int,
                       jobs: int, progress: Callable[[int, int], None] | None, scheduler: str | None) -> int:
    """Sections 4-6: LQR baseline, Monte Carlo robustness, disturbance rejection; returns the
    number of Monte Carlo workers that ran."""
    doc, data, out = page.doc, page.data, page.out
    log("LQR baseline")
    lqr = section_data.lqr_data(study, runs)
    data["lqr"] = lqr.data
    prose.lqr_prose(doc, study, lqr)
    page.show(figures.lqr_figure(study, lqr, out))

    log(f"Monte Carlo, {mc} samples x 2 controllers, " + (f"scheduler {scheduler}" if scheduler else f"{jobs} job(s)"))
    robust = section_data.monte_carlo_data(study, mc, seed, jobs, progress, scheduler)
    data["monte_carlo"] = robust.data
    data["monte_carlo_seconds"] = next(iter(robust.results.values())).seconds
    data["monte_carlo_nominal_final_error"] = robust.nominal_final_error
    prose.monte_carlo_prose(doc, study, robust, mc, seed)
    page.show(figures.monte_carlo_figure(study, robust, mc, out))

    log("disturbance rejection")
    dist = section_data.disturbance_data(study)
    data["disturbance"] = dist.rows
    prose.disturbance_prose(doc, dist)
    page.show(figures.disturbance_figure(dist, out))
    return next(iter(robust.results.values())).jobs
