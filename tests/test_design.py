"""Design pipeline: gamma, reduction, discretisation, JSON, checked independently."""
import json
import subprocess
import sys

import control as ct
import numpy as np
import pytest
import scipy.signal as sig

from pygen.core.config import config_from_dict
from pygen.design.pipeline import run_design
from pygen.design.summary import design_to_json, format_summary
from pygen.core.errors import DesignError

CASES = [(p, f) for p in ("paper", "authors-code") for f in ("paper", "disturbance")]


@pytest.fixture(scope="module")
def designs():
    out = {}
    for preset, form in CASES:
        cfg = config_from_dict({"weights": {"preset": preset}, "synthesis": {"formulation": form}})
        out[preset, form] = run_design(cfg)
    return out


def _loop_matrix(G, K):
    """Closed loop u = K (r - y) assembled from scratch, with scipy block tools."""
    A, B, C = (np.array(G[k]) for k in "ABC")
    Ak, Bk, Ck, Dk = (np.array(K[k]) for k in "ABCD")
    return np.block([[A - B @ Dk @ C, B @ Ck], [-Bk @ C, Ak]])


@pytest.mark.parametrize("case", CASES)
def test_json_loops_are_stable_with_the_true_plant(designs, case):
    data = json.loads(json.dumps(design_to_json(designs[case])))
    G = data["plant"]
    assert np.array(G["A"]).shape == (7, 7)
    for key in ("controller_full", "controller_reduced"):
        poles = np.linalg.eigvals(_loop_matrix(G, data[key]))
        assert poles.real.max() < 0, key
    assert np.array(data["controller_reduced"]["A"]).shape == (7, 7)
    # discrete: zoh-sampled plant via scipy, controller from the JSON
    Kd = data["controller"]
    Ad, Bd, Cd, _, _ = sig.cont2discrete((np.array(G["A"]), np.array(G["B"]), np.array(G["C"]), np.zeros((3, 3))), Kd["dt"], "zoh")
    zpoles = np.linalg.eigvals(_loop_matrix({"A": Ad, "B": Bd, "C": Cd}, Kd))
    assert np.abs(zpoles).max() < 1.0


@pytest.mark.parametrize("case", CASES)
def test_gamma_is_achieved_and_tight(designs, case):
    d = designs[case]
    syn = d.synthesis
    assert (syn.gamma - syn.gamma_lower) / syn.gamma <= d.config.synthesis.gamma_rtol
    # independent check of the achieved norm with python-control's LFT
    P = d.generalised
    Pc = ct.ss(P.sys.A, P.sys.B, P.sys.C, P.sys.D)
    K = ct.ss(*(getattr(syn.controller, k) for k in "ABCD"))
    cl = Pc.lft(K, nu=P.n_u, ny=P.n_y)
    w = np.logspace(-5, 5, 600)
    peak = max(np.linalg.svd(cl(1j * wk), compute_uv=False)[0] for wk in w)
    # python-control evaluates this badly scaled loop (poles from 1e-4 to 1e4 rad/s)
    # to about 1e-6 relative, so allow 1e-5; the exact norm is checked below
    assert peak <= syn.gamma * (1 + 1e-5)
    assert peak >= 0.9 * syn.gamma_lower  # the bound is close to what the loop achieves
    # Hamiltonian-based norm (SLICOT AB13DD via python-control) of the same loop
    assert float(ct.norm(cl, p="inf", tol=1e-10)) <= syn.gamma * (1 + 1e-6)


def test_gamma_values_are_in_the_expected_range(designs):
    g = {k: v.synthesis.gamma for k, v in designs.items()}
    # adding a disturbance channel can only raise the optimum
    for preset in ("paper", "authors-code"):
        assert g[preset, "disturbance"] >= g[preset, "paper"] * (1 - 1e-3)
    # bounded below by the high-frequency weight on S: |W_S(inf)| = 1 / M_s
    assert g["paper", "paper"] > 1 / 460


