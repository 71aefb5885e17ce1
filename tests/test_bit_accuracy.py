"""The host-built C step and the numpy float32 reference agree bit for bit.

Random inputs cover the float32 range the firmware can meet (zero of both
signs, subnormal, tiny, ordinary, large up to 1e30, mixed signs) in episodes
separated by ``NAME_reset``; the paper scenario's recorded controller inputs are
replayed through both. Outputs and states are compared as ``uint32`` bit
patterns, so a single differing bit fails and the failure names the step.
"""
import functools

import numpy as np
import pytest

from host_sim.cffi_build import build_host_module
from host_sim.plant_fast import nonlinear_plant
from host_sim.reference import Float32Reference
from host_sim.scenarios import get_scenario
from host_sim.controllers import CController
from host_sim.simulate import simulate
from pygen.codegen.render import generate
from pygen.codegen.spec import spec_from_design
from pygen.core.config import config_from_dict
from pygen.design.pipeline import run_design

DTS = (0.01, 0.001)
F32_TINY = np.finfo(np.float32).tiny  # smallest normal, 1.1754944e-38


@functools.lru_cache(maxsize=None)
def _code(dt):
    design = run_design(config_from_dict({"discretisation": {"dt": dt}}))
    gen = generate(spec_from_design(design))  # the default realisation
    assert gen.realisation.kind == "modal"
    return design, gen


def _host(gen):
    dims = gen.manifest.dims
    return build_host_module(gen.files, "hinf", dims.nx, dims.ne, dims.nu)


def _hex(a) -> str:
    return " ".join(f"{int(b):08x}" for b in np.atleast_1d(np.asarray(a, np.float32)).view(np.uint32))


def _random_inputs(rng: np.random.Generator, n: int) -> np.ndarray:
    """n x 3 float32 inputs; each element from one magnitude class, random sign."""
    classes = rng.integers(0, 5, size=(n, 3))
    mag = np.empty((n, 3))
    mag[classes == 0] = 0.0
    # subnormal: uniform over the subnormal bit patterns, plus the 1e-40 the brief names
    sub = rng.integers(1, 0x00800000, size=(n, 3)).astype(np.uint32).view(np.float32).astype(np.float64)
    sub[rng.random((n, 3)) < 0.2] = 1e-40
    mag[classes == 1] = sub[classes == 1]
    mag[classes == 2] = 10.0 ** rng.uniform(-30, -8, size=(n, 3))[classes == 2]  # tiny
    mag[classes == 3] = 10.0 ** rng.uniform(-3, 1.5, size=(n, 3))[classes == 3]  # ordinary
    mag[classes == 4] = 10.0 ** rng.uniform(3, 30, size=(n, 3))[classes == 4]  # large
    sign = np.where(rng.random((n, 3)) < 0.5, -1.0, 1.0)
    return (sign * mag).astype(np.float32)


def _episodes(rng: np.random.Generator, n_total: int):
    """Episode inputs: mixed classes, or one class throughout (so a reset state
    meets only zero, only subnormal or only large inputs)."""
    done = episode = 0
    while done < n_total:
        n = int(min(n_total - done, rng.integers(1, 1000)))
        e = _random_inputs(rng, n)
        kind = episode if episode < 5 else rng.integers(0, 5)  # every kind at least once
        episode += 1
        if kind == 4:  # zeros of both signs: from reset, u is exactly the trim
            e = np.where(rng.random((n, 3)) < 0.5, -0.0, 0.0).astype(np.float32)
        elif kind == 1:  # subnormal only
            e = (rng.integers(1, 0x00800000, size=(n, 3)).astype(np.uint32).view(np.float32)
                 * np.where(rng.random((n, 3)) < 0.5, -1, 1).astype(np.float32))
        elif kind == 2:  # large only
            e = (10.0 ** rng.uniform(3, 30, size=(n, 3)) * np.where(rng.random((n, 3)) < 0.5, -1, 1)).astype(np.float32)
        yield e
        done += n


def _compare(label, step0, e, u_c, u_ref, x_c=None, x_ref=None, st_c=None, st_ref=None):
    diff = np.any(u_c.view(np.uint32) != u_ref.view(np.uint32), axis=1)
    if st_c is not None:
        diff |= st_c != st_ref
    diff = np.nonzero(diff)[0]
    if len(diff):
        k = int(diff[0])
        status = "" if st_c is None else f" (status C {st_c[k]}, numpy {st_ref[k]})"
        pytest.fail(
            f"{label}: {len(diff)} steps differ; first at step {step0 + k}{status}\n"
            f"  e     = {e[k].tolist()!r} [{_hex(e[k])}]\n"
            f"  C     = {u_c[k].tolist()!r} [{_hex(u_c[k])}]\n"
            f"  numpy = {u_ref[k].tolist()!r} [{_hex(u_ref[k])}]"
        )
    if x_c is not None and not np.array_equal(x_c.view(np.uint32), x_ref.view(np.uint32)):
        pytest.fail(f"{label}: state differs after step {step0 + len(e) - 1}: C [{_hex(x_c)}] numpy [{_hex(x_ref)}]")


