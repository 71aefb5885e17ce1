"""``pygen report``: every number in report.md checked against a fresh computation.

One report is generated (small Monte Carlo, two workers) through the CLI in a
subprocess; the tests then re-run the design, the simulator and the metrics
directly and compare with what the tables show. Independent references:
python-control for the loop transfer functions, a matrix exponential written
here for the ZOH plant, fresh simulator runs, closed-form traces.
"""
import dataclasses
import functools
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import control as ct
import numpy as np
import pytest
import scipy.linalg as sla

from host_sim.metrics import compute_metrics
from host_sim.plant_fast import linear_plant, nonlinear_plant
from host_sim.scenarios import get_scenario
from host_sim.reference import Float64Reference
from host_sim.controllers import CController, Float64Controller
from host_sim.simulate import simulate
from pygen.cli.main import main
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import DesignConfig, config_from_dict
from pygen.design.discretise import sample_controller
from pygen.design.pipeline import run_design
from pygen.core.errors import DesignError
from pygen.analysis.frequency import (
    discrete_freqresp, frequency_grid, loop_response, slope_db_per_decade, weight_diagonal,
)
from pygen.analysis.lqr import StateFeedback, rise_time, simulate_state_feedback
import pygen.cli.report
from pygen.analysis.report import FIGURES, recovery_time
from pygen.analysis.robustness import QUADROTOR_SUBSTEPS, _init_worker, draw_samples, run_monte_carlo, run_sample
from pygen.analysis.pid import TUNED, pid_controller
from pygen.analysis.report.study import Study
from pygen.analysis.report.vehicle import inner_loop_config, quadrotor, vehicle_designs
from pygen.analysis.vehicle_corners import check_corners
from pygen.design.weights import build_weights
from pygen.core.ss import ss_freqresp

