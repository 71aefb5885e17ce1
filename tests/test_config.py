"""Configuration parsing and validation: defaults, presets, and one-line errors."""
import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from pygen.core.config import DesignConfig, config_from_dict, config_hash, load_config
from pygen.core.errors import ConfigError


def test_default_is_the_paper_but_for_the_horizontal_sensitivity_bandwidth():
    cfg = load_config()
    assert cfg == DesignConfig()
    assert (cfg.plant.m_c, cfg.plant.m_L, cfg.plant.L, cfg.plant.g) == (2.5, 0.2, 2.0, 9.8)
    assert cfg.weights.preset == "mission" and cfg.weights.w_bs == (0.05, 0.05, 0.162)
    paper = config_from_dict({"weights": {"preset": "paper"}}).weights
    assert paper.w_bs == (0.024, 0.024, 0.162)  # the paper's eq. 14
    assert dataclasses.replace(paper, preset="mission", w_bs=cfg.weights.w_bs) == cfg.weights
    assert cfg.weights.w_bt == (4590.0, 4590.0, 5100.0)
    assert (cfg.weights.order_s, cfg.weights.order_t) == (1, 1)
    assert cfg.reduction.order == 7
    assert cfg.discretisation.dt == 0.01


def test_authors_code_preset_and_override():
    cfg = config_from_dict({"weights": {"preset": "authors-code", "M_s": 300}})
    assert cfg.weights.order_s == 2 and cfg.weights.w_bs == (0.021, 0.0264, 0.162)
    assert cfg.weights.w_bt[2] == 5106.0 and cfg.weights.M_s == 300.0


def test_toml_file_round_trip(tmp_path):
    path = tmp_path / "d.toml"
    path.write_text('[plant]\nm_L = 0.3\n[discretisation]\ndt = 0.001\nmethod = "zoh"\n[reference]\nenabled = false\n')
    cfg = load_config(path)
    assert cfg.plant.m_L == 0.3 and cfg.discretisation.method == "zoh"
    assert config_hash(cfg) != config_hash(load_config())


@pytest.mark.parametrize(
    "raw, key",
    [
        ({"plant": {"m_c": -2.5}}, "plant.m_c"),
        ({"plant": {"m_L": 0}}, "plant.m_L"),
        ({"plant": {"L": "long"}}, "plant.L"),
        ({"plant": {"mass": 1}}, "plant.mass"),
        ({"weights": {"w_bs": [0.02, 0.0, 0.1]}}, "weights.w_bs[1]"),
        ({"weights": {"w_bt": [1, 2]}}, "weights.w_bt"),
        ({"weights": {"M_t": -1}}, "weights.M_t"),
        ({"weights": {"preset": "matlab"}}, "weights.preset"),
        ({"synthesis": {"formulation": "mixed"}}, "synthesis.formulation"),
        ({"synthesis": {"gamma_rtol": 0.1}}, "synthesis.gamma_rtol"),
        ({"reduction": {"method": "hankel"}}, "reduction.method"),
        ({"reduction": {"order": 0}}, "reduction.order"),
        ({"discretisation": {"dt": 0}}, "discretisation.dt"),
        ({"discretisation": {"dt": -0.01}}, "discretisation.dt"),
        ({"discretisation": {"method": "euler"}}, "discretisation.method"),
        ({"target": {"name": "9lives"}}, "target.name"),
        ({"target": {"mcu": "avr"}}, "target.mcu"),
        ({"limits": {"thrust_to_weight": 0.9}}, "limits.thrust_to_weight"),
        ({"limits": {"max_tilt_deg": 95}}, "limits.max_tilt_deg"),
        ({"limits": {"min_thrust_fraction": 1.2}}, "limits.min_thrust_fraction"),
        ({"limits": {"anti_windup": "magic"}}, "limits.anti_windup"),
        ({"limits": {"fault_after": 0}}, "limits.fault_after"),
        ({"limits": {"fault_after": 2.5}}, "limits.fault_after"),
        ({"limits": {"max_error": float("nan")}}, "limits.max_error"),
        ({"limits": {"saturation": "yes"}}, "limits.saturation"),
        ({"limits": {"integrator_cutoff": -1}}, "limits.integrator_cutoff"),
        ({"limits": 3}, "limits"),
        ({"discretisation": {"prewarp": 1000.0}}, "discretisation.prewarp"),
        ({"extra": {}}, "extra"),
        ({"vehicle": {"model": "hexacopter"}}, "vehicle.model"),
        ({"vehicle": {"attitude_order": 3}}, "vehicle.attitude_order"),
        ({"vehicle": {"attitude_bandwidth": 0.1}}, "vehicle.attitude_bandwidth"),
        ({"vehicle": {"attitude_bandwidth": float("inf")}}, "vehicle.attitude_bandwidth"),
        ({"vehicle": {"attitude_damping": 0}}, "vehicle.attitude_damping"),
        ({"vehicle": {"motor_tau": -0.01}}, "vehicle.motor_tau"),
        ({"vehicle": {"delay": 2.0}}, "vehicle.delay"),
        ({"vehicle": {"noise": -1}}, "vehicle.noise"),
        ({"vehicle": {"measurement_rate": -5}}, "vehicle.measurement_rate"),
        ({"vehicle": {"tilt": 1}}, "vehicle.tilt"),
    ],
)
def test_bad_values_name_the_key(raw, key):
    with pytest.raises(ConfigError) as info:
        config_from_dict(raw)
    message = str(info.value)
    assert message.startswith(key + ":") or message.startswith(key + " "), message
    assert "\n" not in message


