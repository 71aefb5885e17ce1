"""The command line as a user meets it: help, start-up, and one line for bad input.

Each test runs ``pygen`` in this process (the ``cli`` fixture of conftest.py) or,
where what is imported or printed at exit matters, in a fresh interpreter.
"""
from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from host_sim.scenarios import get_scenario
from pygen.analysis.closed_loop import divergence, simulate_design
import pygen.cli.sim as sim_command
from pygen.cli.main import COMMANDS
import pygen.cli.progress as progress
from pygen.cli.progress import StageLog
from pygen.core.config import config_from_dict

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("control", "matplotlib", "scipy.signal", "dask")


def _fresh_python(code: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize("argv", [["--version"], ["--help"], [], ["nosuchcommand"]],
                         ids=["version", "help", "nothing", "unknown-command"])
def test_version_and_help_load_no_heavy_module(argv):
    code = ("import sys\n"
            "from pygen.cli.main import main\n"
            "try:\n"
            f"    main({argv!r})\n"
            "except SystemExit:\n"
            "    pass\n"
            f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
            "print('numpy' in sys.modules)\n")
    r = _fresh_python(code)
    assert r.returncode == 0, r.stderr
    loaded, numpy = r.stdout.strip().splitlines()[-2:]
    assert loaded == "[]" and numpy == "False", r.stdout


@pytest.mark.parametrize("argv, heavy", [
    (["design"], HEAVY),
    (["build", "--target", "host", "--out", "{tmp}/b"], HEAVY),
    (["sim", "--json"], ("control", "matplotlib", "dask")),  # its scenarios filter the wind with scipy.signal
    (["report", "--help"], ("control", "matplotlib", "dask")),  # its Monte Carlo loads dask, its figures matplotlib
], ids=["design", "build", "sim", "report-help"])
def test_a_command_loads_no_plotting_control_or_cluster_module_it_does_not_use(argv, heavy, tmp_path):
    # python-control would bring scipy.signal and matplotlib; the design samples and reduces
    # without it (pygen.design.sampling); dask.distributed is loaded by a Monte Carlo only
    argv = [a.format(tmp=tmp_path) for a in argv]
    r = _fresh_python(f"import sys\nfrom pygen.cli.main import main\ntry:\n    code = main({argv!r})\n"
                      f"except SystemExit as exc:\n    code = exc.code\n"
                      f"print(code, sorted(m for m in {heavy!r} if m in sys.modules))\n", timeout=600)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "0 []", r.stdout[-2000:]


def test_a_command_loads_only_its_own_module():
    code = ("import sys\n"
            "from pygen.cli.main import main\n"
            "try:\n"
            "    main(['design', '--help'])\n"
            "except SystemExit:\n"
            "    pass\n"
            "print(sorted(m for m in sys.modules if m.startswith('pygen.cli.')))\n")
    r = _fresh_python(code)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == ("['pygen.cli.arguments', 'pygen.cli.design', 'pygen.cli.main', "
                                                 "'pygen.cli.progress']")


def test_help_is_plain_text_listing_every_command_on_one_line(cli):
    r = cli("--help")
    assert r.code == 0 and r.err == ""
    assert "``" not in r.out and ":func:" not in r.out and ":mod:" not in r.out
    lines = r.out.splitlines()
    for name, text in COMMANDS.items():
        assert f"  {name:<6}  {text}" in lines, name
    assert max(len(line) for line in lines) <= 80


def test_each_command_describes_itself_in_its_own_help(cli):
    for name, text in COMMANDS.items():
        r = cli(name, "--help")
        assert r.code == 0 and r.out.startswith(f"usage: pygen {name} ") and text in r.out, name


def test_a_bad_flag_is_named_by_its_command(cli):
    r = cli("design", "--bogus")
    r.assert_one_line_error("design", "unrecognized arguments: --bogus (see pygen design --help)")


def test_a_plot_path_through_a_symlink_loop_is_one_line(cli, tmp_path):
    os.symlink("loop", tmp_path / "loop")
    r = cli("sim", "--plot", tmp_path / "loop" / "x.png")
    r.assert_one_line_error("sim", "--plot: cannot resolve")


@pytest.mark.parametrize("address", ["/etc/passwd", "nosuchproto://127.0.0.1:1", "tcp://host-without-port"])
def test_a_malformed_scheduler_address_is_one_line_and_nothing_at_exit(tmp_path, address):
    # in a fresh interpreter: the traceback this guards against came from a half-built dask
    # client closing itself when collected, after the error line, at exit
    r = _fresh_python("import sys\nfrom pygen.cli.main import main\n"
                      f"sys.exit(main(['report', '--out', {str(tmp_path / 'rep')!r}, '--scheduler', {address!r}]))\n")
    assert r.returncode == 2 and r.stdout == "", (r.returncode, r.stdout)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("pygen report: error: --scheduler: cannot connect"), r.stderr
    assert not (tmp_path / "rep").exists()


def test_jobs_and_scheduler_together_are_refused(cli, tmp_path):
    r = cli("report", "--out", tmp_path / "rep", "--jobs", "2", "--scheduler", "tcp://127.0.0.1:1")
    r.assert_one_line_error("report", "--jobs and --scheduler exclude each other")
    assert not (tmp_path / "rep").exists()


# The default design through the [vehicle] quadrotor is unstable in x and y (pygen design's
# margins); with the force limits on it limit-cycles within the bounds, without them it diverges.
DIVERGING = '[vehicle]\nmodel = "quadrotor"\n[limits]\nsaturation = false\n'


@pytest.mark.parametrize("extra", [[], ["--json"], ["--controller", "float64"]], ids=["table", "json", "float64"])
def test_a_diverged_flight_is_one_line_and_an_error_not_metrics(cli, tmp_path, extra):
    cfg = tmp_path / "diverging.toml"
    cfg.write_text(DIVERGING)
    r = cli("sim", "--config", cfg, "--plot", tmp_path / "x.png", *extra)
    r.assert_one_line_error("sim", "the closed loop diverged at t = ")
    assert "(bound 20 m/s)" in r.err and not (tmp_path / "x.png").exists()


def test_divergence_names_the_first_bound_broken_and_passes_a_bounded_flight():
    bounded = simulate_design(config_from_dict({}), get_scenario("paper"), "float64")
    assert divergence(bounded.result) == ""
    unstable = simulate_design(config_from_dict({"vehicle": {"model": "quadrotor"}, "limits": {"saturation": False}}),
                               get_scenario("paper"), "float64")
    found = divergence(unstable.result)
    speed = np.abs(unstable.result.velocity)
    k = int(np.argmax((speed >= 20).any(axis=1)))
    assert found.startswith(f"at t = {unstable.result.time[k]:.6g} s: ") and "m/s (bound 20 m/s)" in found


@pytest.mark.parametrize("argv, source, needle", [
    (["sim", "--dt", "1e-5"], "--dt 1e-05", "would be 6,000,000 controller steps; pygen sim runs at most 1,000,000"),
    (["sim", "--scenario", "gust", "--dt", "2e-5"], "--dt 2e-05", "pygen sim runs at most 1,000,000"),
    (["bench", "--dt", "0.01", "--dt", "1e-4"], "--dt 0.0001",
     "would be 600,000 controller steps; pygen bench runs at most 60,000 (dt >= 0.001 s"),
], ids=["sim", "sim-gust", "bench"])
def test_a_dt_asking_for_too_many_steps_is_refused_with_the_count_and_the_limit(cli, argv, source, needle):
    r = cli(*argv)
    r.assert_one_line_error(argv[0], f"error: {source}: the ")
    assert needle in r.err


@pytest.mark.parametrize("flag, n, needle", [
    ("--mc", "2000000", "at 22 ms of CPU a flight of 2 controller(s) that is about 24.4 h of CPU"),
    ("--vehicle-mc", "1000001", "at 7.3 ms of CPU a flight of 1 controller(s) that is about 2.03 h of CPU"),
    ("--mujoco-mc", "5000000", "at 400 ms of CPU a flight of 1 controller(s) that is about 23.1 days of CPU"),
])
def test_a_monte_carlo_beyond_the_bound_is_refused_with_what_it_would_cost(cli, tmp_path, flag, n, needle):
    r = cli("report", "--out", tmp_path / "rep", flag, n)
    r.assert_one_line_error("report", f"{flag}: must be in [1, 1000000], got {n}; {needle}")
    assert not (tmp_path / "rep").exists()


def test_a_config_dt_asking_for_too_many_steps_names_the_key(cli, tmp_path):
    cfg = tmp_path / "fine.toml"
    cfg.write_text("[discretisation]\ndt = 1e-5\n")
    r = cli("sim", "--config", cfg)
    r.assert_one_line_error("sim", "discretisation.dt 1e-05: the 'paper' scenario (60 s) would be 6,000,000")


def test_fil_refuses_more_steps_than_it_flies_per_target(cli, tmp_path):
    cfg = tmp_path / "fine.toml"
    cfg.write_text("[discretisation]\ndt = 0.0005\n")
    r = cli("fil", "--config", cfg, "--target", "lpc2148")
    r.assert_one_line_error("fil", "the scenario is 120,000 steps at this dt; pygen fil flies at most 60,000")
    r = cli("fil", "--config", cfg, "--target", "lpc2148", "--steps", "70000")
    r.assert_one_line_error("fil", "--steps: pygen fil flies at most 60,000 steps per target over semihosting")


def test_stage_log_prints_each_stage_and_repeats_a_long_one():
    out = io.StringIO()
    with StageLog("sim", every=0.05, stream=out) as log:
        log("designing")
        # wait for the repeat (on a loaded machine the thread may be late), not a fixed time
        for _ in range(400):
            if "still running" in out.getvalue():
                break
            time.sleep(0.05)
        log("flying")
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("pygen sim: designing (") and lines[-1].startswith("pygen sim: flying (")
    assert any(line.startswith("pygen sim: designing, still running (") for line in lines[1:-1])
    quiet = io.StringIO()
    with StageLog("sim", enabled=False, every=0.01, stream=quiet) as log:
        log("designing")
        time.sleep(0.05)
    assert quiet.getvalue() == ""


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_quiet_stage_log_speaks_to_a_terminal_once_the_run_lasts(monkeypatch):
    monkeypatch.setattr(progress, "QUIET_SECONDS", 0.2)
    quick = _Terminal()
    with StageLog("design", quiet=True, stream=quick) as log:
        log("H-infinity synthesis")
        log("discretisation")
    assert quick.getvalue() == ""
    slow, pipe = _Terminal(), io.StringIO()
    with StageLog("design", quiet=True, every=60, stream=slow) as log, \
            StageLog("design", quiet=True, every=60, stream=pipe) as piped:
        log("H-infinity synthesis")
        piped("H-infinity synthesis")
        for _ in range(400):  # wait for the line (a loaded machine may be late), not a fixed time
            if slow.getvalue():
                break
            time.sleep(0.05)
        log("discretisation")
        piped("discretisation")
    lines = slow.getvalue().splitlines()
    assert [line.rsplit(" (", 1)[0] for line in lines] == ["pygen design: H-infinity synthesis",
                                                           "pygen design: discretisation"]
    assert pipe.getvalue() == ""  # a pipe or a log file: stderr does not depend on how long it took


@pytest.mark.parametrize("argv, first, last", [
    (["design", "--json"], "hover linearisation", "summary"),
    (["build", "--target", "host", "--out", "{tmp}/b"], "hover linearisation", "compiling for the host"),
], ids=["design", "build"])
def test_a_design_or_build_that_lasts_tells_a_terminal_its_stages_and_keeps_stdout(cli, monkeypatch, tmp_path, argv,
                                                                                   first, last):
    argv = [a.format(tmp=tmp_path) for a in argv]
    quiet = cli(*argv)
    monkeypatch.setattr(progress, "QUIET_SECONDS", 0.0)  # as if the run had lasted
    monkeypatch.setattr(progress, "_is_terminal", lambda stream: True)
    r = cli(*argv)
    assert r.code == quiet.code == 0, r.err
    stages = [line.split(": ", 1)[1].rsplit(" (", 1)[0] for line in r.err.splitlines()
              if line.startswith(f"pygen {argv[0]}: ") and "warning" not in line]
    stages = [s for s in stages if "still running" not in s]
    assert stages[0] == first and stages[-1] == last and "H-infinity synthesis" in stages, r.err
    assert "H-infinity synthesis" not in quiet.err
    if argv[0] == "design":
        loud, still = json.loads(r.out), json.loads(quiet.out)
        loud["report"].pop("seconds"), still["report"].pop("seconds")  # the design's own time
        assert loud == still


def test_a_short_sim_prints_no_stage_lines(cli):
    r = cli("sim", "--json")
    assert r.code == 0 and r.err == ""
    json.loads(r.out)


def test_a_short_sim_that_lasts_tells_a_terminal_its_stages(cli, monkeypatch):
    monkeypatch.setattr(progress, "QUIET_SECONDS", 0.0)  # as if the design had been slow
    monkeypatch.setattr(progress, "_is_terminal", lambda stream: True)
    r = cli("sim", "--json")
    assert r.code == 0, r.err
    assert r.err.startswith("pygen sim: designing (dt 0.01 s) (") and json.loads(r.out)["scenario"] == "paper"


def test_a_long_sim_prints_its_stages_on_stderr_and_keeps_json_pure(cli, monkeypatch):
    monkeypatch.setattr(sim_command, "SLOW_STEPS", 1)  # the default 6,000 steps count as long
    r = cli("sim", "--json")
    assert r.code == 0, r.err
    assert json.loads(r.out)["scenario"] == "paper"
    stages = [line.split(": ", 1)[1].rsplit(" (", 1)[0] for line in r.err.splitlines()]
    assert [s for s in stages if "still running" not in s] == [
        "designing (dt 0.01 s)", "emitting the C", "flying the float64 design (6000 steps)",
        "building and flying the C (6000 steps)", "measuring"]
