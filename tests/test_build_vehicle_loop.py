"""`pygen build` checks the sampled loop through the config's [vehicle] before it emits: for a
quadrotor an unstable one is refused (one line naming the axes and the largest |z|) unless
--allow-unstable-loop, for the paper's point mass it is a warning; the manifest records the loop."""
import json
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# the ideal-plant design (point-mass synthesis) through a 5 rad/s attitude loop: x and y limit-cycle
IDEAL_PLANT = ('[weights]\npreset = "mission"\n[synthesis]\ninner_loop = false\n'
               '[vehicle]\nmodel = "quadrotor"\n')
# synthesised through the same vehicle: stable through it
THROUGH_VEHICLE = '[weights]\npreset = "mission"\nw_bs = [0.012, 0.012, 0.162]\n[synthesis]\ninner_loop = true\n'


@pytest.fixture
def config(tmp_path):
    def write(text):
        path = tmp_path / "c.toml"
        path.write_text(text)
        return path
    return write


def test_a_loop_unstable_through_the_vehicle_is_refused(config, tmp_path, cli):
    r = cli("build", "--config", config(IDEAL_PLANT), "--target", "host", "--out", tmp_path / "o")
    r.assert_one_line_error("build", "is unstable on x, y: largest |z| 1.00")
    assert "--allow-unstable-loop" in r.err and not (tmp_path / "o").exists()


def test_the_flag_builds_it_and_says_so(config, tmp_path, cli):
    r = cli("build", "--config", config(IDEAL_PLANT), "--target", "host", "--out", tmp_path / "o",
            "--allow-unstable-loop")
    assert r.code == 0, r.err
    assert "unstable on x, y" in r.err and "built anyway" in r.err
    m = json.loads((tmp_path / "o" / "hinf.json").read_text())
    assert m["loop"]["stable"] is False and m["loop"]["spectral_radius"] > 1.0
    assert any("unstable on x, y" in w for w in m["warnings"])


def test_manifest_records_the_margins_through_the_vehicle(config, tmp_path, cli):
    r = cli("build", "--config", config(THROUGH_VEHICLE), "--target", "host", "--out", tmp_path / "o")
    assert r.code == 0, r.err
    loop = json.loads((tmp_path / "o" / "hinf.json").read_text())["loop"]
    assert loop["stable"] is True and loop["spectral_radius"] < 1.0 and loop["delay"] == 0.02
    assert loop["label"].startswith("inner loop (second-order zeta 0.7, 5 rad/s; motor 20 ms)")
    assert [a["axis"] for a in loop["axes"]] == ["x", "y", "z"]
    for a in loop["axes"]:
        assert a["stable"] and a["disk_phase_margin_deg"] >= 30.0 and 0.06 <= a["critical_delay"] <= 2.0


def test_the_point_mass_model_warns_and_builds(config, tmp_path, cli):
    text = IDEAL_PLANT.replace('model = "quadrotor"', 'model = "ideal"')
    r = cli("build", "--config", config(text), "--target", "host", "--out", tmp_path / "o")
    assert r.code == 0, r.err
    assert "unstable on x, y" in r.err and "docs/quadrotor.toml" in r.err


def test_the_shipped_quadrotor_config_builds_every_target(tmp_path, cli):
    r = cli("build", "--config", REPO / "docs" / "quadrotor.toml", "--out", tmp_path / "o")
    assert r.code == 0, r.err
    assert "warning" not in r.err
    m = json.loads((tmp_path / "o" / "hinf.json").read_text())
    assert m["loop"]["stable"] and set(m["targets"]) == {"host", "lpc2148", "cortex-m3", "cortex-m4f"}