ROOT = Path(__file__).resolve().parents[1]
MC, SEED, JOBS = 6, 5, 2


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "report"
    proc = subprocess.run(
        [sys.executable, "-m", "pygen.cli", "report", "--out", str(out), "--mc", str(MC), "--vehicle-mc", str(MC),
         "--mujoco-mc", str(MC),
         "--seed", str(SEED), "--jobs", str(JOBS)],
        cwd=ROOT, capture_output=True, text=True, timeout=600,  # a hang guard: sections 7 and 8 add ~70 s of LPs and a third campaign
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert proc.returncode == 0, proc.stderr
    md = (out / "report.md").read_text()
    data = json.loads((out / "report.json").read_text())
    return {"out": out, "md": md, "data": data, "stdout": proc.stdout, "stderr": proc.stderr}


def _tables(md):
    """Every Markdown table as (header cells, rows of cells)."""
    out = []
    for block in md.split("\n\n"):
        lines = block.strip().splitlines()
        if len(lines) >= 2 and lines[0].startswith("|") and lines[1].startswith("|---"):
            cells = [[c.strip() for c in line.strip().strip("|").split(" | ")] for line in lines]
            out.append((cells[0], cells[2:]))
    return out


def _table(md, first_header):
    for header, rows in _tables(md):
        if header[0] == first_header:
            return header, rows
    raise AssertionError(f"no table starting with {first_header!r}")


MAIN = DesignConfig().weights.preset  # the default's weights ('mission'); 'paper' is eq. 14


@functools.lru_cache(maxsize=None)
def _design(preset=MAIN, formulation=DesignConfig().synthesis.formulation):
    return run_design(config_from_dict({"weights": {"preset": preset}, "synthesis": {"formulation": formulation}}))


@functools.lru_cache(maxsize=None)
def _code(preset=MAIN, saturation=True, formulation=DesignConfig().synthesis.formulation):
    d = _design(preset, formulation)
    cfg = dataclasses.replace(d.config, limits=dataclasses.replace(d.config.limits, saturation=saturation))
    return generate(spec_from_design(dataclasses.replace(d, config=cfg)))


def _fresh(preset, saturation, plant, scenario="paper", formulation=DesignConfig().synthesis.formulation):
    d = _design(preset, formulation)
    p = d.config.plant
    fp = nonlinear_plant(p) if plant == "nonlinear" else linear_plant(d.plant, p)
    res = simulate(CController.from_code(_code(preset, saturation, formulation)), fp, get_scenario(scenario))
    return res, compute_metrics(res, p)


# ----------------------------------------------------------------------------- output files


def test_cli_prints_elapsed_time_and_no_progress_bar_off_a_terminal(report):
    assert "elapsed" in report["stdout"].splitlines()[-1]
    # stderr is a pipe here: no bar (tests/test_robustness.py draws it on a terminal)
    assert "monte carlo [" not in report["stderr"] and f"{2 * MC}/{2 * MC}" not in report["stderr"]
    assert "Monte Carlo, 6 samples x 2 controllers, 2 job(s)" in report["stderr"]


def test_every_figure_is_written_and_not_blank(report):
    import matplotlib.image as mpimg

    for name in FIGURES:
        path = report["out"] / name
        assert path.is_file(), name
        assert path.stat().st_size > 30_000, name
        img = mpimg.imread(path)[..., :3]
        assert img.shape[0] > 400 and img.shape[1] > 1000, name
        ink = np.mean(img.min(axis=2) < 0.8)  # fraction of non-white pixels
        assert 0.02 < ink < 0.6, (name, ink)
        assert f"]({name})" in report["md"]


def test_html_has_the_same_tables(report):
    page = (report["out"] / "report.html").read_text()
    assert page.count("<table>") == len(_tables(report["md"]))
    for name in FIGURES:
        assert f'src="{name}"' in page
    assert not list(report["out"].parent.glob(".report.tmp-*"))


# ----------------------------------------------------------------------------- paper vs pygen


def _row(rows, preset, limits, plant):
    for r in rows:
        if r[0] == "pygen" and r[1] == preset and r[2].split()[0] == limits and r[3] == plant:
            return r
    raise AssertionError((preset, limits, plant))


@pytest.mark.parametrize("preset,limits,plant", [("paper", "on", "nonlinear"), ("authors-code", "off", "linear")])
def test_table_matches_fresh_simulation(report, preset, limits, plant):
    header, rows = _table(report["md"], "source")
    r = _row(rows, preset, limits, plant)
    res, m = _fresh(preset, limits == "on", plant)
    by = {p.axis: p for p in m.pulses}
    assert r[4] == f"{_design(preset).synthesis.gamma:.5f}"
    assert r[5] == " / ".join(f"{by[a].overshoot:.4f}" for a in "xyz")
    assert r[6] == " / ".join(f"{by[a].settling_time:.2f}" for a in "xyz")
    phi, theta = m.angles
    assert r[7] == f"{phi.peak_deg:.2f} at {phi.peak_time:.2f}"
    assert r[8] == f"{theta.peak_deg:.2f} at {theta.peak_time:.2f}"
    assert r[9] == f"{m.peak_force:.1f}"


def test_quoted_rows_are_labelled_and_every_variant_is_present(report):
    _, rows = _table(report["md"], "source")
    quoted = [r for r in rows if r[0] == "paper (quoted)"]
    assert [r[3] for r in quoted] == ["linear", "nonlinear"]
    assert quoted[0][7] == "68.4 at 29.9" and quoted[1][8] == "-13.9 at 21.7"
    assert "(= 15.2 / 12.7 / 2.7 after the edges)" in quoted[0][6]
    combos = {(r[1], r[2].split()[0], r[3]) for r in rows if r[0] == "pygen"}
    # the default formulation for every weight preset, and the paper's own design beside it
    assert combos == {(p, l, k) for p in ("quadrotor", "mission", "paper", "authors-code", "paper, formulation 'paper'")
                      for l in ("on", "off") for k in ("linear", "nonlinear")}


@pytest.mark.parametrize("limits,plant", [("on", "nonlinear"), ("off", "linear")])
def test_paper_formulation_rows_match_fresh_runs(report, limits, plant):
    _, rows = _table(report["md"], "source")
    r = _row(rows, "paper, formulation 'paper'", limits, plant)
    res, m = _fresh("paper", limits == "on", plant, formulation="paper")
    by = {p.axis: p for p in m.pulses}
    assert r[4] == f"{_design('paper', 'paper').synthesis.gamma:.5f}"
    assert r[5] == " / ".join(f"{by[a].overshoot:.4f}" for a in "xyz")
    phi, theta = m.angles
    assert r[7] == f"{phi.peak_deg:.2f} at {phi.peak_time:.2f}"


def test_differences_section_numbers(report):
    facts = report["data"]["differences"]
    d = _design()
    assert facts["zero_thrust"]["stiffness_hover"] == pytest.approx(-(d.config.plant.m_c + d.config.plant.m_L)
                                                                    * d.config.plant.g / (d.config.plant.m_c * d.config.plant.L))
    assert abs(facts["zero_thrust"]["stiffness_zero"]) < 1e-6
    assert f"{d.norm_uncapped:.3f}" in report["md"]


def test_sample_controller_is_the_pipelines_sampling():
    # the report samples its full-order controllers with the step discretise() itself uses
    d = _design()
    again = sample_controller(d.reduction.controller, d.config.discretisation)
    for m in "ABCD":
        assert np.array_equal(getattr(again, m), getattr(d.discrete.sys, m))
    # ... prewarp included (ct.sample_system as the independent reference)
    spec = dataclasses.replace(d.config.discretisation, method="tustin", prewarp=10.0)
    K = d.reduction.controller
    warped = sample_controller(K, spec)
    ref = ct.sample_system(ct.ss(K.A, K.B, K.C, K.D), spec.dt, method="tustin", prewarp_frequency=10.0)
    plain = ct.sample_system(ct.ss(K.A, K.B, K.C, K.D), spec.dt, method="tustin")
    assert np.allclose(warped.A, ref.A, rtol=0, atol=1e-12) and np.allclose(warped.B, ref.B, rtol=0, atol=1e-12)
    assert not np.allclose(warped.B, plain.B, rtol=0, atol=1e-12)


def test_reduction_reason_matches_a_fresh_full_order_run(report):
    # the full-order controller sampled by python-control directly, flown in float64 without limits
    d = _design()
    red = report["data"]["differences"]["reduction"]
    K = d.synthesis.controller
    Kd = ct.sample_system(ct.ss(K.A, K.B, K.C, K.D), d.discrete.dt, method=d.discrete.method)
    ctrl = Float64Controller(inner=Float64Reference(Kd.A, Kd.B, Kd.C, Kd.D, np.asarray(d.plant.trim_force)),
                            dt=d.discrete.dt)
    m = compute_metrics(simulate(ctrl, nonlinear_plant(d.config.plant), get_scenario("paper")), d.config.plant)
    swing = max(abs(a.peak_deg) for a in m.angles)
    assert red["swing_full"] == pytest.approx(swing, rel=1e-9)
    assert f"swings the load {swing:.2f} deg on the nonlinear plant" in report["md"]


# ----------------------------------------------------------------------------- frequency domain


def _python_control_S(d, w):
    """S = (I + G K)^-1 with G(jw) and K(jw) evaluated by python-control (SLICOT TB05AD).

    (``ct.feedback`` of the 23-state interconnection loses ~1e-3 relative
    accuracy at low frequency on this stiff controller, poles -2.4e-4 to
    -5e5 rad/s, so the loop is closed per frequency instead.)
    """
    G = ct.ss(d.plant.A, d.plant.B, d.plant.C, d.plant.D)
    K = ct.ss(*(getattr(d.synthesis.controller, k) for k in "ABCD"))
    return np.array([np.linalg.inv(np.eye(3) + G(1j * wk) @ K(1j * wk)) for wk in w])


def test_reported_slopes_match_python_control(report):
    d = _design()
    w = frequency_grid(1e-5, 1e5, 1400)
    S = _python_control_S(d, w)
    got = report["data"]["frequency"][MAIN]["full"]["slope_S"][0]
    for i in range(3):
        assert got[i] == pytest.approx(slope_db_per_decade(w, np.abs(S[:, i, i]), 1e-2, 1e-1), abs=1e-6)
    _, rows = _table(report["md"], "weights")
    assert rows[0][2] == " / ".join(f"{v:.1f}" for v in got)


def test_loop_response_identities():
    d = _design()
    w = np.logspace(-3, 2, 50)
    r = loop_response(d.plant, d.synthesis.controller, w)
    np.testing.assert_allclose(r.S + r.T, np.broadcast_to(np.eye(3), r.S.shape), atol=1e-12)
    # (|S| falls to ~5e-7 at 1e-3 rad/s, where python-control's evaluation keeps ~1e-5 relative)
    np.testing.assert_allclose(r.S, _python_control_S(d, w), rtol=1e-6, atol=1e-11)
    # the sampled loop: low frequencies agree with the continuous loop of the same (reduced) controller
    wl = np.array([1e-3, 1e-2])
    rc = loop_response(d.plant, d.reduction.controller, wl)
    rd = loop_response(d.plant, d.discrete.sys, wl, d.discrete.dt)
    np.testing.assert_allclose(np.abs(rd.S), np.abs(rc.S), rtol=2e-3, atol=1e-9)
    with pytest.raises(DesignError):
        loop_response(d.plant, d.discrete.sys, np.array([400.0]), 0.01)


def test_discrete_freqresp_and_zoh_against_independent_forms():
    dt = 0.05
    # first-order ZOH: x+ = a x + (1 - a) u, a = exp(-dt)
    a = math.exp(-dt)
    from pygen.core.ss import SS

    sysd = SS(np.array([[a]]), np.array([[1 - a]]), np.array([[1.0]]), np.array([[0.0]]))
    w = np.array([0.1, 1.0, 10.0])
    z = np.exp(1j * w * dt)
    np.testing.assert_allclose(discrete_freqresp(sysd, w, dt)[:, 0, 0], (1 - a) / (z - a), rtol=1e-12)
    t = np.logspace(0, 3, 200)
    H = 1.0 / (1j * t + 1.0)
    assert slope_db_per_decade(t, np.abs(H), 10.0, 1000.0) == pytest.approx(-20.0, abs=0.05)
    assert frequency_grid(1e-2, 1e5, 10, dt)[-1] < math.pi / dt


def test_weight_diagonal_matches_state_space_weights():
    spec = config_from_dict({"weights": {"preset": "authors-code"}}).weights
    w = np.logspace(-4, 6, 40)
    for cap in (None, 1e4):
        ws = build_weights(spec, cap)
        for name, sys in (("S", ws.S), ("C", ws.C), ("T", ws.T)):
            H = ss_freqresp(sys, w)
            np.testing.assert_allclose(weight_diagonal(spec, name, w, cap), np.diagonal(H, axis1=1, axis2=2),
                                       rtol=1e-7)


# ----------------------------------------------------------------------------- LQR


def _zoh(A, B, dt):
    n, m = B.shape
    M = sla.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    return M[:n, :n], M[:n, n:]


def test_lqr_rise_time_matches_hinf_and_gain_stabilises(report):
    lq = report["data"]["lqr"]
    res, _ = _fresh(MAIN, False, "linear")
    target = rise_time(res.time, res.velocity[:, 0], 20.0, 5.0)
    assert lq["target_rise"] == pytest.approx(target, abs=1e-12)
    assert abs(lq["rise_exact"] - target) <= lq["tolerance"]
    assert abs(lq["rise_simulated"] - target) <= lq["tolerance"] + 1e-6
    d = _design()
    Ad, Bd = _zoh(d.plant.A, d.plant.B, d.discrete.dt)
    K = np.array(lq["K"])
    assert np.max(np.abs(np.linalg.eigvals(Ad - Bd @ K))) < 1.0
    assert f"target {target:.4f} s" in report["md"]


def test_lqr_table_matches_fresh_runs(report):
    lq = report["data"]["lqr"]
    d = _design()
    from pygen.analysis.lqr import LqrDesign

    _, rows = _table(report["md"], "scenario")
    K = np.array(lq["K"])
    for sat in (True, False):
        lim = dataclasses.replace(d.config.limits, saturation=sat)
        fake = LqrDesign(K=K, Q=None, R=None, v_max=lq["v_max"], dt=d.discrete.dt, trim=d.plant.trim_force,
                         closed_loop_poles=None, rise_time=0, target_rise_time=0, tolerance=0, iterations=0,
                         x_max=(), u_max=(0, 0, 0))
        res = simulate_state_feedback(StateFeedback.from_design(fake, d.config.plant, lim),
                                      nonlinear_plant(d.config.plant), get_scenario("paper"))
        m = compute_metrics(res, d.config.plant)
        peak = max(abs(a.peak_deg) for a in m.angles)
        row = next(r for r in rows if r[0] == "paper" and r[1].split()[0] == ("on" if sat else "off")
                   and r[2].startswith("LQR"))
        assert row[3] == f"{peak:.2f}"
        _, mh = _fresh(MAIN, sat, "nonlinear")
        ratio = next(r for r in rows if r[0] == "paper" and r[1].split()[0] == ("on" if sat else "off")
                     and "ratio" in r[2])
        assert ratio[3] == f"**{max(abs(a.peak_deg) for a in mh.angles) / peak:.3f}**"


# ----------------------------------------------------------------------------- Monte Carlo


def test_monte_carlo_table_and_samples(report):
    mc = report["data"]["monte_carlo"]
    _, rows = _table(report["md"], "formulation")
    for row in rows:
        form = row[0]
        samples = mc[form]["samples"]
        assert len(samples) == MC
        assert row[2] == f"{np.mean([s['stable'] for s in samples]):.3f}"
        assert row[3] == f"{np.mean([s['tracking'] for s in samples]):.3f}"
        swing = [s["peak_swing_deg"] for s in samples]
        assert row[4].split(" / ")[1] == f"{np.percentile(swing, 50):.1f}"
        assert row[4].split(" / ")[3] == f"{max(swing):.1f}"
    # the samples are the seeded draw, and a sample re-run here gives the same outcome
    drawn = draw_samples(MC, SEED, _design().config.plant)
    assert [s["sample"]["m_L"] for s in mc["paper"]["samples"]] == [s.m_L for s in drawn]
    code, disc = _code("paper", formulation="paper"), _design("paper", "paper").discrete  # the 'paper' column
    _init_worker({"paper": (code.files, code.manifest, disc.sys, disc.dt)}, _design().config.plant,
                 get_scenario("wind"))
    again = run_sample("paper", drawn[2])
    assert again.peak_swing_deg == pytest.approx(mc["paper"]["samples"][2]["peak_swing_deg"], abs=1e-12)
    assert again.stable == mc["paper"]["samples"][2]["stable"]


# ----------------------------------------------------------------------------- disturbance rejection


def test_recovery_time_definition():
    t = np.arange(0, 10, 0.5)
    e = np.where((t >= 2) & (t < 4), 1.0, 1e-3)
    assert recovery_time(t, e, 2.0, 0.01) == pytest.approx(2.0)
    assert recovery_time(t, np.full_like(t, 1.0), 2.0, 0.01) is None
    assert recovery_time(t, np.zeros_like(t), 2.0, 0.01) == 0.0


def test_disturbance_table_matches_fresh_runs(report):
    _, rows = _table(report["md"], "disturbance")
    for form in ("paper", "disturbance"):
        res, _ = _fresh("paper" if form == "paper" else MAIN, True, "nonlinear", scenario="gust", formulation=form)
        err = np.abs(res.reference - res.velocity).max(axis=1)
        rec = recovery_time(res.time, err, 5.0)
        row = next(r for r in rows if "constant" in r[0] and r[1] == form)
        assert row[2] == f"{err.max():.4f}"
        assert row[4] == (f"{rec:.2f}" if rec is not None else "never (within 60 s)")


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("args,needle", [
    (["--mc", "0"], "--mc: must be in [1, 1000000]"),
    (["--mc", "many"], "--mc: expected a whole number"),
    (["--vehicle-mc", "0"], "--vehicle-mc: must be in [1, 1000000]"),
    (["--vehicle-mc", "1e3"], "--vehicle-mc: expected a whole number"),
    (["--jobs", "0"], "--jobs: must be in [1, 256]"),
    (["--seed", "-3"], "--seed: must be in [0, 2**128 - 1]"),
])
def test_bad_arguments_are_one_line_and_exit_2(tmp_path, capsys, args, needle):
    assert main(["report", "--out", str(tmp_path / "r"), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pygen report: error:") and needle in err[0]
    assert not (tmp_path / "r").exists()


def test_unwritable_out_is_one_line_and_exit_2(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert main(["report", "--out", str(blocker / "sub"), "--mc", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pygen report: error: cannot write output directory")


def test_failed_report_leaves_existing_output_untouched(tmp_path, capsys, monkeypatch):
    out = tmp_path / "r"
    out.mkdir()
    (out / "keep.txt").write_text("previous report")

    def boom(*a, **k):
        raise DesignError("synthetic failure halfway")

    monkeypatch.setattr(pygen.cli.report, "build_report", boom)
    assert main(["report", "--out", str(out), "--mc", "1", "--force"]) == 2
    assert "synthetic failure halfway" in capsys.readouterr().err
    assert (out / "keep.txt").read_text() == "previous report"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_shaping_section_numbers_match_fresh_runs_and_lie_above_the_bound(report):
    from pygen.analysis.report.shaping import transfer_bound
    from pygen.analysis.shaped import shaped_metrics

    sd = report["data"]["shaping"]
    bound = [b for b in sd["bound"] if math.isfinite(b["swing_deg"])]
    swings = [b["swing_deg"] for b in bound]
    assert len(bound) >= 5 and all(a > b for a, b in zip(swings, swings[1:]))  # more time, less swing
    # the 1-DOF point is the C on the nonlinear plant, limits on (recomputed here)
    res, _ = _fresh(DesignConfig().weights.preset, True, "nonlinear")
    x = next(q for q in shaped_metrics(res) if q.axis == "x")
    assert sd["points"]["hinf"]["peak_swing_deg"] == pytest.approx(x.peak_swing_deg, rel=1e-9)
    assert sd["points"]["hinf"]["rise_s"] == pytest.approx(x.rise_s, rel=1e-9)
    # nothing that ends at rest beats the bound: at each shaped point's rise, a fresh bound LP swings no more
    p = DesignConfig().plant
    for q in [sd["points"]["hinf_shaped_linear"], sd["points"]["lqr_shaped_linear"]] + sd["curve"]:
        if math.isfinite(q["rise_s"]):
            b = transfer_bound(p, sd["lateral_limit"], 0.01, (math.ceil(q["rise_s"] / 0.01) + 1) * 0.01)
            assert b["swing_deg"] <= q["peak_swing_deg"] + 1e-6, (q, b["swing_deg"])
    assert sd["monte_carlo"]["runs"] == MC and 0.0 <= sd["monte_carlo"]["fraction_within_budget"] <= 1.0
    header, rows = _table(report["md"], "loop")
    assert len(rows) == 6 and float(rows[0][1]) == pytest.approx(x.peak_swing_deg, abs=0.006)


def test_shaping_section_robust_rows_and_bound(report):
    """The robust-preset shaper and the robust bound: the table shows the data, the robust preset
    keeps the swing over the ranges lower than the default shaper, and the bound is a fresh LP's."""
    from pygen.analysis.swing_bound import robust_transfer_bound
    from pygen.design.shaper import box_corners

    sd = report["data"]["shaping"]
    _, rows = _table(report["md"], "shaper")
    assert [r[0].split(" (")[0] for r in rows] == ["default", "robust preset"]
    for row, key, mc in zip(rows, ("hinf_shaped", "hinf_robust_shaped"), ("monte_carlo", "robust_monte_carlo")):
        assert float(row[1]) == pytest.approx(sd["points"][key]["peak_swing_deg"], abs=0.006)
        assert float(row[4]) == pytest.approx(sd[mc]["swing_p95_deg"], abs=0.006)
        assert sd[mc]["runs"] == MC
    assert sd["robust_monte_carlo"]["swing_max_deg"] < sd["monte_carlo"]["swing_max_deg"]
    assert sd["points"]["hinf_robust_shaped"]["rise_s"] > sd["points"]["hinf_shaped"]["rise_s"]
    b16, b15, creep = sd["robust_bound"]
    cfg = DesignConfig()
    r = cfg.reference
    corners = box_corners(cfg.plant, r.m_L_range, r.L_range, r.d_factor_range)
    fresh = robust_transfer_bound(cfg.plant, corners, sd["lateral_limit"], b16["dt"], 15.0, 16.5, pre_s=b16["pre_s"])
    assert fresh["rise_s"] == b16["rise_s"] and b15["rise_s"] > b16["rise_s"] > creep["rise_s"]
    assert f"needs a nominal rise of at least {b16['rise_s']:.2f} s" in report["md"]


def test_shaping_section_bounds_the_fraction_of_the_flown_plants(report):
    """The 95 % bound is over the very plants the robust rows fly, and the prose prints it."""
    from pygen.analysis.shaped import shaped_plants
    from pygen.analysis.swing_bound import fraction_bound

    sd = report["data"]["shaping"]
    fb, cfg = sd["fraction_bound"], DesignConfig()
    mc = sd["monte_carlo"]
    fresh = fraction_bound(cfg.plant, shaped_plants(cfg.plant, mc["runs"], mc["seed"]), 0.95, sd["lateral_limit"],
                           fb["dt"], 15.0, 16.5)
    assert fresh["rise_s"] == fb["rise_s"] and fresh["groups"] == fb["groups"]
    assert fb["plants"] == mc["runs"] and fb["allowed_failures"] == int(0.05 * mc["runs"] + 1e-9)
    assert f"loop needs a nominal rise of at least {fb['rise_s']:.2f} s" in report["md"]


# ----------------------------------------------------------------------------- section 8: the quadrotor


@functools.lru_cache(maxsize=None)
def _inner_design():
    return run_design(inner_loop_config(_design(DesignConfig().weights.preset).config))


def test_vehicle_margins_are_the_designs_margins(report):
    v = report["data"]["vehicle"]
    fresh = {"main": _design(DesignConfig().weights.preset), "inner_loop": _inner_design()}
    _, rows = _table(report["md"], "design")
    by_row = {(r[0], r[1], r[2]): r for r in rows}
    labels = {"main": "default design (ideal plant)", "inner_loop": "inner-loop design"}
    for key, d in fresh.items():
        for got, loop in zip(v["margins"][key]["loops"], d.margins):
            assert got["stable"] == loop.stable and got["label"] == loop.label
            for a_got, a in zip(got["axes"], loop.axes):
                assert a_got["disk_phase_margin_deg"] == pytest.approx(a.disk_phase_margin_deg, rel=1e-9, abs=1e-9)
                assert a_got["critical_delay"] == pytest.approx(a.critical_delay, rel=1e-9, abs=1e-12)
                row = by_row[(labels[key], loop.label, a.axis)]
                assert row[4] == f"{a.disk_phase_margin_deg:.1f}" and row[7] == f"{1e3 * a.critical_delay:.1f}"
    assert v["inner_loop_w_bs"] == list(_inner_design().config.weights.w_bs)


def test_vehicle_pulses_match_fresh_quadrotor_runs(report):
    v = report["data"]["vehicle"]
    d = _inner_design()
    res = simulate(CController.from_code(generate(spec_from_design(d))),
                   nonlinear_plant(d.config.plant, quadrotor(d.config)), get_scenario("paper"))
    m = compute_metrics(res, d.config.plant)
    got = v["pulses"]["inner_loop"]
    by_axis = {p.axis: p for p in m.pulses}
    assert got["overshoot"] == [by_axis[a].overshoot for a in "xyz"]
    assert got["settling"] == [by_axis[a].settling_time for a in "xyz"]
    assert got["peak_swing"] == max(abs(a.peak_deg) for a in m.angles)
    pulse_rows = [r for h, rs in _tables(report["md"]) if h[1].startswith("overshoot") for r in rs]
    assert [r[3] for r in pulse_rows][-1] == f"{got['peak_swing']:.1f}"


def test_the_inner_loop_design_stands_beside_the_pid_baseline_through_the_vehicle(report):
    v = report["data"]["vehicle"]
    b, flown = v["baselines"], v["flown"]
    assert flown == "inner_loop" and v["designs"][flown] == "inner-loop design"
    d = _inner_design()
    cfg = dataclasses.replace(d.config, vehicle=quadrotor(d.config))
    pid = check_corners(cfg, pid_controller((TUNED["x"], TUNED["x"], TUNED["z"]), d.discrete.dt), d.discrete.dt)
    hinf = check_corners(cfg, d.discrete.sys, d.discrete.dt)
    assert b["pid"] == dataclasses.asdict(pid) and b["hinf"] == dataclasses.asdict(hinf)
    assert b["pid_gains"]["x"] == dataclasses.asdict(TUNED["x"])
    _, rows = _table(report["md"], "axis")
    assert rows[0] == ["x", f"{hinf.decay['x']:.3f}", f"{pid.decay['x']:.3f}", f"{1e3 * hinf.extra_delay['x']:.1f}",
                       f"{1e3 * pid.extra_delay['x']:.1f}", f"{hinf.disk_phase_deg['x']:.1f}",
                       f"{pid.disk_phase_deg['x']:.1f}"]
    assert f"stable payload x vehicle corners: {hinf.stable_corners} and {pid.stable_corners} of 64" in report["md"]


def test_a_main_design_through_the_vehicle_is_set_beside_the_point_mass_design():
    cfg = config_from_dict({"weights": {"preset": "quadrotor"}, "synthesis": {"inner_loop": True}})
    main = run_design(cfg)
    designs, labels, flown = vehicle_designs(Study(cfg=cfg, designs={"main": main}, presets=["quadrotor"],
                                                   preset_key={"quadrotor": "main"}))
    assert flown == "main" and set(designs) == set(labels) == {"main", "point_mass"}
    other = designs["point_mass"].config
    assert other.weights.preset == "mission" and not other.synthesis.inner_loop and not other.reference.enabled
    assert other.synthesis.disturbance_gain == DesignConfig().synthesis.disturbance_gain
    assert designs["main"] is main and labels["main"] == "default design (through the vehicle)"


def test_vehicle_monte_carlo_is_in_the_json_and_reproducible(report):
    e = report["data"]["vehicle"]["monte_carlo"]
    samples = e["samples"]
    assert e["n"] == len(samples) == MC
    assert e["fraction_stable"] == np.mean([s["stable"] for s in samples])
    assert e["meets_target"] == (e["fraction_stable"] >= 0.99)
    swing = [s["peak_swing_deg"] for s in samples]
    assert e["peak_swing_pct"][1] == pytest.approx(np.percentile(swing, 50), rel=1e-12)
    assert [s["sample"]["delay"] for s in samples] == [s.delay for s in draw_samples(MC, SEED, _design().config.plant)]
    _, rows = _table(report["md"], "samples")
    assert rows[0][1] == f"{e['fraction_stable']:.3f}" and rows[0][3].split(" / ")[3] == f"{max(swing):.1f}"
    d = _inner_design()
    code = generate(spec_from_design(d))
    _init_worker({"q": (code.files, code.manifest, d.discrete.sys, d.discrete.dt)}, d.config.plant,
                 get_scenario("wind"), quadrotor(d.config), QUADROTOR_SUBSTEPS)
    again = run_sample("q", draw_samples(MC, SEED, d.config.plant)[1])
    assert again.peak_swing_deg == samples[1]["peak_swing_deg"] and again.stable == samples[1]["stable"]


def test_the_mujoco_section_flies_the_designs_in_both_engines_and_a_campaign(report):
    md, mj = report["md"], report["data"]["mujoco"]
    assert "## 9. Through MuJoCo's rigid-body quadrotor" in md
    for key in ("main", "alt_form", "inner_loop"):
        assert set(mj["pulses"][key]) == {"mujoco", "pygen"}
    inner = mj["pulses"]["inner_loop"]
    assert inner["mujoco"]["diverged"] is None and inner["pygen"]["diverged"] is None
    assert abs(inner["mujoco"]["peak_swing"] - inner["pygen"]["peak_swing"]) < 0.5
    mc, quad = mj["monte_carlo"], report["data"]["vehicle"]["monte_carlo"]
    assert mc["n"] == MC and not mc["failed"]
    # the same samples as section 8's campaign: the swing medians of the two engines within 1 deg
    assert abs(mc["peak_swing_deg_pct"][1] - quad["peak_swing_pct"][1]) < 1.0
    headers = [h for h, _ in _tables(md)]
    assert any(h[0] == "engine" and "fraction stable" in h for h in headers)
