"""``pygen tune``: the [specs] section, the seeded search on dask, tuned.toml and the verdict.

The searches here are tiny (budgets of 1 and 2, 20 Monte Carlo samples, a config without the
shaper, whose LP alone costs about half a minute): they check the machinery (determinism over
workers, the written file, the verdict, Ctrl-C), not what a real budget finds
(benchmarks/bench_tune.py measures that). The shipped quadrotor design is evaluated in full once
(a module fixture, shaper LP and 1000 Monte Carlo samples included): the default [specs] are
defined as what it meets, and the docs quote its figures.
"""
import json
import math
import os
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from pygen.analysis.robustness import RANGES, VEHICLE_RANGES, draw_samples
from pygen.analysis.tune.candidates import (PARAMETERS, SIGNIFICANT, around, frozen_parameters, latin_hypercube,
                                            start_candidate)
from pygen.analysis.tune.evaluate import evaluate, evaluate_cheap
from pygen.analysis.tune.requirements import REQUIREMENTS, margin, smallest_margin
from pygen.analysis.tune.search import round_sizes
from pygen.cli.main import main
from pygen.core.config import SpecsSpec, config_from_dict, config_hash, load_config

REPO = Path(__file__).resolve().parents[1]

#: The shipped quadrotor design without its shaper, and a Monte Carlo of 20 samples: a quick search.
FAST = """\
# a quick tune: the quadrotor design without its shaper
[weights]
preset = "quadrotor"  # the shipped weights

[synthesis]
inner_loop = true
disturbance_gain = 3.3

[vehicle]
model = "quadrotor"
# the user's own note, kept by tune

[reference]
enabled = false

[specs]
mc_samples = 20
"""

#: The paper-family design for the point mass, flown through the quadrotor.
IDEAL_PLANT_DESIGN = {"weights": {"preset": "mission"}, "synthesis": {"inner_loop": False},
                      "reference": {"enabled": False}, "vehicle": {"model": "quadrotor"}}


def test_specs_defaults_span_the_campaign_vehicle_ranges():
    s = SpecsSpec()
    assert (s.attitude_bandwidth_range, s.motor_tau_range, s.delay_range) == tuple(VEHICLE_RANGES.values())


def test_the_monte_carlo_draws_from_the_configs_ranges_and_by_default_as_the_report_does():
    cfg = config_from_dict({})
    r, sp = cfg.reference, cfg.specs
    mine = ({"m_L": r.m_L_range, "L": r.L_range, "d_factor": r.d_factor_range},
            {"attitude_bandwidth": sp.attitude_bandwidth_range, "motor_tau": sp.motor_tau_range, "delay": sp.delay_range})
    assert mine == (RANGES, VEHICLE_RANGES)
    assert draw_samples(6, 2, cfg.plant, *mine) == draw_samples(6, 2, cfg.plant)
    heavy = draw_samples(50, 2, cfg.plant, {"m_L": (1.0, 2.0), "L": (3.0, 4.0), "d_factor": (1.0, 1.0)},
                         {**VEHICLE_RANGES, "delay": (0.05, 0.06)})
    assert all(1.0 <= s.m_L <= 2.0 and 3.0 <= s.L <= 4.0 and 0.05 <= s.delay <= 0.06 for s in heavy)


def test_specs_do_not_change_the_config_hash():
    base = config_from_dict({})
    assert config_hash(config_from_dict({"specs": {"min_decay": 0.7, "mc_samples": 50}})) == config_hash(base)
    assert config_from_dict({"specs": {"min_decay": 0.7}}).specs.min_decay == 0.7


@pytest.mark.parametrize("table, needle", [
    ("min_extra_delay_xy = -0.1", "specs.min_extra_delay_xy: must be in [0, 10]"),
    ("max_swing_deg = 0", "specs.max_swing_deg: must be in (0, 90]"),
    ("delay_range = []", "specs.delay_range: expected a list of 2 numbers"),
    ("motor_tau_range = [0.04, 0.01]", "specs.motor_tau_range: expected 0 <= low <= high <= 1"),
    ("attitude_bandwidth_range = [6.0, 10.0]", "does not hold the configured vehicle.attitude_bandwidth 5"),
    ("max_swing_deg = 18.0\nmax_corner_swing_deg = 17.0", "specs.max_corner_swing_deg: must be >= specs.max_swing_deg"),
    ("min_tracking_fraction = 1.5", "specs.min_tracking_fraction: must be in [0, 1]"),
    ("mc_samples = 0", "specs.mc_samples: must be in [1, 100000]"),
    ("min_decay = true", "specs.min_decay: expected a number"),
    ("shaper = 1", "specs.shaper: unknown key"),
])
def test_bad_specs_are_one_line_and_exit_2(cli, tmp_path, table, needle):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(f"[specs]\n{table}\n")
    out = tmp_path / "out"
    cli("tune", "--config", cfg, "--budget", "1", "--out", out).assert_one_line_error("tune", needle)
    assert not out.exists()


