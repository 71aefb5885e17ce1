"""Paths that are not regular files: a FIFO nobody writes to, given as an input file, is one line
and exit 2, not a silent hang, and one that is written to is read like a file; a FIFO or a device
named as an output file is refused before any work (reading it to see whether pygen wrote it would
wait for ever, and replacing a device node would destroy it); a symbolic link loop is one line."""
from __future__ import annotations

import os
import threading

import pytest

import pygen.core.pipes as pipes


@pytest.fixture
def fifo(tmp_path, monkeypatch):
    monkeypatch.setattr(pipes, "PIPE_WAIT_SECONDS", 0.3)
    path = tmp_path / "input"
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("argv, what", [
    (["design", "--config"], "configuration file"),
    (["build", "--target", "host", "--controller"], "controller file"),
    (["build", "--target", "host", "--lock"], "pygen lock"),
], ids=["config", "controller", "lock"])
def test_a_fifo_nobody_writes_to_is_refused_in_one_line(cli, tmp_path, fifo, argv, what):
    r = cli(*argv, fifo, *(["--out", tmp_path / "b"] if argv[0] == "build" else []))
    r.assert_one_line_error(argv[0], f"{fifo}: cannot read {what} (nothing was written to this pipe in 0.3 s)")
    assert not (tmp_path / "b").exists()


def test_a_fifo_written_to_is_read_as_the_config(cli, fifo, monkeypatch):
    monkeypatch.setattr(pipes, "PIPE_WAIT_SECONDS", 30.0)  # the writer is a thread here: it may start late

    def write():
        with open(fifo, "w") as f:
            f.write('[target]\nmcu = "avr"\n')

    writer = threading.Thread(target=write)
    writer.start()
    r = cli("design", "--config", fifo)
    writer.join()
    r.assert_one_line_error("design", "target.mcu")  # what the writer wrote was read


def test_open_input_reads_a_regular_file_and_reports_a_missing_one(tmp_path):
    f = tmp_path / "x"
    f.write_bytes(b"abc")
    with pipes.open_input(f) as handle:
        assert handle.read() == b"abc"
    with pytest.raises(FileNotFoundError):
        pipes.open_input(tmp_path / "missing")


@pytest.mark.parametrize("argv", [
    ["sim", "--plot", "{fifo}.png"],
    ["sim", "--plot", "{fifo}.png", "--force"],
    ["sim", "--engine", "mujoco", "--mjcf", "{fifo}"],
    ["sim", "--engine", "mujoco", "--mjcf", "{fifo}", "--force"],
], ids=["plot", "plot-force", "mjcf", "mjcf-force"])
def test_a_fifo_as_an_output_file_is_refused_before_any_work(cli, tmp_path, argv):
    fifo = tmp_path / "out"
    os.mkfifo(f"{fifo}.png")
    os.mkfifo(fifo)
    r = cli(*(a.format(fifo=fifo) for a in argv))
    r.assert_one_line_error("sim", "is not a regular file")


def test_a_device_as_the_mjcf_file_is_refused_even_with_force(cli):
    r = cli("sim", "--engine", "mujoco", "--mjcf", os.devnull, "--force")
    r.assert_one_line_error("sim", f"--mjcf: {os.devnull} is not a regular file")


def test_an_mjcf_path_through_a_symlink_loop_is_one_line(cli, tmp_path):
    os.symlink("loop", tmp_path / "loop")
    r = cli("sim", "--engine", "mujoco", "--mjcf", tmp_path / "loop" / "x.xml")
    r.assert_one_line_error("sim", "--mjcf: cannot resolve")


LONG = "n" * 300  # longer than any file name the filesystem takes (NAME_MAX is 255 on Linux)


@pytest.mark.parametrize("argv", [
    ["design", "--lock", "{long}"],
    ["design", "--config", "{long}.toml"],
    ["build", "--target", "host", "--lock", "{long}"],
    ["build", "--target", "host", "--redesign", "--lock", "{long}"],
    ["build", "--target", "host", "--controller", "{long}.json"],
    ["build", "--target", "host", "--out", "{long}"],
    ["sim", "--plot", "{long}.png"],
    ["sim", "--engine", "mujoco", "--mjcf", "{long}.xml"],
    ["bench", "--keep", "{long}"],
    ["fil", "--target", "lpc2148", "--work", "{long}"],
    ["report", "--out", "{long}"],
], ids=lambda argv: "-".join(a.lstrip("-") for a in argv if a.startswith("--") and a != "--target"))
def test_a_file_name_too_long_for_the_filesystem_is_one_line(cli, tmp_path, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    r = cli(*(a.format(long=LONG) for a in argv))
    r.assert_one_line_error(argv[0], "too long")


@pytest.mark.parametrize("argv", [["bench", "--keep", ""], ["fil", "--target", "lpc2148", "--work", ""],
                                  ["report", "--out", ""], ["build", "--target", "host", "--out", ""]],
                         ids=["bench-keep", "fil-work", "report-out", "build-out"])
def test_an_empty_output_directory_name_is_refused_without_naming_another_flag(cli, argv):
    r = cli(*argv)
    r.assert_one_line_error(argv[0], "output directory: empty path")
    assert "--out" not in r.err
