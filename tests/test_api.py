"""The Python API (pygen.api, re-exported by pygen): its examples run, it returns what the
commands compute, and bad input is the commands' one-line errors."""
from __future__ import annotations

import dataclasses
import doctest
import json
import os
import subprocess
import sys
from pathlib import Path

import control as ct
import numpy as np
import pytest

import pygen
import pygen.api
from pygen.analysis.closed_loop import simulate_design
from pygen.analysis.mujoco_flight import OWN_MODEL, simulate_design_mujoco
from pygen.core.config import load_config as read_config
from pygen.core.errors import BuildError, ConfigError, PygenError
from host_sim.scenarios import get_scenario
from host_sim.simulate import SimulationError

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def default():
    return pygen.design()


def test_every_public_function_has_an_example_and_they_all_pass():
    finder = doctest.DocTestFinder()
    tests = {t.name.split(".")[-1]: t for t in finder.find(pygen.api) if t.examples}
    assert {"load_config", "design", "summary", "generate", "build", "simulate", "monte_carlo"} <= set(tests)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for test in tests.values():
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.attempted > 20 and result.failed == 0


def test_import_pygen_loads_no_numerical_module_and_design_is_the_function():
    code = ("import sys, pygen; heavy = [m for m in ('numpy', 'scipy', 'control', 'pygen.api') if m in sys.modules];"
            "print(heavy); from pygen.design.pipeline import run_design; print(callable(pygen.design), "
            "pygen.design is pygen.api.design, sys.modules['pygen.design'].__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO).stdout
    assert out.split("\n")[:2] == ["[]", "True True pygen.design"]


def test_the_api_names_are_the_api_module_ones():
    assert set(pygen.api.__all__) == set(pygen._API)
    assert all(getattr(pygen, name) is getattr(pygen.api, name) for name in pygen._API)
    with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
        pygen.nonsense  # noqa: B018
    with pytest.raises(AttributeError, match="cannot be replaced"):
        pygen.design = None
    assert pygen.design is pygen.api.design


def test_controllers_are_state_spaces_of_the_design_matrices(default):
    K = default.controller
    assert isinstance(K, ct.StateSpace) and K.dt == default.discrete.dt
    np.testing.assert_array_equal(K.A, default.discrete.sys.A)
    assert default.controller_continuous.dt == 0 and default.controller_continuous.nstates == 7
    assert default.controller_full.nstates > default.controller_continuous.nstates
    # the loop poles python-control finds are the design's closed-loop poles of the reduced controller
    # with the plant it was synthesised for (the point mass, or through the vehicle's inner loop)
    P = default.synthesis_plant
    loop = ct.feedback(ct.ss(P.A, P.B, P.C, P.D) * default.controller_continuous, np.eye(3))
    ours, theirs = default.reduction.closed_loop_poles, loop.poles()
    assert len(ours) == len(theirs)
    nearest = [np.min(np.abs(theirs - p)) / max(1.0, abs(p)) for p in ours]
    assert max(nearest) < 1e-6 and max(np.min(np.abs(ours - p)) / max(1.0, abs(p)) for p in theirs) < 1e-6


def test_generate_writes_nothing_and_gives_the_files_build_writes(default, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = pygen.generate(default)
    assert list(tmp_path.iterdir()) == []
    manifest = pygen.build(default, target="host", out=tmp_path / "out")
    for name in ("hinf.h", "hinf.c", "hinf.cdef.h"):
        assert (tmp_path / "out" / name).read_text() == code.files[name]
    assert manifest.source_sha256 == code.manifest.source_sha256
    assert json.loads((tmp_path / "out" / "hinf.json").read_text())["targets"]["host"]["object"] == "host/hinf.o"


def test_build_of_a_state_space_is_the_controller_file_route(tmp_path):
    K = ct.ss([[0.5, 0.1], [0.0, 0.8]], [[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]], np.ones((3, 2)), np.zeros((3, 3)), 0.01)
    m = pygen.build(K, target="host", out=tmp_path / "k", name="lag2", u_min=[-5] * 3, u_max=[5] * 3)
    assert m.name == "lag2" and (tmp_path / "k" / "host" / "lag2.o").is_file()
    np.testing.assert_array_equal(np.asarray(m.controller.A, float), K.A)


def test_simulate_flies_what_pygen_sim_flies(default):
    run = pygen.simulate(default)
    cli = simulate_design(read_config(None), get_scenario("paper"))
    assert dataclasses.replace(run.metrics, sim_seconds=0) == dataclasses.replace(cli.metrics, sim_seconds=0)
    cols = run.arrays()
    np.testing.assert_array_equal(cols["theta_L"], np.degrees(run.result.state[:, 4]))
    np.testing.assert_array_equal(cols["fz"], run.result.force[:, 2])
    frame = run.to_dataframe()
    assert list(frame.columns) == [k for k in cols if k != "t"]
    np.testing.assert_array_equal(frame.index.to_numpy(), cols["t"])
    fig = run.plot()
    assert len(fig.axes) == 2 and len(fig.axes[1].lines) == 4  # two angles and their float64 twins


def test_simulate_through_mujoco_flies_what_pygen_sim_engine_mujoco_flies(default):
    run = pygen.simulate(default, "gust", engine="mujoco")
    cli = simulate_design_mujoco(read_config(None), get_scenario("gust"))
    assert run.metrics.deviation.against == OWN_MODEL
    assert dataclasses.replace(run.metrics, sim_seconds=0) == dataclasses.replace(cli.metrics, sim_seconds=0)
    np.testing.assert_array_equal(run.result.state, cli.result.state)


def test_a_diverged_flight_is_the_one_line_simulation_error():
    # the paper's point-mass design through the quadrotor without saturation diverges (pygen sim
    # refuses it too)
    d = pygen.design({"weights": {"preset": "paper"}, "synthesis": {"formulation": "paper"},
                      "limits": {"saturation": False}})
    with pytest.raises(SimulationError, match=r"^the closed loop diverged at t = [0-9.]+ s: ") as err:
        pygen.simulate(d, vehicle="quadrotor")
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("call, error, needle", [
    (lambda d: pygen.load_config(3), ConfigError, "expected a TOML file name, a dict or a DesignConfig"),
    (lambda d: pygen.load_config({"plant": {"nope": 1}}), ConfigError, "plant.nope"),
    (lambda d: pygen.design({"discretisation": {"dt": -1}}), ConfigError, "discretisation.dt"),
    (lambda d: pygen.generate(d, realisation="wavelet"), BuildError, "unknown realisation 'wavelet'"),
    (lambda d: pygen.generate(d, arithmetic="q31", realisation="dense"), BuildError, "q31 arithmetic needs"),
    (lambda d: pygen.generate("K.json"), BuildError, "expected a Design, a discrete control.StateSpace"),
    (lambda d: pygen.generate(ct.ss([[0.5]], [[1]], [[1]], [[0]])), BuildError, "discrete-time StateSpace"),
    (lambda d: pygen.generate(d, trim=[1, 2, 3]), BuildError, "give them only with a control.StateSpace"),
    (lambda d: pygen.build(d, target="z80", out="never"), BuildError, "unknown target 'z80'"),
    (lambda d: pygen.simulate(d, scenario="moon"), ConfigError, "unknown scenario 'moon'"),
    (lambda d: pygen.simulate(d, vehicle="hexacopter"), ConfigError, "unknown vehicle 'hexacopter'"),
    (lambda d: pygen.simulate(d, shaped=True), ConfigError, "[reference] enabled = true"),
    (lambda d: pygen.simulate(pygen.load_config()), ConfigError, "expected a Design"),
    (lambda d: pygen.simulate(d, seed=-1), ConfigError, "seed"),
    (lambda d: pygen.simulate(d, engine="bullet"), ConfigError, "unknown engine 'bullet'"),
    (lambda d: pygen.simulate(d, engine="mujoco", controller="float64"), ConfigError, "flies the generated C only"),
    (lambda d: pygen.simulate(d, engine="mujoco", vehicle="ideal"), ConfigError, "the vehicle is MuJoCo's"),
    (lambda d: pygen.monte_carlo(d, n=0), ConfigError, "n must be a whole number >= 1"),
])
def test_bad_input_is_one_line_of_the_commands_error_classes(default, tmp_path, monkeypatch, call, error, needle):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(error) as err:
        call(default)
    assert isinstance(err.value, PygenError)
    assert needle in str(err.value) and "\n" not in str(err.value)
    assert not (tmp_path / "never").exists()


def test_the_code_of_the_readme_and_the_getting_started_page_runs(tmp_path):
    # every ```python block, in order, one namespace per file, in a fresh process (a script's
    # Monte Carlo must sit under __main__: its dask workers are spawned)
    script = tmp_path / "snippets.py"
    script.write_text(
        "import re, sys\n"
        "if __name__ == '__main__':\n"
        "    for name in sys.argv[1:]:\n"
        "        namespace = {}\n"
        "        for block in re.findall(r'```python\\n(.*?)```', open(name).read(), flags=re.S):\n"
        "            exec(compile(block, name, 'exec'), namespace)\n"
        "        print(name, 'ran')\n")
    pages = [REPO / "README.md", REPO / "docs" / "index.md", REPO / "docs" / "getting_started.md"]
    r = subprocess.run([sys.executable, str(script), *map(str, pages)], cwd=tmp_path, capture_output=True, text=True,
                       env=dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(REPO)))
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.count(" ran\n") == 3
    assert (tmp_path / "fw" / "cortex-m4f" / "hinf_cortex-m4f.elf").is_file()