def test_paper_formulation_cancels_the_integrators_disturbance_does_not(designs):
    slow_paper = designs["paper", "paper"].reduction.closed_loop_poles.real.max()
    slow_dist = designs["paper", "disturbance"].reduction.closed_loop_poles.real.max()
    shift = designs["paper", "paper"].config.synthesis.shift
    assert slow_paper == pytest.approx(-shift, rel=0.05)
    assert slow_dist < -0.1


def test_reduction_reports_hankel_values(designs):
    red = designs["paper", "paper"].reduction
    hsv = red.hankel_singular_values
    assert len(hsv) == 16 and np.all(np.diff(hsv) <= 1e-12)
    # the split keeps tied values together, so it may discard more than the 7 largest would
    assert 0 < red.error_bound <= 2 * hsv.sum()
    # the bound holds: ||K - Kr||_inf <= error_bound
    d = designs["paper", "paper"]
    K = ct.ss(*(getattr(d.synthesis.controller, k) for k in "ABCD"))
    Kr = ct.ss(*(getattr(red.controller, k) for k in "ABCD"))
    w = np.logspace(-5, 4, 400)
    err = max(np.linalg.svd((K - Kr)(1j * wk), compute_uv=False)[0] for wk in w)
    assert err <= red.error_bound * (1 + 1e-6)


def test_discrete_controller_matches_continuous_at_low_frequency(designs):
    d = designs["paper", "paper"]
    Kr = d.reduction.controller
    Kd = d.discrete.sys
    dt = d.discrete.dt
    for w in (0.01, 0.1, 1.0):
        hc = Kr.C @ np.linalg.solve(1j * w * np.eye(7) - Kr.A, Kr.B) + Kr.D
        z = np.exp(1j * w * dt)
        hd = Kd.C @ np.linalg.solve(z * np.eye(7) - Kd.A, Kd.B) + Kd.D
        assert np.linalg.norm(hc - hd) / np.linalg.norm(hc) < 1e-3


def test_a_block_the_configured_method_destabilises_gets_the_other_one():
    # authors-code weights, truncation: the x and y blocks at order 2 destabilise the true plant
    cfg = config_from_dict({"weights": {"preset": "authors-code"}, "reduction": {"method": "truncate"}})
    d = run_design(cfg)
    assert "truncate" in d.reduction.block_methods and "matchdc" in d.reduction.block_methods
    assert any("truncate: loop unstable" in r for r in d.reduction.rejected)
    assert d.reduction.closed_loop_poles.real.max() < 0


def test_no_acceptable_reduction_is_an_error_naming_the_order():
    # one state per axis: matchdc destabilises every block, truncation loses the integral action
    cfg = config_from_dict({"weights": {"preset": "authors-code"}, "reduction": {"order": 3}})
    with pytest.raises(DesignError, match="reduction.order: no split of 3 states.*(unstable|slowest)"):
        run_design(cfg)


def test_too_slow_sample_time_is_an_error():
    with pytest.raises(DesignError, match="discretisation.dt.*too slow"):
        run_design(config_from_dict({"discretisation": {"dt": 0.5}}))


def test_slow_sample_time_warns_by_how_much():
    d = run_design(config_from_dict({"discretisation": {"dt": 0.05}}))
    assert any("x the loop crossover" in w for w in d.discrete.warnings)


def test_no_regularisation_fails_cleanly():
    with pytest.raises(DesignError, match="no stabilising H-infinity controller"):
        run_design(config_from_dict({"synthesis": {"formulation": "paper", "regularisation": "none", "gamma_max": 1e3}}))


@pytest.mark.parametrize("case", CASES)
def test_summary_has_gamma_and_poles(designs, case):
    text = format_summary(designs[case])
    assert f"weights '{case[0]}', formulation '{case[1]}'" in text
    assert "gamma" in text and "closed-loop poles" in text


