import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for path in (ROOT, os.path.dirname(os.path.abspath(__file__))):
    if path not in sys.path:
        sys.path.insert(0, path)


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "kernel_neutral: reads no last bit of a BLAS/LAPACK result (a compiler run, a one-line error, or it "
        "picks its OpenBLAS kernels itself); scripts/run-tests does not repeat it under other kernels")


# The modules with the longest runs (pytest --durations=0 -n 2 --dist loadfile, setup included),
# longest first. They are collected first, so that xdist's loadfile hands them out first and the
# end of a run is the short modules on both workers, not one long module on one of them.
LONGEST_MODULES = ("test_q31.py", "test_report.py", "test_track.py", "test_design_lock.py",
                   "test_report_shaping.py", "test_safety.py", "test_output_dir.py")


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(LONGEST_MODULES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: file order otherwise


def pytest_addoption(parser):
    parser.addoption(
        "--update-golden",
        action="store_true",
        default=False,
        help="rewrite tests/golden/* from the current generator instead of comparing",
    )


import warnings  # noqa: E402

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def default_design():
    """The design of the default configuration (``config_from_dict({})``), once per test process.

    The modules that fly, emulate, fuzz or compile the default controller all read this one
    object; a test that needs another design builds it (``dataclasses.replace`` or its own config)
    and never changes this one. Its lazy properties (margins, bandwidth) are computed once too.
    The import is here, as in ``cli``, so that a run of the lint modules alone stays light.
    """
    from pygen.core.config import config_from_dict
    from pygen.design.pipeline import run_design

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_design(config_from_dict({}))


class CliResult:
    """Exit code and captured output of one in-process ``pygen`` run."""

    def __init__(self, code, out, err):
        self.code, self.out, self.err = code, out, err

    def assert_one_line_error(self, command, needle=""):
        """Exit 2, nothing on stdout, exactly one stderr line ``pygen COMMAND: error: ...`` containing ``needle``."""
        assert self.code == 2, (self.code, self.err[-2000:])
        assert "Traceback" not in self.err, self.err[-2000:]
        lines = self.err.split("\n")
        assert len(lines) == 2 and lines[1] == "", self.err[-2000:]
        assert lines[0].startswith(f"pygen {command}: error: "), lines[0]
        assert needle in lines[0], lines[0]
        assert len(lines[0]) <= 400 + len(f"pygen {command}: error: ")
        assert self.out == "", self.out[-2000:]


@pytest.fixture
def cli(capsys):
    """Run ``pygen.cli.main.main(argv)`` in this process; argparse's exits count as exit codes."""
    from pygen.cli.main import main

    def run(*argv):
        capsys.readouterr()
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)

    return run