def test_a_vehicle_outside_the_specs_ranges_is_a_config_for_every_command_but_tune(cli, tmp_path):
    """[specs] ranges bound what pygen tune checks; a config that is never tuned may fly any vehicle."""
    cfg = tmp_path / "slow-vehicle.toml"
    cfg.write_text("[vehicle]\ndelay = 0.3\nmotor_tau = 0.0\n")
    assert load_config(cfg).vehicle.delay == 0.3
    out = tmp_path / "out"
    cli("tune", "--config", cfg, "--budget", "1", "--out", out).assert_one_line_error(
        "tune", "specs.motor_tau_range: [0.01, 0.04] does not hold the configured vehicle.motor_tau 0")
    assert not out.exists()


def test_payload_ranges_that_miss_the_nominal_payload_are_refused(cli, tmp_path):
    cfg = tmp_path / "heavy.toml"
    cfg.write_text("[plant]\nm_L = 1.5\n")
    cli("tune", "--config", cfg, "--out", tmp_path / "out").assert_one_line_error(
        "tune", "reference.m_L_range: [0.1, 0.4] does not hold plant.m_L 1.5")


def test_bad_flags_and_an_unreachable_scheduler_are_refused_before_any_work(cli, tmp_path):
    out = tmp_path / "out"
    cli("tune", "--budget", "0", "--out", out).assert_one_line_error("tune", "--budget: must be in [1,")
    cli("tune", "--jobs", "1", "--scheduler", "tcp://127.0.0.1:9", "--out", out).assert_one_line_error(
        "tune", "--jobs and --scheduler exclude each other")
    cli("tune", "--scheduler", "tcp://127.0.0.1:9", "--out", out).assert_one_line_error(
        "tune", "cannot connect to a dask scheduler")
    assert not out.exists()


def test_margins_are_relative_to_the_target_and_signed():
    s = SpecsSpec()
    by_key = {r.key: r for r in REQUIREMENTS}
    assert margin(by_key["min_decay"], 0.45, s) == pytest.approx(-0.1)
    assert margin(by_key["max_wind_error"], 5e-4, s) == pytest.approx(0.5)
    assert margin(by_key["min_extra_delay_xy"], math.inf, s) == math.inf
    assert margin(by_key["max_swing_deg"], math.nan, s) == -math.inf
    assert smallest_margin({"min_decay": 0.55, "max_wind_error": 9e-4}, s) == (pytest.approx(0.1), "max_wind_error")


def test_candidates_come_from_the_seed_rounded_and_around_the_users_design():
    cfg = load_config(REPO / "docs" / "quadrotor.toml")
    start = start_candidate(cfg)
    a, b = latin_hypercube(start, 8, 3, 1), latin_hypercube(start, 8, 3, 1)
    assert a == b and a != latin_hypercube(start, 8, 4, 1)
    assert [c.index for c in a] == list(range(1, 9))
    for c in a + around(a[0], start, 4, 3, 1, 0.5, 9):
        assert all(float(f"{v:.{SIGNIFICANT}g}") == v for v in c.values)
        assert abs(c.order - start.order) <= 2
    # within the first round's half-widths, in log space
    for c in a:
        for (name, width), v, s in zip(PARAMETERS, c.values, start.values):
            assert abs(math.log10(v / s)) <= width + 1e-3, name
    # without a shaper its budgets do not move; candidate 0 is the user's config itself
    no_shaper = config_from_dict({"reference": {"enabled": False}})
    frozen = frozen_parameters(no_shaper)
    s0 = start_candidate(no_shaper)
    for c in latin_hypercube(s0, 6, 0, 1, frozen):
        assert c.values[-2:] == s0.values[-2:]
    assert start.apply(cfg, start) == cfg
    assert round_sizes(200) == [100, 34, 33, 33] and sum(round_sizes(7)) == 7 and round_sizes(1) == [1]