def test_cli_design_reads_the_config_from_a_pipe():
    """``--config /dev/stdin``: the bounded read works on a pipe (no size to stat). Timing of the
    command is in benchmarks/bench_design.py, not here."""
    toml = '[weights]\npreset = "authors-code"\n[synthesis]\nformulation = "disturbance"\n'
    r = subprocess.run(
        [sys.executable, "-m", "pygen.cli", "design", "--config", "/dev/stdin"],
        input=toml, capture_output=True, text=True,
    )
    assert r.returncode == 0, r.stderr
    assert "weights 'authors-code', formulation 'disturbance'" in r.stdout and "closed-loop poles" in r.stdout


def test_cli_json_has_the_documented_keys():
    r = subprocess.run([sys.executable, "-m", "pygen.cli", "design", "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    for key in ("gamma", "plant", "controller_full", "controller_reduced", "controller", "trim_force", "config"):
        assert key in data
    assert set(data["controller"]) >= {"A", "B", "C", "D", "dt", "method"}
    assert data["trim_force"] == pytest.approx([0.0, 0.0, -26.46])
    assert data["config"]["plant"]["m_L"] == 0.2


@pytest.mark.parametrize("form", ["paper", "disturbance"])
def test_decoupled_synthesis_equals_the_coupled_one(form):
    """Per-axis synthesis at the common gamma is the 3x3 central controller."""
    dec = run_design(config_from_dict({"synthesis": {"formulation": form}}))
    cpl = run_design(config_from_dict({"synthesis": {"formulation": form, "structure": "coupled"}}))
    assert [b.axes for b in dec.blocks] == [(0,), (1,), (2,)]
    assert dec.synthesis.gamma == pytest.approx(cpl.synthesis.gamma, rel=2e-3)
    K1 = ct.ss(*(getattr(dec.synthesis.controller, k) for k in "ABCD"))
    K2 = ct.ss(*(getattr(cpl.synthesis.controller, k) for k in "ABCD"))
    for w in (1e-3, 0.1, 1.0, 10.0, 100.0):
        h1, h2 = K1(1j * w), K2(1j * w)
        # the decoupled controller has exact zeros off the diagonal
        assert np.all(h1[~np.eye(3, dtype=bool)] == 0)
        if form == "paper":
            # same gamma to 1e-4 here, so the same central controller; with the
            # disturbance channel the coupled bisection stops 0.08 % higher and
            # near the optimum the central controller moves fast with gamma
            assert np.linalg.norm(h1 - h2) <= 5e-3 * np.linalg.norm(h2), w



def test_reduction_orders_follow_the_hankel_values(designs):
    """Order 7 keeps the seven largest Hankel values overall (one horizontal axis gets
    the tied third state, as a 3x3 balanced truncation would); order 8 keeps the
    symmetric x/y pair whole, and no reduced controller has a pole above 1e4 rad/s."""
    from pygen.core.ss import ss_freqresp

    d = designs["paper", "paper"]
    assert d.reduction.controller.nstates == 7
    assert np.abs(np.linalg.eigvals(d.reduction.controller.A)).max() < 1e4
    d8 = run_design(config_from_dict({"reduction": {"order": 8}}))
    H = ss_freqresp(d8.reduction.controller, np.logspace(-3, 2, 30))
    np.testing.assert_allclose(np.abs(H[:, 0, 0]), np.abs(H[:, 1, 1]), rtol=1e-6)
    assert np.abs(np.linalg.eigvals(d8.reduction.controller.A)).max() < 1e4


def test_margin_option_changes_only_the_bandwidth_search(designs):
    """synthesis.margin_phase_deg is a requirement the summary checks, not a design input: the
    controller is bit-identical, and asking more margin needs at least as fast an attitude loop."""
    base = designs["paper", "disturbance"]
    d = run_design(config_from_dict({"weights": {"preset": "paper"}, "synthesis": {"margin_phase_deg": 45.0}}))
    for k in "ABCD":
        assert np.array_equal(getattr(d.discrete.sys, k), getattr(base.discrete.sys, k))
    assert d.synthesis_plant is d.plant and not d.config.synthesis.inner_loop
    assert d.bandwidth.required_phase_deg == 45.0
    assert d.bandwidth.bandwidth > base.bandwidth.bandwidth
    assert [m.axes for m in d.margins] == [m.axes for m in base.margins]
