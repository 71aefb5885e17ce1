"""Monte Carlo campaigns on dask.distributed: the same summary for 1 and 2 workers, failed samples
reported, the cluster on 127.0.0.1 only, the inner-loop ranges recorded (and flown by a quadrotor
campaign), --scheduler refused in one line.

The only network traffic is to 127.0.0.1 (the LocalCluster and the refused scheduler address).
Campaigns are a handful of samples: the CI machine has two cores.
"""
import dataclasses
import functools
import io
import math

import numpy as np
import pytest

import pygen.analysis.robustness as rb
from pygen.analysis.cluster import local_or_remote_client
from pygen.analysis.robustness import VEHICLE_RANGES, McSample, draw_samples, run_monte_carlo
from pygen.cli.main import main
from pygen.cli.report import ProgressBar
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import load_config
from pygen.core.errors import ConfigError
from pygen.design.pipeline import run_design
from pygen.analysis.report.vehicle import inner_loop_config, quadrotor
from pygen.core.linearise import hover_linearisation, reduce_to_velocity_model
from pygen.design.inner_loop import with_inner_loop
from pygen.design.margins import sampled_radius


@functools.lru_cache(maxsize=None)
def _case():
    d = run_design(load_config())
    return {"k": (generate(spec_from_design(d)), d.discrete)}, d.config.plant


def _fingerprint(result):
    """Every outcome and the summary as text: equal text is equal bits (repr round-trips floats)."""
    return repr(result.summary()), [repr(o) for o in result.outcomes]


def test_summary_identical_for_one_and_two_workers():
    cases, plant = _case()
    one = run_monte_carlo(cases, plant, 4, 11, jobs=1)["k"]
    two = run_monte_carlo(cases, plant, 4, 11, jobs=2)["k"]
    assert (one.jobs, two.jobs) == (1, 2)
    assert _fingerprint(one) == _fingerprint(two)
    assert [o.sample.index for o in one.outcomes] == [0, 1, 2, 3]
    assert len({o.sample.seed for o in one.outcomes}) == 4  # a seed per sample
    assert one.summary()["failed"] == [] and math.isfinite(one.summary()["peak_swing_deg_pct"][1])
    print(f"Monte Carlo 4 samples: summary identical for 1 and 2 workers; {one.seconds:.1f} s vs {two.seconds:.1f} s")


def test_a_failing_sample_is_reported_not_hidden():
    cases, plant = _case()
    good = draw_samples(3, 2, plant)
    bad = dataclasses.replace(good[1], L=float("nan"))  # the hover linearisation cannot be formed
    r = run_monte_carlo(cases, plant, 3, 2, jobs=2, samples=[good[0], bad, good[2]])["k"]
    assert [o.failed for o in r.outcomes] == [False, True, False]
    failed = r.outcomes[1]
    assert not failed.stable and not failed.tracking and failed.reason.startswith("sample failed: ")
    assert r.n == 3 and r.fraction_stable <= 2 / 3 and r.summary()["failed"] == [1]
    assert r.outcomes[0].stable and r.outcomes[2].stable


def test_samples_record_the_inner_loop_without_changing_the_plant_draws():
    plant = load_config().plant
    samples = draw_samples(50, 7, plant)
    rng = np.random.default_rng(7)  # the draws as they were before the inner loop was added
    m_L, L, d = rng.uniform(0.1, 0.4, 50), rng.uniform(1.5, 2.5, 50), plant.d * rng.uniform(0.5, 1.5, 50)
    seeds = rng.integers(0, 2**31 - 1, 50)
    assert [s.m_L for s in samples] == list(m_L) and [s.L for s in samples] == list(L)
    assert [s.d for s in samples] == list(d) and [s.seed for s in samples] == list(seeds)
    for key, (lo, hi) in VEHICLE_RANGES.items():
        values = np.array([getattr(s, key) for s in samples])
        assert np.all((values >= lo) & (values <= hi)) and len(set(values)) == 50, key


def test_local_cluster_binds_to_localhost_only():
    with local_or_remote_client(2, None) as (client, workers):
        assert workers == 2
        info = client.scheduler_info()
        addresses = [client.scheduler.address, *info["workers"]]
        assert len(info["workers"]) == 2
        assert all(a.startswith("tcp://127.0.0.1:") for a in addresses), addresses


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:1", "127.0.0.1:1", "nosuchproto://127.0.0.1:1"])
def test_unreachable_scheduler_is_one_line_exit_2(cli, tmp_path, address):
    r = cli("report", "--out", str(tmp_path / "rep"), "--mc", "1", "--scheduler", address)
    r.assert_one_line_error("report", "--scheduler: cannot connect to a dask scheduler at")
    assert not (tmp_path / "rep").exists()  # refused before any output


def test_connect_scheduler_raises_config_error():
    with pytest.raises(ConfigError, match="--scheduler"):
        rb.connect_scheduler("tcp://127.0.0.1:1", timeout=1.0)


def test_progress_bar_only_on_a_terminal(monkeypatch, tmp_path):
    """The CLI draws the bar only when stderr is a TTY; the bar itself redraws one line."""
    seen = {}

    def fake_build_report(cfg, tmp, **kwargs):
        seen["progress"] = kwargs["progress"]
        raise ConfigError("stop here")

    monkeypatch.setattr("pygen.cli.report.build_report", fake_build_report)
    for tty in (False, True):
        monkeypatch.setattr("sys.stderr.isatty", lambda: tty, raising=False)
        assert main(["report", "--out", str(tmp_path / f"rep-{tty}"), "--mc", "1"]) == 2
        assert (seen["progress"] is not None) == tty
    buf = io.StringIO()
    bar = ProgressBar("mc", stream=buf, width=4)
    for done in range(9):
        bar(done, 8)
    assert buf.getvalue().endswith("[####] 8/8\n") and buf.getvalue().count("\n") == 1


