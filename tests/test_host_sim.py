"""Closed-loop host simulation: plant twin, loop semantics, design agreement, CLI, speed.

Independent references: :func:`pygen.core.model.state_derivative` (numpy, 5x5 solve),
a plain Python RK4 + sampled loop written here from the definitions, the
float64 design, closed-form metric values for synthetic traces.
"""
import dataclasses
import functools
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from host_sim.fil.plant import HostLoop
from host_sim.fil.protocol import ForceFrame
from host_sim.metrics import compute_metrics, deviation, format_metrics, metrics_to_dict
from host_sim.plant_fast import linear_plant, load_plant_module, nonlinear_plant
from host_sim.scenarios import (
    Pulse, Scenario, ScenarioError, Wind, get_scenario, scaled, scenario_signals,
)
from host_sim.controllers import CController, Float64Controller, Float32Controller
from host_sim.simulate import SimResult, SimState, SimulationError, simulate
from pygen.cli.main import main
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import config_from_dict
from pygen.design.pipeline import run_design
from pygen.core.model import PlantParams, hover_force, state_derivative

PARAMS = PlantParams()


@functools.lru_cache(maxsize=None)
def _design(dt, saturation=True):
    raw = {"discretisation": {"dt": dt}}
    if not saturation:
        raw["limits"] = {"saturation": False}
    design = run_design(config_from_dict(raw))
    return design, generate(spec_from_design(design))


def _c(dt):
    return CController.from_code(_design(dt)[1])


def _f64(dt):
    return Float64Controller.from_code(_design(dt)[1])


def _bits_equal(a, b):
    return np.array_equal(np.asarray(a, np.float64).view(np.uint64), np.asarray(b, np.float64).view(np.uint64))


def _random_states(rng, n):
    scale = np.array([10, 10, 10, 1.2, 1.2, 6, 6, 6, 3, 3])
    return rng.uniform(-1, 1, size=(n, 10)) * scale


# ---------------------------------------------------------------- plant twin


def test_fast_derivative_matches_pygen_model_at_random_states():
    rng = np.random.default_rng(11)
    fp = nonlinear_plant(PARAMS)
    mod = load_plant_module()
    params = [PARAMS, PlantParams(m_c=1.1, m_L=0.9, L=0.7, g=9.81, d=0.3, xi=0.02), PlantParams(d=0.0, xi=0.0)]
    worst = 0.0
    for p in params:
        fp = nonlinear_plant(p)
        for s in _random_states(rng, 400):
            force = hover_force(p) + rng.normal(scale=20, size=3)
            fe = rng.normal(scale=2, size=3)
            want = state_derivative(s, force, p, fe)
            got = fp.derivative(s, force, fe, module=mod)
            worst = max(worst, float(np.max(np.abs(got - want)) / np.max(np.abs(want))))
    assert worst < 1e-12, worst


def test_fast_derivative_at_hover_is_zero_and_linear_model_matches_jacobian():
    design, _ = _design(0.01)
    nl = nonlinear_plant(PARAMS)
    assert np.max(np.abs(nl.derivative(np.zeros(10), hover_force(PARAMS)))) < 1e-14
    lin = linear_plant(design.plant, PARAMS)
    rng = np.random.default_rng(3)
    for s in _random_states(rng, 20):
        du = rng.normal(size=3)
        fe = rng.normal(size=3)
        x7 = s[3:]
        want7 = design.plant.A @ x7 + design.plant.B @ (du + fe)
        got = lin.derivative(s, hover_force(PARAMS) + du, fe)
        np.testing.assert_allclose(got[3:], want7, rtol=1e-13, atol=1e-13)
        np.testing.assert_array_equal(got[:3], s[5:8])
    # and for small deviations the nonlinear model agrees with the linear one to first order
    s = np.zeros(10)
    s[3:] = 1e-6 * rng.normal(size=7)
    du = 1e-6 * rng.normal(size=3)
    np.testing.assert_allclose(
        nl.derivative(s, hover_force(PARAMS) + du), lin.derivative(s, hover_force(PARAMS) + du),
        rtol=0, atol=1e-11,
    )


