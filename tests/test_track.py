"""NAME_track: the generated shaped loop, its float32 twin and its safety logic.

Fast tests use a synthetic shaper (random taps of the right kind: the reference
filter sums to 1, the feed-forward filter to 0) so the arithmetic is exercised
without the LP; the slow ones design the default shaper and fly it on the
paper's pulses (nonlinear plant, force limits on, generated C).
"""
import dataclasses
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from libfuzzer import float_list, run_harness, seed_inputs

from host_sim.plant_fast import linear_plant
from host_sim.reference import STATUS
from host_sim.track import CTrack, Float32Track, TrackAdapter
from pygen.analysis.shaped import run_shaped, shaped_metrics
from pygen.cli.main import main
from pygen.codegen.render import generate
from pygen.codegen.spec import STYLES, spec_from_design
from pygen.core.config import config_from_dict
from pygen.core.errors import ConfigError
from pygen.design.pipeline import run_design
from pygen.design.shaper import Shaper, ShaperSpec
from pygen.toolchain import firmware as fw

sys.path.insert(0, str(Path(__file__).parent))
from test_misra import blocking, misra_findings, rule_categories  # noqa: E402

TAPS = 37


def synthetic_shaper(seed=0, taps=TAPS):
    rng = np.random.default_rng(seed)
    h_r = rng.uniform(0.0, 1.0, taps)
    h_r /= h_r.sum()
    h_f = rng.normal(0.0, 2.0, taps)
    h_f -= h_f.mean()
    return Shaper(taps=(h_r, h_r[::-1].copy(), np.ones(1)), ff_taps=(h_f, -h_f, np.zeros(1)),
                  dt=0.01, spec=ShaperSpec(), predicted={})


@pytest.fixture(scope="module")
def design(default_design):
    return default_design


def _code(design, shaper, realisation="modal", style="straight"):
    spec = spec_from_design(design, realisation=realisation, style=style)
    assert spec.shaper is None  # [reference] is off by default
    return generate(dataclasses.replace(spec, shaper=shaper))


def _same(a, b):
    return np.array_equal(np.asarray(a, np.float32).view(np.uint32), np.asarray(b, np.float32).view(np.uint32))