def test_a_candidate_unstable_through_the_vehicle_is_rejected_at_the_cheap_stage():
    # the ideal-plant design flown through the quadrotor: unstable on some corners
    cfg = config_from_dict({**IDEAL_PLANT_DESIGN, "specs": {"mc_samples": 5}})
    e = evaluate(cfg, start_candidate(cfg), full=True)
    assert e.stage == "rejected" and "unstable on" in e.reason and e.stable_corners < e.corners
    assert "max_gust_swing_deg" not in e.figures and "min_tracking_fraction" not in e.figures


def test_a_failed_design_is_rejected_with_its_reason():
    cfg = config_from_dict({"synthesis": {"inner_loop": True}, "vehicle": {"model": "quadrotor"},
                            "reduction": {"order": 1}})
    e, design = evaluate_cheap(cfg, start_candidate(cfg))
    assert (e.stage, design) == ("rejected", None) and e.reason.startswith("design: ")


def test_ctrl_c_during_the_search_leaves_no_tuned_toml(tmp_path):
    cfg = tmp_path / "fast.toml"
    cfg.write_text(FAST)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-m", "pygen.cli", "tune", "--config", str(cfg), "--budget", "40",
                             "--jobs", "1", "--out", "out"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    seen = []
    for line in proc.stderr:  # the first finished evaluation: the cluster runs, nothing is written yet
        seen.append(line)
        if "evaluations; best so far" in line:
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, "".join(seen) + err
    assert err.strip().splitlines()[-1] == "pygen tune: interrupted", err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fast.toml"]


@pytest.fixture(scope="module")
def fast_runs(tmp_path_factory):
    """The same budget-2 search of FAST on 1 and on 2 workers (one cluster each)."""
    root = tmp_path_factory.mktemp("tune")
    cfg = root / "fast.toml"
    cfg.write_text(FAST)
    out = {}
    for jobs in (1, 2):
        code = main(["tune", "--config", str(cfg), "--budget", "2", "--seed", "5", "--jobs", str(jobs),
                     "--out", str(root / f"j{jobs}")])
        out[jobs] = (code, root / f"j{jobs}")
    return cfg, out


def test_one_and_two_workers_write_the_same_tuned_toml(fast_runs):
    _, out = fast_runs
    (c1, d1), (c2, d2) = out[1], out[2]
    assert c1 == c2 and c1 in (0, 1)
    assert (d1 / "tuned.toml").read_bytes() == (d2 / "tuned.toml").read_bytes()
    assert (d1 / "tune.json").read_bytes() == (d2 / "tune.json").read_bytes()


def test_tuned_toml_keeps_the_users_keys_and_comments_and_is_the_chosen_design(fast_runs):
    cfg_path, out = fast_runs
    text = (out[1][1] / "tuned.toml").read_text()
    for line in FAST.splitlines():
        if line.startswith("#") or line.startswith("[") or "preset" in line or "model" in line:
            assert line in text, line
    assert text.startswith("# pygen tune (budget 2, seed 5): candidate ")
    data = json.loads((out[1][1] / "tune.json").read_text())
    user = load_config(cfg_path)
    tuned = config_from_dict(tomllib.loads(text))
    chosen = data["chosen"]["values"]
    start = start_candidate(user)
    # what the file says is the candidate that was evaluated, value for value
    assert start_candidate(tuned).as_dict() == {**chosen, **{k: start.as_dict()[k] for k in
                                                             ("swing_budget", "corner_budget")}}
    assert (tuned.vehicle, tuned.specs, tuned.plant) == (user.vehicle, user.specs, user.plant)
    assert [r["key"] for r in data["table"]] == [r.key for r in REQUIREMENTS if not r.shaped]
    assert data["candidates"]["full"] >= 1 and data["binding"]


def test_an_unmet_spec_is_a_result_with_the_closest_candidate(cli, tmp_path):
    cfg = tmp_path / "hard.toml"
    cfg.write_text(FAST + "min_decay = 5.0  # no loop through this vehicle decays that fast\n")
    r = cli("tune", "--config", cfg, "--budget", "1", "--jobs", "1", "--out", tmp_path / "out")
    assert r.code == 1, r.err[-2000:]
    assert "NOT MET" in r.out and "no candidate meets every requirement" in r.out
    assert "min_decay (best reached 0.50" in r.out
    text = (tmp_path / "out" / "tuned.toml").read_text()
    assert "# CLOSEST candidate: it does NOT meet every [specs] requirement; unmet: min_decay" in text
    assert "no loop through this vehicle decays that fast" in text
    data = json.loads((tmp_path / "out" / "tune.json").read_text())
    assert data["met"] is False and data["binding"] == "min_decay"