def test_sample_defaults_are_not_numbers_the_run_uses():
    """A McSample built without the inner loop (older callers) carries NaN, not an invented value."""
    s = McSample(0, 0.2, 2.0, 2.0, 1)
    assert all(math.isnan(getattr(s, k)) for k in VEHICLE_RANGES)


# ----------------------------------------------------------------------------- quadrotor campaigns


@functools.lru_cache(maxsize=None)
def _inner_case():
    d = run_design(inner_loop_config(load_config()))
    return {"q": (generate(spec_from_design(d)), d.discrete)}, d.config.plant, quadrotor(d.config), d


def _in_process(cases, plant, vehicle, substeps=None):
    (name, (code, disc)), = cases.items()
    rb._init_worker({name: (dict(code.files), code.manifest, disc.sys, float(disc.dt))}, plant,
                    rb.get_scenario("wind"), vehicle, substeps)
    return name


def test_the_sampled_inner_loop_reaches_the_plant():
    """Same sample and seed, only the attitude bandwidth differs: a slow attitude loop swings and
    errs more (and its linearised loop is unstable); the ideal campaign ignores the inner loop."""
    cases, plant, vehicle, _ = _inner_case()
    base = draw_samples(1, 3, plant)[0]
    slow = dataclasses.replace(base, attitude_bandwidth=0.8, motor_tau=0.02, delay=0.02)
    fast = dataclasses.replace(base, attitude_bandwidth=30.0, motor_tau=0.02, delay=0.02)
    name = _in_process(cases, plant, vehicle, rb.QUADROTOR_SUBSTEPS)
    o_slow, o_fast = rb.run_sample(name, slow), rb.run_sample(name, fast)
    assert o_fast.stable and not o_slow.stable, (o_fast.reason, o_slow.reason)
    assert o_slow.max_abs_z > 1.0 > o_fast.max_abs_z
    assert o_slow.rms_error > 2 * o_fast.rms_error or not np.isfinite(o_slow.rms_error)
    # the delay and the motor lag reach it too
    late = rb.run_sample(name, dataclasses.replace(fast, delay=0.04))
    laggy = rb.run_sample(name, dataclasses.replace(fast, motor_tau=0.04))
    assert late.peak_swing_deg != o_fast.peak_swing_deg and laggy.peak_swing_deg != o_fast.peak_swing_deg
    assert late.max_abs_z != o_fast.max_abs_z and laggy.max_abs_z != o_fast.max_abs_z
    # an ideal campaign flies the same outcome whatever the sample's inner loop
    name = _in_process(cases, plant, None)
    a, b = rb.run_sample(name, slow), rb.run_sample(name, fast)
    assert dataclasses.replace(a, sample=fast) == b


def test_quadrotor_linear_check_is_the_sampled_loop_with_the_flown_delay():
    cases, plant, vehicle, d = _inner_case()
    s = dataclasses.replace(draw_samples(1, 4, plant)[0], delay=0.0126)
    assert rb.flown_delay(0.0126, 0.01, 2) == pytest.approx(0.015, abs=1e-15)
    assert rb.flown_delay(0.0124, 0.01, 2) == pytest.approx(0.010, abs=1e-15)
    name = _in_process(cases, plant, vehicle, 2)
    out = rb.run_sample(name, s)
    params = dataclasses.replace(plant, m_L=s.m_L, L=s.L, d=s.d)
    lin = reduce_to_velocity_model(*hover_linearisation(params), params)
    expected = sampled_radius(with_inner_loop(lin, rb.sample_vehicle(vehicle, s)), d.discrete.sys, 0.01, 0.015)
    assert out.max_abs_z == expected
    assert rb.sample_vehicle(vehicle, s).attitude_damping == vehicle.attitude_damping  # the rest is [vehicle]'s


def test_quadrotor_campaign_identical_for_one_and_two_workers():
    cases, plant, vehicle, _ = _inner_case()
    one = run_monte_carlo(cases, plant, 4, 13, jobs=1, vehicle=vehicle)["q"]
    two = run_monte_carlo(cases, plant, 4, 13, jobs=2, vehicle=vehicle)["q"]
    assert (one.vehicle, two.vehicle, one.jobs, two.jobs) == ("quadrotor", "quadrotor", 1, 2)
    assert _fingerprint(one) == _fingerprint(two)
    assert one.summary()["failed"] == [] and one.fraction_stable == 1.0
    # the same samples flown on the ideal vehicle give other outcomes (in-process, no cluster)
    name = _in_process(cases, plant, None)
    ideal = [rb.run_sample(name, o.sample) for o in one.outcomes]
    assert all(i.peak_swing_deg != q.peak_swing_deg for i, q in zip(ideal, one.outcomes))


def test_bad_substeps_is_a_config_error():
    cases, plant, vehicle, _ = _inner_case()
    with pytest.raises(ConfigError, match="substeps"):
        run_monte_carlo(cases, plant, 1, 0, jobs=1, vehicle=vehicle, substeps=0)