def _run_c(host, state, e):
    n = len(e)
    e = np.ascontiguousarray(e, dtype=np.float32)
    u = np.empty((n, host.nu), dtype=np.float32)
    status = np.empty(n, dtype=np.intc)
    ffi = host.ffi
    host.lib.hinf_run_batch(state, ffi.from_buffer("float[]", e), ffi.from_buffer("float[]", u),
                            ffi.from_buffer("int[]", status), n)
    return u, status


def _run_ref(ref, e):
    """Outputs and statuses (0 where the reference has no ``step_status``)."""
    step_status = getattr(ref, "step_status", None)
    if step_status is None:
        return np.array([ref.step(row) for row in e], dtype=np.float32), np.zeros(len(e), np.intc)
    pairs = [step_status(row) for row in e]
    return (np.array([p[0] for p in pairs], dtype=np.float32),
            np.array([int(p[1]) for p in pairs], dtype=np.intc))


def _check_random(gen, n_total, seed):
    host = _host(gen)
    ref = Float32Reference(gen.realisation, gen.program)
    state = host.new_state()
    rng = np.random.default_rng(seed)
    step0 = 0
    inputs, outputs, statuses = [], [], []
    for e in _episodes(rng, n_total):
        host.lib.hinf_reset(state)
        ref.reset()
        u_c, st_c = _run_c(host, state, e)
        u_ref, st_ref = _run_ref(ref, e)
        x_c = np.array(list(state.x), dtype=np.float32)
        _compare("random inputs", step0, e, u_c, u_ref, x_c, ref.x, st_c, st_ref)
        inputs.append(e), outputs.append(u_c), statuses.append(st_c)
        step0 += len(e)
    e, u, st = np.concatenate(inputs), np.concatenate(outputs), np.concatenate(statuses)
    assert step0 == n_total
    # the checks covered what they claim: zero, subnormal and 1e25+ inputs; zero and
    # subnormal outputs (from a reset state, u = D e + trim with zero trim on x, y)
    assert np.any(e == 0) and np.any(np.signbit(e) & (e == 0))
    assert np.any((e != 0) & (np.abs(e) < F32_TINY)) and np.any(np.abs(e) > 1e25)
    assert np.any(u == 0), "no zero output"
    assert np.any((u != 0) & (np.abs(u) < F32_TINY)), "no subnormal output was produced"
    assert np.isfinite(u).all()
    if not st.any():  # no input guard or saturation in this design: large inputs reach u
        assert np.any(np.abs(u) > 1e25)


@pytest.mark.parametrize("dt", DTS, ids=lambda dt: f"dt{dt:g}")
def test_random_inputs_smoke(dt):
    """A short run of the same check, so a regression shows up first in a quick run."""
    _check_random(_code(dt)[1], 5_000, seed=7)


@pytest.mark.slow
@pytest.mark.parametrize("dt", DTS, ids=lambda dt: f"dt{dt:g}")
def test_random_inputs_100k_steps(dt):
    _check_random(_code(dt)[1], 100_000, seed=2024)


def test_subnormal_arithmetic_is_not_flushed():
    # If something in the process set FTZ/DAZ, both sides would flush alike and the
    # subnormal cases above would test nothing the firmware does.
    assert np.float32(1e-20) * np.float32(1e-20) != 0
    assert np.float32(1e-40) / np.float32(2) != 0


def _check_paper_replay(design, gen):
    ctrl = CController.from_code(gen)
    result = simulate(ctrl, nonlinear_plant(design.config.plant), get_scenario("paper"))
    assert result.e.dtype == np.float32 and len(result.e) == round(60 / design.discrete.dt)
    u_loop = result.force.astype(np.float32)
    assert np.array_equal(u_loop.astype(np.float64), result.force)  # recorded exactly
    u_ref, st_ref = _run_ref(Float32Reference(gen.realisation, gen.program), result.e)
    _compare("paper replay, numpy", 0, result.e, u_loop, u_ref, st_c=result.status, st_ref=st_ref)
    host = _host(gen)
    u_batch, st_batch = _run_c(host, host.new_state(), result.e)
    _compare("paper replay, batch C", 0, result.e, u_loop, u_batch, st_c=result.status, st_ref=st_batch)
    # the replay exercised the loop: the velocity pulses drove large forces
    assert np.abs(u_loop[:, 2] + 26.46).max() > 10


@pytest.mark.parametrize(
    "dt", [pytest.param(0.01, id="dt0.01"), pytest.param(0.001, id="dt0.001", marks=pytest.mark.slow)]
)
def test_paper_scenario_replay(dt):
    _check_paper_replay(*_code(dt))