def test_a_search_that_finds_only_unstable_candidates_says_so_in_json(cli, tmp_path):
    cfg = tmp_path / "ideal.toml"  # the ideal-plant design, flown through the quadrotor
    cfg.write_text('[weights]\npreset = "mission"\n[synthesis]\ninner_loop = false\n[reference]\nenabled = false\n'
                   '[vehicle]\nmodel = "quadrotor"\n[specs]\nmc_samples = 5\n')
    r = cli("tune", "--config", cfg, "--budget", "1", "--jobs", "1", "--out", tmp_path / "out", "--json")
    assert r.code == 1, r.err[-2000:]
    data = json.loads(r.out)
    assert data == json.loads((tmp_path / "out" / "tune.json").read_text())
    assert data["met"] is False and data["chosen"]["stage"] == "rejected" and "unstable on" in data["chosen"]["reason"]
    assert data["candidates"] == {"rejected": 1, "cheap": 0, "full": 0}


@pytest.fixture(scope="module")
def shipped():
    """The full evaluation of docs/quadrotor.toml as shipped (its shaper LP alone takes about half
    a minute on an idle core: once per module)."""
    cfg = load_config(REPO / "docs" / "quadrotor.toml")
    return cfg, evaluate(cfg, start_candidate(cfg), full=True)


def test_the_shipped_quadrotor_design_meets_the_default_specs(shipped):
    cfg, e = shipped
    assert cfg.specs == SpecsSpec()
    assert e.stage == "full" and not e.reason and e.stable_corners == e.corners == 64
    assert smallest_margin(e.figures, cfg.specs)[0] >= 0, e.figures
    assert {r.key for r in REQUIREMENTS} == set(e.figures)


def test_tunes_figures_are_those_the_other_commands_print(shipped):
    # the corner check as docs/measured.md quotes it (python -m pygen.analysis.vehicle_corners) and the
    # shaped nominal flight of pygen sim --vehicle quadrotor --shaped (the same table there)
    _, e = shipped
    doc = " ".join((REPO / "docs" / "measured.md").read_text().split())
    f = e.figures
    assert (f"extra delay {f['min_extra_delay_xy'] * 1e3:.0f} ms in x and y and {f['min_extra_delay_z'] * 1e3:.0f} ms "
            f"in z, disk phase {f['min_disk_phase_deg']:.1f}") in doc
    assert f"slowest decay {f['min_decay']:.3f}" in doc
    # worst of the x and y pulses, each as the table prints it
    for text in (f"{f['max_swing_deg']:.2f} deg", f"{f['max_rise_s']:.3f} s", f"{f['max_overshoot']:.4f} m/s",
                 f"{f['max_residual_deg']:.3f} /"):
        assert text in doc, text


def test_the_docs_quote_the_shipped_designs_figures(shipped):
    _, e = shipped
    f = e.figures
    doc = " ".join((REPO / "docs" / "commands.md").read_text().split())
    quoted = (f"stable on {e.stable_corners} of {e.corners} corners, extra delay {f['min_extra_delay_xy'] * 1e3:.0f} ms "
              f"in x and y and {f['min_extra_delay_z'] * 1e3:.0f} ms in z, disk phase {f['min_disk_phase_deg']:.1f} deg, "
              f"slowest decay {f['min_decay']:.3f} /s, {f['max_wind_error']:.1e} m/s of wind error, shaped swing "
              f"{f['max_swing_deg']:.2f} deg nominal and {f['max_corner_swing_deg']:.2f} deg on the worst corner, rise "
              f"{f['max_rise_s']:.3f} s, residual {f['max_residual_deg']:.3f} deg, overshoot {f['max_overshoot']:.4f} m/s, "
              f"{f['max_gust_swing_deg']:.3f} deg after the gust, tracking in {f['min_tracking_fraction']:.1%} of "
              f"{SpecsSpec().mc_samples} samples").replace("e-04", "e-4").replace("%", " %")
    assert quoted in doc, quoted
