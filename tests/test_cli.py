"""The command line as a user meets it: help, start-up, and one line for bad input.

Each test runs ``pygen`` in this process (the ``cli`` fixture of conftest.py) or,
where what is imported or printed at exit matters, in a fresh interpreter.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from pygen.cli.main import COMMANDS

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("control", "matplotlib", "scipy.signal")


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
    assert r.stdout.strip().splitlines()[-1] == "['pygen.cli.arguments', 'pygen.cli.design', 'pygen.cli.main']"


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
