"""Design pipeline: gamma, reduction, discretisation, JSON, checked independently."""
import json
import os
import platform
import subprocess
import sys

import control as ct
import mpmath
import numpy as np
import pytest
import scipy.signal as sig
from scipy.optimize import minimize_scalar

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


def _gain(K, w):
    """K(jw) for every w (0 allowed), vectorised, straight from the matrices."""
    A, B, C, D = (np.asarray(getattr(K, k), dtype=float) for k in "ABCD")
    w = np.asarray(w, dtype=float)
    M = 1j * w[:, None, None] * np.eye(A.shape[0]) - A
    return C @ np.linalg.solve(M, np.broadcast_to(B, (len(w),) + B.shape)) + D


def reduction_error(K, Kr):
    """``||K - Kr||_inf`` measured two ways: ``(grid, hinf)``, the largest singular value over a
    dense grid with DC and infinity and the peak refined, and SLICOT AB13DD via python-control."""
    def gap(w):
        return np.linalg.svd(_gain(K, w) - _gain(Kr, w), compute_uv=False)[:, 0]

    # the controllers' poles run from 1e-4 to 5e5 rad/s; 200 points a decade, then the
    # peak refined between its grid neighbours (a peak between points reads low)
    w = np.concatenate([[0.0], np.logspace(-6, 8, 2801)])
    g = gap(w)
    k = int(np.argmax(g))
    grid = float(g[k])
    if k > 0:
        lo, hi = np.log10(w[max(k - 1, 1)]), np.log10(w[min(k + 1, len(w) - 1)])
        res = minimize_scalar(lambda x: -gap(np.array([10.0**x]))[0], bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-12})
        grid = max(grid, float(-res.fun))
    grid = max(grid, float(np.linalg.svd(np.asarray(K.D) - np.asarray(Kr.D), compute_uv=False)[0]))  # w = inf
    E = ct.ss(*(getattr(K, k) for k in "ABCD")) - ct.ss(*(getattr(Kr, k) for k in "ABCD"))
    return grid, float(ct.norm(E, p="inf", tol=1e-10))


def _block_states(K, axes):
    """States of the block-diagonal ``K`` that axes ``axes`` reach (closure over A's pattern)."""
    A = np.asarray(K.A) != 0
    s = set(np.flatnonzero(np.any(np.asarray(K.B)[:, axes] != 0, axis=1)))
    s |= set(np.flatnonzero(np.any(np.asarray(K.C)[axes, :] != 0, axis=0)))
    while True:
        idx = sorted(s)
        grown = s | set(np.flatnonzero(A[:, idx].any(axis=1))) | set(np.flatnonzero(A[idx, :].any(axis=0)))
        if grown == s:
            return idx
        s = grown


def exact_hankel_values(A, B, C, digits=50):
    """Hankel singular values of the float matrices (A, B, C) in ``digits``-digit arithmetic:
    both Lyapunov equations as Kronecker systems, then the eigenvalues of Wc Wo."""
    with mpmath.workdps(digits):  # local: sympy shares mpmath's global precision
        n = A.shape[0]
        Am = mpmath.matrix(A.tolist())

        def lyap(Q, transpose):  # M X + X M^T + Q = 0 with M = A or A^T
            M = Am.T if transpose else Am
            K = mpmath.zeros(n * n, n * n)
            for i in range(n):
                for j in range(n):
                    for k in range(n):
                        K[i * n + j, k * n + j] += M[i, k]
                        K[i * n + j, i * n + k] += M[j, k]
            x = mpmath.lu_solve(K, mpmath.matrix([-Q[i, j] for i in range(n) for j in range(n)]))
            return mpmath.matrix([[x[i * n + j] for j in range(n)] for i in range(n)])

        Bm, Cm = mpmath.matrix(B.tolist()), mpmath.matrix(C.tolist())
        Wc, Wo = lyap(Bm * Bm.T, False), lyap(Cm.T * Cm, True)
        ev = mpmath.eig(Wc * Wo, left=False, right=False)
        return np.sort([float(mpmath.sqrt(abs(mpmath.re(e)))) for e in ev])[::-1]