def _hostile_inputs(rng, k):
    r = rng.uniform(-8.0, 8.0, 3)
    v = rng.normal(0.0, 4.0, 3)
    special = (math.nan, math.inf, -math.inf, 1e38, -0.0, 5.0, -5.0, 5.000001, 60.0, 1e-45)
    if k % 11 == 0:
        r[k % 3] = special[k % len(special)]
    if k % 13 == 0:
        v[(k + 1) % 3] = special[(k // 13) % len(special)]
    if 400 <= k < 420:  # a run of rejected samples: FAULT, then recovery
        r[0] = math.nan
    return r, v


@pytest.mark.parametrize("realisation", ["modal", "dense", "delta"])
@pytest.mark.parametrize("style", STYLES)
def test_c_and_twin_agree_bit_for_bit_on_hostile_inputs(design, realisation, style):
    shaper = synthetic_shaper(1)
    code = _code(design, shaper, realisation, style)
    c, twin = CTrack.from_code(code), Float32Track(code, shaper)
    rng = np.random.default_rng(2)
    seen = set()
    for k in range(1500):
        r, v = _hostile_inputs(rng, k)
        uc, sc = c.step(r, v)
        ut, st = twin.step(r, v)
        assert sc == st and _same(uc, ut), (k, r, v, sc, st, uc, ut)
        assert np.all(np.isfinite(uc)) and np.all(uc >= code.safety.u_min - 1e-4) and np.all(uc <= code.safety.u_max + 1e-4)
        seen.add(sc)
    assert {STATUS["OK"], STATUS["SATURATED"], STATUS["INVALID_INPUT"], STATUS["FAULT"]} <= seen
    # the ring buffer and the held output are the same too
    assert int(c.state.head) == twin.head
    assert _same([c.state.r_hist[i][a] for i in range(TAPS) for a in range(3)], twin.r_hist.ravel())


def test_nan_reference_is_a_rejected_sample_and_the_shaper_does_not_advance(design):
    shaper = synthetic_shaper(3)
    code = _code(design, shaper)
    c = CTrack.from_code(code)
    for _ in range(5):
        u_ok, status = c.step([1.0, -2.0, 0.5], [0.0, 0.0, 0.0])
        assert status in (STATUS["OK"], STATUS["SATURATED"])
    head = int(c.state.head)
    hist = [c.state.r_hist[i][0] for i in range(TAPS)]
    fault_after = code.safety.fault_after
    for k in range(1, fault_after):
        u, status = c.step([math.nan, 0.0, 0.0], [0.0, 0.0, 0.0])
        assert status == STATUS["INVALID_INPUT"] and _same(u, u_ok)  # last output held
        assert int(c.state.head) == head and [c.state.r_hist[i][0] for i in range(TAPS)] == hist
    u, status = c.step([0.0, math.inf, 0.0], [0.0, 0.0, 0.0])
    assert status == STATUS["FAULT"]
    np.testing.assert_array_equal(u, np.float32(code.safety.u_safe))  # hover trim (clamped)
    u, status = c.step([0.0, 0.0, 0.0], [0.0, 0.0, math.nan])  # a NaN velocity is rejected alike
    assert status == STATUS["FAULT"]
    u, status = c.step([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert status in (STATUS["OK"], STATUS["SATURATED"]) and np.all(np.isfinite(u))


def test_reference_outside_the_envelope_is_clamped_and_reported(design):
    shaper = synthetic_shaper(4)
    code = _code(design, shaper)
    a, b = CTrack.from_code(code), CTrack.from_code(code)
    step = shaper.spec.step
    for k in range(60):
        far = [40.0, -1e30, 3.0] if k < 30 else [step, -step, 3.0]
        ua, sa = a.step(far, [0.1, 0.0, 0.0])
        ub, sb = b.step([step, -step, 3.0], [0.1, 0.0, 0.0])
        assert _same(ua, ub)  # beyond +-step is exactly +-step
        if k < 30:
            assert sa == STATUS["SATURATED"]
    assert a.step([step, 0.0, 0.0], [0.0, 0.0, 0.0])[1] != STATUS["INVALID_INPUT"]


def test_track_c_has_no_required_misra_violation(tmp_path, design):
    for realisation in ("modal", "dense"):
        for style in STYLES:
            code = _code(design, synthetic_shaper(5), realisation, style)
            for name, text in code.files.items():
                if not name.endswith(".cdef.h"):
                    (tmp_path / name).write_text(text)
            assert "hinf_track" in code.files["hinf.h"]
            bad = blocking(misra_findings(tmp_path, ["hinf.c", "hinf.h"]), rule_categories())
            assert not bad, (realisation, style, bad)


def test_without_a_shaper_the_generated_c_has_no_track(design):
    code = generate(spec_from_design(design))
    assert "_track" not in code.files["hinf.h"] and "_track" not in code.files["hinf.c"]
    assert "PYGEN_CONTROLLER_HAS_TRACK" not in code.files["hinf.h"]


def test_generation_is_reproducible(design):
    a = _code(design, synthetic_shaper(6)).files
    b = _code(design, synthetic_shaper(6)).files
    assert a == b


@pytest.mark.parametrize("raw, problem", [
    ({"max_swing_deg": 0.5}, r"reference\.max_swing_deg: must be in \[1, 60\]"),
    ({"max_swing_deg": 20.0, "max_swing_off_nominal_deg": 16.5}, r"reference\.max_swing_off_nominal_deg"),
    ({"step": -1.0}, r"reference\.step"),
    ({"m_L_range": [0.4, 0.1]}, r"reference\.m_L_range"),
    ({"L_range": [0.0, 2.0]}, r"reference\.L_range"),
    ({"duration": 0.005, "enabled": True}, r"reference\.duration: must span 2 to 1000"),
    ({"duration": 20.0}, r"reference\.duration: must be in \(0, 10\]"),
    ({"duration": 0.0}, r"reference\.duration"),
    ({"max_rise_s": -1.0}, r"reference\.max_rise_s"),
    ({"enabled": 1}, r"reference\.enabled: expected true or false"),
    ({"colour": 1}, r"reference\.colour: unknown key"),
])
def test_bad_reference_section_is_one_line(raw, problem):
    """Each bad [reference] value is one line naming the key (dt = 0.001 s: 2500 taps only when enabled)."""
    with pytest.raises(ConfigError, match=problem) as exc:
        config_from_dict({"reference": raw})
    assert "\n" not in str(exc.value)


def test_firmware_loop_calls_track_when_generated(tmp_path, design):
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.fail("arm-none-eabi-gcc missing: run scripts/setup")
    code = _code(design, synthetic_shaper(7))
    ctrl = tmp_path / "ctrl"
    ctrl.mkdir()
    for name in ("hinf.h", "hinf.c"):
        (ctrl / name).write_text(code.files[name])
    image = fw.build_firmware("cortex-m4f", ctrl, "hinf", tmp_path / "out", code.manifest.dt)
    nm = subprocess.run(["arm-none-eabi-nm", str(image.elf)], capture_output=True, text=True, check=True).stdout
    names = {line.split()[-1] for line in nm.splitlines() if line.strip()}
    assert {"hinf_track", "hinf_track_init"} <= names


# ---- the designed default shaper on the paper's pulses -------------------------------------

@pytest.fixture(scope="module")
def shaped(design):
    cfg = config_from_dict({"reference": {"enabled": True}})
    d = run_design(cfg)
    spec = spec_from_design(d)
    return d, spec.shaper, generate(spec)


@pytest.mark.slow
def test_paper_pulses_meet_the_nominal_targets_and_c_equals_twin(shaped):
    d, shaper, code = shaped
    c_run = run_shaped(code, d.config.plant)
    twin_run = run_shaped(code, d.config.plant, track=Float32Track(code, shaper))
    assert _same(c_run.force, twin_run.force)  # bit for bit over the whole closed loop
    pulses = shaped_metrics(c_run)
    assert [p.axis for p in pulses] == ["x", "y"]
    for p in pulses:  # nominal plant, 15 deg budget
        assert p.peak_swing_deg <= 15.0
        assert p.rise_s <= 1.55
        assert p.residual_deg[0] <= 0.5 and p.residual_deg[1] <= 0.05
        assert p.overshoot <= 0.02
    unshaped = shaped_metrics(run_shaped(code, d.config.plant, track=_Unshaped(code)))
    assert min(p.peak_swing_deg for p in unshaped) > 20.0  # the shaper is what holds the budget


class _Unshaped:
    """NAME_step on r - v through the same adapter (the 1-DOF loop)."""

    def __init__(self, code):
        self.c = CTrack.from_code(code)

    def init(self):
        self.c.init()

    def step(self, r, v):
        ffi, lib = self.c.host.ffi, self.c.host.lib
        e = ffi.new("float[3]", [float(np.float32(a) - np.float32(b)) for a, b in zip(r, v)])
        u = ffi.new("float[3]")
        status = lib.hinf_step(ffi.addressof(self.c.state, "ctl"), e, u)
        return np.frombuffer(ffi.buffer(u), np.float32).copy(), int(status)


@pytest.mark.slow
def test_designed_shaper_keeps_its_design_figures(shaped):
    _, shaper, _ = shaped
    p = shaper.predicted
    assert p["peak_swing_deg"] <= 15.0 * shaper.spec.swing_margin + 1e-6
    assert p["rise_s"] <= shaper.spec.max_rise + 1e-9
    assert abs(shaper.taps[0].sum() - 1.0) < 1e-9 and abs(shaper.ff_taps[0].sum()) < 1e-9
    np.testing.assert_array_equal(shaper.taps[0], shaper.taps[1])


@pytest.mark.slow
@pytest.mark.parametrize("realisation, style", [("modal", "straight"), ("dense", "loops")])
def test_libfuzzer_track_no_sanitizer_report(tmp_path, design, realisation, style):
    """libFuzzer with ASan+UBSan over NAME_track: every output finite and within the limits, for
    at least 200,000 samples (every special value on every entry from the seed corpus, then 500
    mutated inputs; tests/test_safety.py says how the count was chosen)."""
    code = _code(design, synthetic_shaper(8), realisation, style)
    files = {name: code.files[name] for name in ("hinf.h", "hinf.c")}
    (vectors, *_) = run_harness(tmp_path, "fuzz_track.c", files, [
        "-DPYGEN_TRACK_STATE=hinf_track_t", "-DPYGEN_TRACK_INIT=hinf_track_init", "-DPYGEN_TRACK=hinf_track",
        f"-DPYGEN_U_MIN={float_list(code.safety.u_min)}", f"-DPYGEN_U_MAX={float_list(code.safety.u_max)}"],
        runs=500, marker="pygen-fuzz-track vectors ", counts=1, seeds=seed_inputs(6, (0.5, 5.0)))
    assert vectors >= 200_000, vectors


@pytest.mark.slow
def test_cli_sim_shaped_prints_the_shaped_figures(shaped, capsys):
    rc = main(["sim", "--shaped"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "controller c+track" in out and "vs float64+track" in out
    rows = {line.split()[0]: line.split() for line in out.splitlines() if line.strip().startswith(("x ", "y "))
            and "deg" in line}
    assert float(rows["x"][1]) <= 15.0 and float(rows["x"][3]) <= 1.55


@pytest.mark.slow
def test_cli_sim_shaped_q31_is_one_line(shaped, capsys):
    rc = main(["sim", "--shaped", "--arithmetic", "q31"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "--shaped: NAME_track is generated for float32" in err


def test_reference_span_is_checked_against_dt_only_when_enabled():
    assert config_from_dict({"discretisation": {"dt": 0.001}}).reference.duration == 2.5
    with pytest.raises(ConfigError, match=r"2500|2\.5 s at dt 0\.001"):
        config_from_dict({"discretisation": {"dt": 0.001}, "reference": {"enabled": True}})


def test_shaped_metrics_measure_the_axis_own_swing_and_windows(design):
    shaper = synthetic_shaper(9)
    code = _code(design, shaper)
    res = run_shaped(code, design.config.plant, plant=linear_plant(design.plant, design.config.plant))
    x, y = shaped_metrics(res)
    t, theta = res.time, np.abs(res.angles_deg[:, 1])
    assert x.axis == "x" and x.peak_swing_deg == theta.max()
    window = ((t >= 23.0) & (t < 35.0)) | (t >= 38.0)  # 3 s after the x edges at 20 s and 35 s
    assert x.residual_deg[0] == theta[window].max()
    assert x.residual_deg[0] >= x.residual_deg[1] and x.overshoot >= 0.0
    assert y.peak_swing_deg == np.abs(res.angles_deg[:, 0]).max()
    assert 0.1 < x.rise_s < 5.0