def _rk4_numpy(s, force, fe, h, nsub, p=PARAMS):
    s = np.array(s, dtype=float)
    for _ in range(nsub):
        k1 = state_derivative(s, force, p, fe)
        k2 = state_derivative(s + 0.5 * h * k1, force, p, fe)
        k3 = state_derivative(s + 0.5 * h * k2, force, p, fe)
        k4 = state_derivative(s + h * k3, force, p, fe)
        s = s + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


def test_fast_rk4_matches_numpy_rk4():
    rng = np.random.default_rng(5)
    fp = nonlinear_plant(PARAMS)
    for s in _random_states(rng, 30):
        force = hover_force(PARAMS) + rng.normal(scale=10, size=3)
        fe = rng.normal(size=3)
        want = _rk4_numpy(s, force, fe, 1e-3, 4)
        got = fp.rk4(s, force, 1e-3, 4, fe)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))


# ---------------------------------------------------------------- loop semantics


def _python_loop(controller, signals, nsub, n):
    """The sampled loop written out from the definitions, with pygen.core.model in numpy."""
    s = np.zeros(10)
    d = signals.delay_periods
    history = [np.zeros(3)] * d
    h = signals.dt / nsub
    xs, es, us = [], [], []
    for k in range(n):
        v = s[5:8].copy()
        history.append(v)
        measured = history.pop(0) + signals.noise[k]
        e = signals.reference[k] - measured
        u = np.asarray(controller.step(e), dtype=float)
        xs.append(s.copy()), es.append(e), us.append(u)
        s = _rk4_numpy(s, u, signals.f_env[k], h, nsub)
    return np.array(xs), np.array(es), np.array(us), s