def reduction_facts(d):
    """What the bound test checks, as plain data (also printed by the per-kernel subprocess)."""
    red, K = d.reduction, d.synthesis.controller
    grid, hinf = reduction_error(K, red.controller)
    exact, exact_bound = [], 0.0
    for block, order in zip(d.blocks, red.block_orders):
        a = list(block.axes)
        s = _block_states(K, a)
        A, B, C = np.asarray(K.A)[np.ix_(s, s)], np.asarray(K.B)[np.ix_(s, a)], np.asarray(K.C)[np.ix_(a, s)]
        h = exact_hankel_values(A, B, C)
        exact.extend(h)
        exact_bound = max(exact_bound, 2 * float(h[order:].sum()))  # block-diagonal error: the largest block's
    return {"grid": grid, "hinf": hinf, "bound": red.error_bound, "exact_bound": exact_bound,
            "hsv": [float(v) for v in red.hankel_singular_values],
            "exact_hsv": [float(v) for v in np.sort(exact)[::-1]]}


def check_reduction_facts(f):
    hsv, exact = np.array(f["hsv"]), np.array(f["exact_hsv"])
    # the Hankel values are right for the realisation reduced: SLICOT's square-root values
    # agree with 50-digit arithmetic to ~2e-8 of the largest (the Gramian-product values had
    # the z block's second one 16-21 % low, 13.16 or 12.48 for 15.778, by OpenBLAS kernel)
    np.testing.assert_allclose(hsv, exact, rtol=0, atol=1e-6 * exact[0])
    assert f["bound"] == pytest.approx(f["exact_bound"], rel=1e-6)
    # the two measurements of ||K - Kr||_inf agree, so neither missed the peak
    assert f["grid"] == pytest.approx(f["hinf"], rel=1e-6)
    # the bound holds for the controller returned (a bound can be attained, so allow rounding;
    # here the error is 0.73 % below it, 31.441 against 31.672)
    assert max(f["grid"], f["hinf"]) <= f["bound"] * (1 + 1e-9), f


def test_reduction_reports_hankel_values(designs):
    red = designs["paper", "paper"].reduction
    hsv = red.hankel_singular_values
    assert len(hsv) == 16 and np.all(np.diff(hsv) <= 1e-12)
    # the split keeps tied values together, so it may discard more than the 7 largest would
    assert 0 < red.error_bound <= 2 * hsv.sum()
    # the bound holds: ||K - Kr||_inf <= error_bound
    check_reduction_facts(reduction_facts(designs["paper", "paper"]))


_KERNEL_SCRIPT = """
import ctypes, json, sys, warnings
warnings.simplefilter("ignore")
sys.path[:0] = sys.argv[1:3]
from pygen.core.config import config_from_dict
from pygen.design.pipeline import run_design
from test_design import reduction_facts
cores = []
for lib in sorted({l.split()[-1] for l in open("/proc/self/maps") if "openblas" in l}):
    for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename", "openblas_get_corename"):
        f = getattr(ctypes.CDLL(lib), name, None)
        if f is not None:
            f.restype = ctypes.c_char_p
            cores.append(f().decode())
            break
d = run_design(config_from_dict({"weights": {"preset": "paper"}, "synthesis": {"formulation": "paper"}}))
print(json.dumps({**reduction_facts(d), "cores": cores}))
"""


def _cpu_flags():
    try:
        with open("/proc/cpuinfo") as fh:
            return next((set(line.split(":", 1)[1].split()) for line in fh if line.startswith("flags")), set())
    except OSError:
        return set()


@pytest.mark.kernel_neutral  # it sets OPENBLAS_CORETYPE in its own interpreter
@pytest.mark.parametrize("kernel", ["Prescott", "Haswell", "Zen"])
def test_reduction_bound_holds_under_each_openblas_kernel(kernel):
    """The bug report: with OpenBLAS's Haswell/Zen (or Prescott) kernels the reported bound was
    26.44 (25.07) for an error of 31.44. The kernel is chosen when the library loads, so each
    runs in its own interpreter (one paper/paper design, about 2 s)."""
    if platform.machine() not in ("x86_64", "AMD64") or not sys.platform.startswith("linux"):
        pytest.skip("OpenBLAS x86 kernels on Linux only")
    if kernel != "Prescott" and not {"avx2", "fma"} <= _cpu_flags():
        pytest.skip(f"this CPU cannot run OpenBLAS's {kernel} kernel")
    tests = os.path.dirname(os.path.abspath(__file__))
    env = {**os.environ, "OPENBLAS_CORETYPE": kernel, "OPENBLAS_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, "-c", _KERNEL_SCRIPT, os.path.dirname(tests), tests],
                       capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    facts = json.loads(r.stdout.strip().splitlines()[-1])
    try:
        check_reduction_facts(facts)
    except AssertionError as exc:
        raise AssertionError(f"OPENBLAS_CORETYPE={kernel} (OpenBLAS core names {facts['cores']}): {exc}") from None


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