@pytest.mark.parametrize(
    "toml, needle",
    [
        ("[plant]\nm_c = -1\n", "plant.m_c"),
        ("[weights]\nw_bc = [0, 1, 1]\n", "weights.w_bc[0]"),
        ("[reduction]\norder = 99\n", "reduction.order"),
        ("[weights]\npreset = 'nope'\n", "weights.preset"),
        ("[reduction]\nmethod = 'nope'\n", "reduction.method"),
        ("[discretisation]\ndt = 0.0\n", "discretisation.dt"),
        ("[discretisation]\ndt = 1.5\n", "discretisation.dt"),
        ("[reference]\nknot_s = 0.0\n", "reference.knot_s: must be in (0, 1] s"),
        ("[reference]\nknot_s = 2.0\n", "reference.knot_s: must be in (0, 1] s"),
        ("[reference]\nrow_stride = 0\n", "reference.row_stride: must be in [1, 100] samples"),
        ("[reference]\nrow_stride = 2.5\n", "reference.row_stride"),
        ("not toml at all [", "invalid TOML"),
        ("[limits]\nthrust_to_weight = 'high'\n", "limits.thrust_to_weight"),
        ("[limits]\nunknown_key = 1\n", "limits.unknown_key"),
    ],
)
def test_cli_bad_config_one_line_exit_2(tmp_path, cli, toml, needle):
    path = tmp_path / "bad.toml"
    path.write_text(toml)
    cli("design", "--config", path).assert_one_line_error("design", needle)


def test_failed_build_with_bad_config_leaves_output_untouched(tmp_path, cli):
    out = tmp_path / "out"
    out.mkdir()
    (out / "hinf.c").write_text("/* previous */\n")
    bad = tmp_path / "bad.toml"
    bad.write_text("[discretisation]\ndt = 2.0\n")  # far too slow for the loop (and 5 s of shaper taps)
    cli("build", "--config", bad, "--out", out, "--force").assert_one_line_error("build", "discretisation.dt")
    assert [p.name for p in out.iterdir()] == ["hinf.c"] and (out / "hinf.c").read_text() == "/* previous */\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "out"]


def test_console_script_bad_config_is_one_line(tmp_path):
    """The installed ``pygen`` script itself (not main() in-process): one line, exit 2."""
    script = Path(sys.executable).with_name("pygen")
    assert script.is_file(), f"{script}: the console script is missing; run scripts/setup"
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"[plant]\nm_L = 0.2 # caf\xe9\n")
    r = subprocess.run([str(script), "design", "--config", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2 and r.stdout == "", r.stderr
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("pygen design: error: ") and "not UTF-8" in r.stderr


def test_target_mcu_defaults_to_every_target_and_accepts_all_or_one():
    assert load_config().target.mcu == "all"
    for mcu in ("all", "lpc2148", "cortex-m3", "cortex-m4f", "host"):
        assert config_from_dict({"target": {"mcu": mcu}}).target.mcu == mcu