def test_c_loop_matches_python_loop_with_delay_noise_and_wind():
    dt = 0.01
    sc = Scenario(
        name="probe", duration=2.0, pulses=(Pulse(axis=0, amplitude=1.0, start=0.05, width=0.5),
                                            Pulse(axis=2, amplitude=-0.5, start=0.3, width=1.0)),
        wind=Wind(sigma=(1.0, 0.5, 0.3), tau=0.5), noise_sigma=0.05, delay_periods=3, seed=9,
    )
    signals = scenario_signals(sc, dt)
    res = simulate(_f64(dt), nonlinear_plant(PARAMS), sc, substeps=3)
    xs, es, us, final = _python_loop(_f64(dt), signals, 3, signals.n)
    scale = np.max(np.abs(xs))
    np.testing.assert_allclose(res.state, xs, rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(res.e, es, rtol=0, atol=1e-10)
    np.testing.assert_allclose(res.force, us, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.final.plant, final, rtol=0, atol=1e-11 * scale)
    # the probe did probe: the loop moved and the delay mattered
    assert np.abs(res.velocity[:, 0]).max() > 0.5
    no_delay = simulate(_f64(dt), nonlinear_plant(PARAMS), dataclasses.replace(sc, delay_periods=0), substeps=3)
    assert np.abs(no_delay.velocity - res.velocity).max() > 1e-3


def test_fast_c_loop_python_callback_and_float32_reference_are_bit_identical():
    dt = 0.01
    sc = get_scenario("wind")
    plant = nonlinear_plant(PARAMS)
    fast = simulate(_c(dt), plant, sc)
    via_python = simulate(_c(dt), plant, sc, python_loop=True)
    ref = simulate(Float32Controller.from_code(_design(dt)[1]), plant, sc)
    for other in (via_python, ref):
        assert _bits_equal(fast.state, other.state)
        assert _bits_equal(fast.force, other.force)
        assert np.array_equal(fast.e.view(np.uint32), other.e.view(np.uint32))


def test_split_run_equals_one_run_bit_for_bit():
    dt = 0.01
    sc = dataclasses.replace(get_scenario("wind"), delay_periods=2, duration=40.0)
    plant = nonlinear_plant(PARAMS)
    whole = simulate(_c(dt), plant, sc)
    ctrl = _c(dt)
    first = simulate(ctrl, plant, sc, stop=2345)  # mid-pulse, controller and delay line busy
    assert first.final.k == 2345 and first.final.delay_line.shape == (2, 10)
    second = simulate(ctrl, plant, sc, initial=first.final)
    for field in ("state", "force", "f_env", "reference", "time"):
        joined = np.concatenate([getattr(first, field), getattr(second, field)])
        assert _bits_equal(joined, getattr(whole, field)), field
    assert np.array_equal(np.concatenate([first.e, second.e]).view(np.uint32), whole.e.view(np.uint32))
    assert _bits_equal(second.final.plant, whole.final.plant)
    # restarting the second half from a fresh controller is different (the state matters)
    fresh = simulate(_c(dt), plant, sc, initial=first.final)
    assert not _bits_equal(fresh.force, second.force)


def test_reset_returns_controller_to_its_initial_state():
    dt = 0.01
    sc = get_scenario("paper")
    plant = nonlinear_plant(PARAMS)
    for ctrl in (_c(dt), Float32Controller.from_code(_design(dt)[1]), _f64(dt)):
        a = simulate(ctrl, plant, sc)
        again = simulate(ctrl, plant, sc)  # no reset: starts from the end state of a
        assert not _bits_equal(a.force, again.force), ctrl.kind
        ctrl.reset()
        b = simulate(ctrl, plant, sc)
        assert _bits_equal(a.state, b.state) and _bits_equal(a.force, b.force), ctrl.kind


def test_seeds_reproduce_and_differ():
    base = get_scenario("wind")
    s1, s1b = scenario_signals(base, 0.01), scenario_signals(base, 0.01)
    s2 = scenario_signals(dataclasses.replace(base, seed=base.seed + 1), 0.01)
    assert np.array_equal(s1.f_env, s1b.f_env) and np.array_equal(s1.noise, s1b.noise)
    assert not np.array_equal(s1.f_env, s2.f_env) and not np.array_equal(s1.noise, s2.noise)
    plant = nonlinear_plant(PARAMS)
    r1 = simulate(_c(0.01), plant, base)
    r1b = simulate(_c(0.01), plant, base)
    r2 = simulate(_c(0.01), plant, dataclasses.replace(base, seed=base.seed + 1))
    assert _bits_equal(r1.state, r1b.state)
    assert np.abs(r1.velocity - r2.velocity).max() > 1e-3


def test_scenario_signals():
    sig = scenario_signals(get_scenario("paper"), 0.01)
    assert sig.n == 6000
    for axis, start in ((2, 15.0), (0, 20.0), (1, 25.0)):
        on = np.nonzero(sig.reference[:, axis])[0]
        assert on[0] == round(start / 0.01) and on[-1] == round((start + 15) / 0.01) - 1
        assert np.all(sig.reference[on, axis] == 5.0) and len(on) == 1500
    assert not sig.f_env.any() and not sig.noise.any()
    gust = scenario_signals(get_scenario("gust"), 0.01)
    assert gust.f_env[499, 0] == 0 and np.all(gust.f_env[500:, 0] == 1.0) and not gust.reference.any()
    # wind: stationary std and one-period correlation of a Gauss-Markov process
    w = Wind(sigma=(2.0, 1.0, 0.5), tau=0.05)
    long = scenario_signals(Scenario(name="w", duration=2000.0, wind=w, seed=4), 0.01)
    np.testing.assert_allclose(long.f_env.std(axis=0), w.sigma, rtol=0.05)
    x = long.f_env[:, 0]
    rho = np.corrcoef(x[:-1], x[1:])[0, 1]
    assert abs(rho - math.exp(-0.01 / 0.05)) < 0.02
    with pytest.raises(ScenarioError):
        get_scenario("hurricane")
    with pytest.raises(ScenarioError):
        scenario_signals(dataclasses.replace(get_scenario("paper"), delay_periods=-1), 0.01)


class _Probe:
    """A hover-holding controller with scripted statuses, or one that raises at step 7."""

    kind, dt, input_dtype = "probe", 0.01, np.float64

    def __init__(self, fail=False):
        self.k, self.fail, self.last_status = 0, fail, 0

    def reset(self):
        self.k = 0

    def step(self, e):
        if self.fail and self.k == 7:
            raise ZeroDivisionError("probe failed")
        self.last_status = self.k % 3
        self.k += 1
        return hover_force(PARAMS) + 0.1 * e


def test_statuses_are_recorded_and_python_errors_propagate():
    sc = Scenario(name="short", duration=0.2)
    res = simulate(_Probe(), nonlinear_plant(PARAMS), sc)
    np.testing.assert_array_equal(res.status, np.arange(20) % 3)
    assert compute_metrics(res, PARAMS).status_counts == {"OK": 7, "1": 7, "2": 6}
    with pytest.raises(ZeroDivisionError, match="probe failed"):
        simulate(_Probe(fail=True), nonlinear_plant(PARAMS), sc)


def test_dt_mismatch_is_an_error():
    with pytest.raises(SimulationError, match="dt"):
        simulate(_f64(0.01), nonlinear_plant(PARAMS), get_scenario("paper"), dt=0.001)


# ---------------------------------------------------------------- agreement with the design


@pytest.mark.parametrize("saturation", [True, False], ids=["limits", "no-saturation"])
@pytest.mark.parametrize("dt", [0.01, 0.001], ids=["dt0.01", "dt0.001"])
def test_c_matches_float64_design_on_nonlinear_plant(dt, saturation):
    """The default config (output limits on) and the bare linear design, same thresholds."""
    design, code = _design(dt, saturation)
    plant = nonlinear_plant(PARAMS)
    sc = get_scenario("paper")
    c = simulate(CController.from_code(code), plant, sc)
    ref = simulate(Float64Controller.from_code(code), plant, sc)
    dev = deviation(c, ref)
    saturated = int(np.count_nonzero(c.status))
    note = (f"dt {dt:g}, realisation {code.realisation.kind}, {saturated} non-OK periods: C vs float64 "
            f"max |dv| {dev.max_dv:.3e} m/s (limit 1e-4), max |dangle| {dev.max_dangle_deg:.3e} deg (limit 1e-3)")
    print(note)
    assert np.array_equal(c.status, ref.status), "C and float64 saturate in different periods"
    assert dev.max_dv < 1e-4, note
    assert dev.max_dangle_deg < 1e-3, note
    # and the comparison is not vacuous: the C run is not the float64 run
    assert dev.max_dv > 0
    assert np.abs(c.angles_deg).max() > 5
    if not saturation:
        assert saturated == 0


def test_linear_and_nonlinear_plants_agree_for_small_references():
    dt = 0.01
    sc = scaled(get_scenario("paper"), 0.01)  # 0.05 m/s pulses
    lin = simulate(_f64(dt), linear_plant(_design(dt)[0].plant, PARAMS), sc)
    nl = simulate(_f64(dt), nonlinear_plant(PARAMS), sc)
    v_scale = 0.05
    a_scale = np.abs(lin.angles_deg).max()
    assert a_scale > 0.1
    assert np.abs(lin.velocity - nl.velocity).max() < 0.02 * v_scale
    assert np.abs(lin.angles_deg - nl.angles_deg).max() < 0.02 * a_scale
    # at 5 m/s the two differ clearly more (relative to the response), so the check can tell
    big_lin = simulate(_f64(dt), linear_plant(_design(dt)[0].plant, PARAMS), get_scenario("paper"))
    big_nl = simulate(_f64(dt), nonlinear_plant(PARAMS), get_scenario("paper"))
    rel_big = np.abs(big_lin.angles_deg - big_nl.angles_deg).max() / np.abs(big_lin.angles_deg).max()
    rel_small = np.abs(lin.angles_deg - nl.angles_deg).max() / a_scale
    assert rel_big > 10 * rel_small


# ---------------------------------------------------------------- metrics


def _synthetic(time, velocity, angles, force, pulses):
    n = len(time)
    state = np.zeros((n, 10))
    state[:, 3:5] = angles
    state[:, 5:8] = velocity
    sc = Scenario(name="synthetic", duration=float(n * (time[1] - time[0])), pulses=pulses)
    ref = scenario_signals(sc, float(time[1] - time[0])).reference
    return SimResult(
        scenario=sc, controller="test", plant="test", dt=float(time[1] - time[0]), substeps=1,
        time=time, reference=ref, state=state, force=force, e=np.zeros((n, 3), np.float32),
        f_env=np.zeros((n, 3)), final=SimState(k=n, plant=state[-1], delay_line=np.zeros((0, 10))),
    )


def test_metrics_against_closed_forms():
    dt = 1e-3
    t = np.arange(40000) * dt
    tau, A, t0, width = 0.5, 4.0, 5.0, 20.0
    on = (t >= t0) & (t < t0 + width)
    v = np.zeros((len(t), 3))
    # x: first order, settles at tau ln(1/0.02) after the edge, no overshoot
    v[on, 0] = A * (1 - np.exp(-(t[on] - t0) / tau))
    # y: overshoot 0.3 m/s decaying, pulse of -A
    v[on, 1] = -A - 0.3 * np.sin(np.pi * (t[on] - t0) / 2) * np.exp(-(t[on] - t0))
    angles = np.zeros((len(t), 2))
    angles[:, 0] = np.radians(10.0) * np.sin(2 * np.pi * 0.25 * t)  # 40 s = 10 periods
    angles[:, 1] = -np.radians(3.0) * (t == 12.0)
    force = np.tile(hover_force(PARAMS), (len(t), 1))
    force[30000, 2] -= 7.0
    pulses = (Pulse(0, A, t0, width), Pulse(1, -A, t0, width))
    m = compute_metrics(_synthetic(t, v, angles, force, pulses), PARAMS)
    px, py = m.pulses
    assert abs(px.settling_time - tau * math.log(50)) < 2 * dt
    assert abs(px.overshoot) < 1e-9
    y_excess = 0.3 * np.sin(np.pi * (t[on] - t0) / 2) * np.exp(-(t[on] - t0))
    assert abs(py.overshoot - y_excess.max()) < 1e-12
    assert py.settling_time is not None and py.settling_time < 2.5
    phi, theta = m.angles
    assert abs(abs(phi.peak_deg) - 10.0) < 1e-6 and abs(phi.rms_deg - 10 / math.sqrt(2)) < 1e-3
    assert theta.peak_deg == pytest.approx(-3.0) and theta.peak_time == pytest.approx(12.0)
    assert m.axes[2].peak_force_dev == pytest.approx(7.0)
    assert m.peak_force == pytest.approx(26.46 + 7.0) and m.peak_force_time == pytest.approx(30.0)
    # a pulse that never settles reports None; JSON has no NaN
    v2 = v.copy()
    v2[on, 0] = 0.9 * A
    m2 = compute_metrics(_synthetic(t, v2, angles, force, pulses), PARAMS)
    assert m2.pulses[0].settling_time is None and m2.pulses[0].overshoot == pytest.approx(-0.1 * A)
    json.dumps(metrics_to_dict(m2), allow_nan=False)
    assert "settling" in format_metrics(m2)


# ---------------------------------------------------------------- CLI


def test_cli_json_has_the_metric_keys():
    proc = subprocess.run(
        [sys.executable, "-m", "pygen.cli", "sim", "--json", "--scenario", "paper"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    for key in ("scenario", "controller", "plant", "dt", "angles", "pulses", "axes", "peak_force",
                "status_counts", "deviation"):
        assert key in data, key
    assert [a["name"] for a in data["angles"]] == ["phi_L", "theta_L"]
    assert {"peak_deg", "peak_time", "rms_deg"} <= set(data["angles"][0])
    assert [p["axis"] for p in data["pulses"]] == ["z", "x", "y"]
    assert {"overshoot", "settling_time"} <= set(data["pulses"][0])
    assert data["deviation"]["against"] == "float64" and data["deviation"]["max_dv"] < 1e-4
    assert sum(data["status_counts"].values()) == 6000
    assert 5 < abs(data["angles"][0]["peak_deg"]) < 90


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--scenario", "storm"], "unknown scenario 'storm'"),
        (["--controller", "fortran"], "--controller"),
        (["--plant", "quadratic"], "--plant"),
        (["--dt", "fast"], "--dt"),
        (["--dt", "-1"], "--dt"),
        (["--plot", "out.pdf"], "--plot"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(capsys, argv, message):
    assert main(["sim", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err


def test_cli_table_and_plot(tmp_path, capsys):
    png = tmp_path / "paper.png"
    assert main(["sim", "--plant", "linear", "--controller", "float64", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "plant linear" in out and "phi_L" in out and "overshoot" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


# ---------------------------------------------------------------- speed


@pytest.mark.slow
def test_paper_scenario_60s_at_1ms_runs_in_one_substep_per_period():
    """The full 60 s at 1 ms on the nonlinear plant: 60,000 periods, one RK4 substep each, finite.
    How fast it runs is measured (as ratios) by benchmarks/bench_host.py, not asserted here."""
    ctrl = _c(0.001)
    plant = nonlinear_plant(PARAMS)
    res = simulate(ctrl, plant, get_scenario("paper"))
    assert len(res.time) == 60_000 and res.substeps == 1
    assert np.all(np.isfinite(res.state)) and np.all(np.isfinite(res.force))


# ---------------------------------------------------------------- one loop, shipped sources


def _force_frame(tick, in_seq, force, ref_seq=-1):
    values = dict(tick=tick, tick_now=tick, in_seq=in_seq, force=np.asarray(force, np.float32), ref_seq=ref_seq)
    required = [f.name for f in dataclasses.fields(ForceFrame) if f.default is dataclasses.MISSING]
    return ForceFrame(**{name: values.get(name, 0) for name in required}, ref_seq=ref_seq)


def test_fil_host_loop_measures_and_integrates_like_the_c_loop():
    """The FIL host (pg_sample + pg_period driven frame by frame) and pg_run see the same
    plant, delay line and noise: a float32 twin flown through both gives the same bits."""
    dt = 0.01
    code = _design(dt)[1]
    sc = dataclasses.replace(get_scenario("wind"), delay_periods=3, duration=6.0)
    signals = scenario_signals(sc, dt)
    whole = simulate(Float32Controller.from_code(code), nonlinear_plant(PARAMS), sc)
    loop = HostLoop(nonlinear_plant(PARAMS), signals, signals.n)
    twin = Float32Controller.from_code(code)
    loop.first_setpoint(0)
    tick = 1000
    while not loop.done:
        row = loop.row
        v, r = loop.sent[row], signals.reference[row].astype(np.float32)
        loop.on_force(_force_frame(tick, row, twin.step(r - v), row if row in loop.sent_ref else -1))
        tick += 1
    record = loop.record()
    n = len(record.row)
    assert n == signals.n and _bits_equal(record.state, whole.state)
    assert np.array_equal(record.e.view(np.uint32), whole.e[:n].view(np.uint32))
    assert np.array_equal(record.force, whole.force[:n].astype(np.float32))


def test_plant_c_sources_ship_as_package_data():
    """Every file the plant loader reads is matched by the wheel's package-data globs."""
    import fnmatch
    import tomllib
    from pathlib import Path

    import host_sim.plant_fast as pf

    root = Path(__file__).resolve().parents[1]
    globs = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["host_sim"]
    package = Path(pf.__file__).resolve().parent
    sources = sorted(p for p in pf.C_SOURCES.iterdir() if p.is_file())
    assert {p.name for p in sources} >= set(pf._PLANT_FILES + pf._ADAPTER_FILES)
    for p in sources:
        rel = p.relative_to(package).as_posix()
        assert any(fnmatch.fnmatch(rel, g) for g in globs), rel
