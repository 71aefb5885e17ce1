"""The shipped quadrotor config flies its vehicle: stable on the 64 payload x vehicle corners, and at
the configured vehicle and the worst payload corner it keeps the margins, the decay and the wind
rejection a tuned PID reaches; the ideal-plant default does not."""
import math
from pathlib import Path

import pytest

from host_sim.scenarios import get_scenario
from pygen.analysis.closed_loop import fly_design
from pygen.analysis.shaped import format_shaped
from pygen.analysis.vehicle_corners import check_corners, format_check, main
from pygen.core.config import config_from_dict, load_config
from pygen.design.pipeline import run_design

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def quadrotor():
    cfg = load_config(REPO / "docs" / "quadrotor.toml")
    d = run_design(cfg)
    return cfg, d, check_corners(cfg, d.discrete.sys, d.discrete.dt)


def test_stable_on_every_payload_and_vehicle_corner(quadrotor):
    _, _, c = quadrotor
    assert c.corners == 64 and c.stable_corners == 64 and c.largest_radius < 1.0


def test_margins_decay_and_wind_at_the_worst_payload_corner(quadrotor):
    _, _, c = quadrotor
    for a in "xy":
        assert c.extra_delay[a] >= 0.250
    assert c.extra_delay["z"] >= 0.100
    for a in "xyz":
        assert c.disk_phase_deg[a] >= 30.0
        assert c.decay[a] >= 0.5
    assert c.wind_error <= 1e-3
    # x and y are one problem: the worst corners are the same ones
    assert c.worst["decay x"] == c.worst["decay y"] == "m_L 0.4 kg, L 2.5 m, d x0.5"


def test_the_ideal_plant_design_is_unstable_through_the_same_vehicle():
    cfg = config_from_dict({"weights": {"preset": "mission"}, "synthesis": {"inner_loop": False}})
    d = run_design(cfg)
    c = check_corners(cfg, d.discrete.sys, d.discrete.dt)
    assert c.stable_corners < c.corners and math.isinf(c.wind_error)
    assert c.decay["x"] < 0  # |z| > 1 at the configured vehicle


def test_the_printout_names_every_figure(quadrotor, capsys):
    _, _, c = quadrotor
    text = format_check(c)
    assert "stable on 64 of 64" in text and text.count("extra delay") == 3
    assert main(["--config", str(REPO / "nowhere.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nowhere.toml" in err


def test_the_docs_quote_the_printed_figures(quadrotor):
    _, _, c = quadrotor
    text = " ".join((REPO / "docs" / "measured.md").read_text().split())
    quoted = (f"extra delay {c.extra_delay['x'] * 1e3:.0f} ms in x and y and {c.extra_delay['z'] * 1e3:.0f} ms in z, "
              f"disk phase {c.disk_phase_deg['x']:.1f} / {c.disk_phase_deg['z']:.1f} deg, slowest decay "
              f"{c.decay['x']:.3f} / {c.decay['z']:.3f} /s, and {c.wind_error:.1e} m/s")
    assert quoted.replace("e-04", "e-4") in text, quoted


@pytest.fixture(scope="module")
def shaped_flight(quadrotor):
    _, d, _ = quadrotor
    return fly_design(d, get_scenario("paper"), "c", "nonlinear", "modal", "float32", "quadrotor", shaped=True)


def test_the_shaper_designed_through_the_vehicle_flies_it(quadrotor, shaped_flight):
    _, d, _ = quadrotor
    assert d.shaper is not None and d.shaper.spec.max_swing_deg == 16.0
    for p in shaped_flight.shaped:
        assert p.peak_swing_deg <= 16.5 and p.rise_s <= 1.8 and p.overshoot <= 0.03
        assert p.residual_deg[0] <= 1.0 and p.residual_deg[1] <= 0.1


def test_the_docs_quote_the_shaped_flight(shaped_flight):
    doc = (REPO / "docs" / "measured.md").read_text()
    for line in format_shaped(shaped_flight.shaped).splitlines():
        assert line.strip() in doc, line
