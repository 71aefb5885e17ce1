"""Output directories: pygen replaces only what pygen wrote, refuses a user's directory, survives signals."""
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pygen.cli.main import main
from pygen.core.errors import BuildError
from pygen.core.output_dir import (MARKER, PLOTS, prepare_output_dir, prepare_output_png, write_output_dir,
                                   write_output_png)

REPO = Path(__file__).resolve().parents[1]


def tree(root: Path) -> dict[str, bytes]:
    """Every file and symbolic link under root, with its bytes (links: their target)."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if p.is_symlink():
            out[rel] = b"-> " + os.readlink(p).encode()
        elif p.is_file():
            out[rel] = p.read_bytes()
        elif p.is_dir():
            out[rel + "/"] = b""
    return out


def user_project(root: Path) -> dict[str, bytes]:
    """A user's firmware project: source files, a binary file, an empty directory and a symlink."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "main_flight.c").write_bytes(b"int main(void) { return 0; }\n")
    (root / "sub").mkdir()
    (root / "sub" / "notes.txt").write_bytes(b"\x00\xffbinary notes\n")
    (root / "empty_dir").mkdir()
    os.symlink("main_flight.c", root / "link.c")
    return tree(root)


def writer(files: dict[str, bytes]):
    def fill(tmp: Path) -> None:
        for rel, data in files.items():
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp / rel).write_bytes(data)
    return fill


def write(out, files, command="build", force=False):
    write_output_dir(prepare_output_dir(out, command, force=force), writer(files))


def leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name.startswith("."))


FIRST = {"hinf.c": b"c1", "hinf.h": b"h1", "lpc2148/hinf.elf": b"e1", "host/hinf.o": b"o1"}
SECOND = {"hinf.c": b"c2", "hinf.h": b"h2", "host/hinf.o": b"o2"}


# ----------------------------------------------------------------------------- the library


def test_fresh_directory_gets_the_files_and_a_marker(tmp_path):
    write(tmp_path / "out", FIRST)
    got = tree(tmp_path / "out")
    assert {k: v for k, v in got.items() if not k.endswith("/") and k != MARKER} == FIRST
    marker = json.loads((tmp_path / "out" / MARKER).read_text())
    assert set(marker["files"]) == set(FIRST) and marker["command"] == "build" and "pending" not in marker
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("command", ["build", "report"])
def test_users_directory_is_refused_and_untouched(tmp_path, command):
    out = tmp_path / "proj"
    before = user_project(out)
    with pytest.raises(BuildError, match="not a pygen output directory.*--force"):
        write(out, FIRST, command=command)
    assert tree(out) == before
    assert leftovers(tmp_path) == []


def test_force_adds_pygens_files_and_keeps_every_other(tmp_path):
    out = tmp_path / "proj"
    before = user_project(out)
    write(out, FIRST, force=True)
    after = tree(out)
    assert all(after[k] == v for k, v in before.items())
    # Now it is a pygen output directory: a second run needs no --force and still keeps the user's files.
    write(out, SECOND)
    after = tree(out)
    assert all(after[k] == v for k, v in before.items())
    assert after["hinf.c"] == b"c2" and "lpc2148/hinf.elf" not in after and "lpc2148/" not in after


def test_user_file_added_to_a_pygen_directory_survives_rebuilds(tmp_path):
    out = tmp_path / "out"
    write(out, FIRST)
    (out / "README.user").write_bytes(b"mine")
    (out / "lpc2148" / "flash.sh").write_bytes(b"#!/bin/sh\n")
    write(out, SECOND)
    got = tree(out)
    assert got["README.user"] == b"mine"
    # pygen's old file in lpc2148/ is gone; the directory stays because the user's file is in it
    assert got["lpc2148/flash.sh"] == b"#!/bin/sh\n" and "lpc2148/hinf.elf" not in got
    assert got["hinf.c"] == b"c2" and got["host/hinf.o"] == b"o2"
    assert set(json.loads((out / MARKER).read_text())["files"]) == set(SECOND)


def test_edited_pygen_file_is_refused_unless_forced(tmp_path):
    out = tmp_path / "out"
    write(out, FIRST)
    (out / "hinf.c").write_bytes(b"/* hand-tuned */")
    with pytest.raises(BuildError, match=r"hinf\.c changed since pygen wrote it"):
        write(out, SECOND)
    assert (out / "hinf.c").read_bytes() == b"/* hand-tuned */"
    write(out, SECOND, force=True)
    assert (out / "hinf.c").read_bytes() == b"c2"


def test_pygen_file_replaced_by_a_link_is_the_users(tmp_path):
    out = tmp_path / "out"
    write(out, FIRST)
    precious = tmp_path / "precious.c"
    precious.write_bytes(b"keep")
    (out / "hinf.c").unlink()
    os.symlink(precious, out / "hinf.c")
    with pytest.raises(BuildError, match="changed since pygen wrote it"):
        write(out, SECOND)
    write(out, SECOND, force=True)
    assert precious.read_bytes() == b"keep"  # the link was replaced, not what it points to
    assert (out / "hinf.c").read_bytes() == b"c2" and not (out / "hinf.c").is_symlink()


def test_users_file_under_a_name_pygen_writes_needs_force(tmp_path):
    out = tmp_path / "out"
    write(out, SECOND)
    (out / "lpc2148").mkdir()
    (out / "lpc2148" / "hinf.elf").write_bytes(b"user's own image")
    with pytest.raises(BuildError, match="not pygen's but pygen writes a file of that name"):
        write(out, FIRST)
    assert (out / "lpc2148" / "hinf.elf").read_bytes() == b"user's own image"


def test_directory_or_file_in_the_way_is_refused_even_with_force(tmp_path):
    out = tmp_path / "out"
    write(out, SECOND)
    (out / "lpc2148").write_bytes(b"a user file where pygen needs a directory")
    with pytest.raises(BuildError, match="in the way"):
        write(out, FIRST, force=True)
    assert (out / "lpc2148").read_bytes().startswith(b"a user file")
    (out / "lpc2148").unlink()
    (out / "lpc2148" / "hinf.elf").mkdir(parents=True)
    (out / "lpc2148" / "hinf.elf" / "x").write_bytes(b"x")
    with pytest.raises(BuildError, match="is a directory where pygen writes a file"):
        write(out, FIRST, force=True)
    assert (out / "lpc2148" / "hinf.elf" / "x").read_bytes() == b"x"


def test_failed_or_interrupted_fill_changes_nothing(tmp_path):
    out = tmp_path / "out"
    write(out, FIRST)
    (out / "mine").write_bytes(b"m")
    before = tree(out)
    for exc in (BuildError("compiler failed"), KeyboardInterrupt()):
        def fill(tmp, exc=exc):
            (tmp / "hinf.c").write_bytes(b"half")
            raise exc
        with pytest.raises(type(exc)):
            write_output_dir(prepare_output_dir(out, "build"), fill)
        assert tree(out) == before
        assert leftovers(tmp_path) == []


def test_run_killed_while_moving_files_in_is_still_recognised(tmp_path):
    """A marker with pending entries (a run that died half-way) accepts the old and the new files."""
    out = tmp_path / "out"
    write(out, FIRST)
    marker = json.loads((out / MARKER).read_text())
    marker["pending"] = {"hinf.c": hashlib.sha256(b"c2").hexdigest(), "new.txt": hashlib.sha256(b"n").hexdigest()}
    (out / MARKER).write_text(json.dumps(marker))
    (out / "hinf.c").write_bytes(b"c2")  # moved in before the kill
    (out / "new.txt").write_bytes(b"n")
    (out / "user.txt").write_bytes(b"u")
    write(out, SECOND)
    got = tree(out)
    assert "new.txt" not in got and got["user.txt"] == b"u" and got["hinf.c"] == b"c2"


@pytest.mark.parametrize("content", [
    "not json", "[]", '{"format": 99, "files": {}}',
    '{"format": 1, "files": {"../outside.txt": "00"}}',
    '{"format": 1, "files": {"/etc/passwd": "00"}}',
    '{"format": 1, "files": {"a": 5}}',
])
def test_a_marker_that_is_not_ours_is_refused(tmp_path, content):
    out = tmp_path / "out"
    out.mkdir()
    (out / MARKER).write_text(content)
    (tmp_path / "outside.txt").write_bytes(b"outside")
    with pytest.raises(BuildError, match="not a pygen file list"):
        write(out, FIRST)
    assert (tmp_path / "outside.txt").read_bytes() == b"outside"


def test_report_directory_is_not_a_build_directory(tmp_path):
    out = tmp_path / "out"
    write(out, {"report.md": b"r"}, command="report")
    with pytest.raises(BuildError, match="holds the output of 'pygen report'"):
        write(out, FIRST)
    assert (out / "report.md").read_bytes() == b"r"


def test_empty_existing_directory_and_link_to_a_pygen_directory(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    write(empty, FIRST)
    assert (empty / "hinf.c").read_bytes() == b"c1"
    os.symlink(empty, tmp_path / "link")
    write(tmp_path / "link", SECOND)
    assert (tmp_path / "link").is_symlink() and (empty / "hinf.c").read_bytes() == b"c2"


def _file(path: Path) -> None:
    path.write_bytes(b"x")


@pytest.mark.parametrize("make,needle", [
    (lambda t: "", "empty path"),
    (lambda t: "   ", "empty path"),
    (lambda t: "/", "filesystem root"),
    (lambda t: (_file(t / "f"), t / "f")[1], "exists and is not a directory"),
    (lambda t: os.symlink(t / "nowhere", t / "dangling") or t / "dangling", "broken symbolic link"),
    (lambda t: (_file(t / "f"), t / "f" / "sub")[1], "cannot write output directory"),
    (lambda t: "a\x00b", "NUL byte"),
])
def test_bad_output_paths(tmp_path, make, needle):
    with pytest.raises(BuildError, match=needle):
        prepare_output_dir(make(tmp_path), "build")


# ----------------------------------------------------------------------------- the commands


def one_error_line(capsys, needle):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    return err[0]


@pytest.mark.parametrize("out_arg", [".", "", "./", "sub/.."])
def test_build_into_the_users_working_directory_is_refused(tmp_path, monkeypatch, capsys, out_arg):
    before = user_project(tmp_path / "proj")
    monkeypatch.chdir(tmp_path / "proj")
    assert main(["build", "--target", "host", "--out", out_arg]) == 2
    line = one_error_line(capsys, "error:")
    assert line.startswith("pygen build: error:")
    assert tree(tmp_path / "proj") == before
    assert leftovers(tmp_path) == []


def test_report_into_a_users_directory_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    import pygen.analysis.report

    before = user_project(tmp_path / "proj")
    monkeypatch.setattr(pygen.analysis.report, "build_report", lambda *a, **k: pytest.fail("ran the report"))
    assert main(["report", "--out", str(tmp_path / "proj"), "--mc", "1"]) == 2
    one_error_line(capsys, "not a pygen output directory")
    assert tree(tmp_path / "proj") == before


def test_report_refuses_a_file_as_out_before_any_work(tmp_path, capsys, monkeypatch):
    import pygen.analysis.report

    (tmp_path / "r").write_bytes(b"x")
    monkeypatch.setattr(pygen.analysis.report, "build_report", lambda *a, **k: pytest.fail("ran the report"))
    assert main(["report", "--out", str(tmp_path / "r"), "--mc", "1"]) == 2
    one_error_line(capsys, "exists and is not a directory")


@pytest.mark.slow
def test_build_keeps_a_user_file_byte_for_byte(tmp_path, capsys):
    out = tmp_path / "fw"
    before = user_project(out)
    assert main(["build", "--target", "all", "--out", str(out), "--force"]) == 0
    after = tree(out)
    assert all(after[k] == v for k, v in before.items())
    assert "lpc2148/hinf_lpc2148.elf" in after and "hinf.json" in after
    (out / "lpc2148" / "flash_notes.txt").write_bytes(b"\x01\x02")
    assert main(["build", "--target", "host", "--out", str(out)]) == 0
    after = tree(out)
    assert all(after[k] == v for k, v in before.items())
    assert after["lpc2148/flash_notes.txt"] == b"\x01\x02" and "lpc2148/hinf_lpc2148.elf" not in after
    assert "host/hinf.o" in after
    assert leftovers(tmp_path) == []


# ----------------------------------------------------------------------------- signals


def _start(args, cwd, env=None):
    env = dict(os.environ if env is None else env, PYTHONPATH=str(REPO))
    return subprocess.Popen([sys.executable, "-m", "pygen.cli", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _interrupt(proc, sig, code):
    if proc.poll() is not None:
        pytest.fail(f"pygen finished before the signal: {proc.stderr.read()}")
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert err.strip().splitlines() == ["pygen build: interrupted"], err


SIGNALS = [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGHUP, 129)]


def _signal_mask(pid: int, line: str) -> int:
    """A signal mask of /proc/PID/status (``SigBlk``, ``SigCgt``) as an int; 0 once the process is gone."""
    try:
        for row in Path(f"/proc/{pid}/status").read_text().splitlines():
            if row.startswith(line + ":"):
                return int(row.split()[1], 16)
    except (OSError, ValueError):
        pass
    return 0


def _wait_for_mask(proc, line: str, sig: int, present: bool) -> None:
    bit = 1 << (sig - 1)
    for _ in range(100000):
        if proc.poll() is not None:
            break
        if bool(_signal_mask(proc.pid, line) & bit) == present:
            return
        time.sleep(0.0005)
    pytest.fail(f"pygen never {'held' if present else 'released'} signal {sig} ({line})")


@pytest.mark.slow
@pytest.mark.parametrize("sig,code", SIGNALS)
def test_signal_during_the_imports_gives_one_line(tmp_path, sig, code):
    """Sent while the command modules (numpy, scipy, control) are imported: pygen holds stop
    signals there (SigBlk), so the signal arrives after the imports and ends the run cleanly."""
    proc = _start(["build", "--target", "all", "--out", "out"], cwd=tmp_path)
    _wait_for_mask(proc, "SigBlk", sig, present=True)
    _interrupt(proc, sig, code)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("sig,code", SIGNALS)
def test_signal_during_the_design_gives_one_line(tmp_path, sig, code):
    """Sent once the imports are done and pygen's handler is in place (SigCgt, SigBlk clear)."""
    proc = _start(["build", "--target", "all", "--out", "out"], cwd=tmp_path)
    _wait_for_mask(proc, "SigBlk", sig, present=True)
    _wait_for_mask(proc, "SigBlk", sig, present=False)
    _interrupt(proc, sig, code)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("sig,code", SIGNALS)
def test_signal_during_the_firmware_build_leaves_nothing_behind(tmp_path, sig, code):
    """A cross compiler that hangs holds the build inside its staging directory when the signal comes."""
    work = tmp_path / "work"
    work.mkdir()
    flag = tmp_path / "compiler-started"
    fake = tmp_path / "slow-gcc"
    fake.write_text(f"#!/bin/sh\ntouch '{flag}'\nexec sleep 60\n")
    fake.chmod(0o755)
    proc = _start(["build", "--target", "lpc2148", "--out", "out"], cwd=work,
                  env=dict(os.environ, PYGEN_ARM_GCC=str(fake)))
    for _ in range(600):
        if flag.exists() or proc.poll() is not None:
            break
        time.sleep(0.1)
    assert flag.exists(), "the build never reached the cross compiler"
    assert [p.name for p in work.iterdir() if p.name.startswith(".out.tmp-")], "no staging directory yet"
    _interrupt(proc, sig, code)
    assert list(work.iterdir()) == [], "left something behind"


# ----------------------------------------------------------------------------- sim --plot


def test_plot_replaces_only_a_file_pygen_drew(tmp_path, capsys):
    users = tmp_path / "holiday.png"
    users.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 100)  # a PNG, but not pygen's
    before = users.read_bytes()
    assert main(["sim", "--plot", str(users)]) == 2
    one_error_line(capsys, "was not drawn by pygen")
    assert users.read_bytes() == before
    assert prepare_output_png(users, force=True) == users.resolve()
    for bad, needle in [("", "empty"), (str(tmp_path), "is a directory"), (str(tmp_path / PLOTS), "file list"),
                        (str(tmp_path / MARKER), "file list")]:
        with pytest.raises(BuildError, match=needle):
            prepare_output_png(bad, force=True)


def test_plot_is_listed_and_can_be_redrawn_but_not_once_edited(tmp_path, capsys):
    png = tmp_path / "paper.png"
    args = ["sim", "--plant", "linear", "--controller", "float64", "--plot", str(png)]
    assert main(args) == 0
    first = png.read_bytes()
    assert first[:8] == b"\x89PNG\r\n\x1a\n" and b"Software\x00pygen " in first
    listed = json.loads((tmp_path / PLOTS).read_text())
    assert listed["files"] == {"paper.png": hashlib.sha256(first).hexdigest()} and "pending" not in listed
    assert main(args) == 0  # pygen's own file: replaced without --force
    assert sorted(p.name for p in tmp_path.iterdir()) == [PLOTS, "paper.png"]
    # a copy of pygen's plot, stamp and all, where pygen did not draw it is not pygen's file
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "copy.png").write_bytes(png.read_bytes())
    with pytest.raises(BuildError, match="was not drawn by pygen"):
        prepare_output_png(tmp_path / "sub" / "copy.png")
    png.write_bytes(png.read_bytes() + b"edited")  # the user's now
    with pytest.raises(BuildError, match="was not drawn by pygen"):
        prepare_output_png(png)


def _drawing(data: bytes):
    def draw(path: Path) -> None:
        path.write_bytes(data)
    return draw


def test_a_failed_drawing_changes_nothing_and_a_stopped_one_is_still_pygens(tmp_path):
    png = tmp_path / "f.png"
    write_output_png(prepare_output_png(png), _drawing(b"one"))
    before = tree(tmp_path)

    def failing(path: Path) -> None:
        path.write_bytes(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_output_png(prepare_output_png(png), failing)
    assert tree(tmp_path) == before
    # stopped between listing the new content as pending and the rename: old or new content is pygen's
    listed = json.loads((tmp_path / PLOTS).read_text())
    listed["pending"] = {"f.png": hashlib.sha256(b"two").hexdigest()}
    (tmp_path / PLOTS).write_text(json.dumps(listed))
    assert prepare_output_png(png) == png
    png.write_bytes(b"two")
    write_output_png(prepare_output_png(png), _drawing(b"three"))
    assert png.read_bytes() == b"three" and "pending" not in json.loads((tmp_path / PLOTS).read_text())


def test_concurrent_runs_into_one_directory_keep_a_consistent_tree(tmp_path):
    """Runs that commit at the same time take turns; the result is one run's tree and a user file."""
    import threading

    out = tmp_path / "out"
    write(out, FIRST)
    (out / "mine").write_bytes(b"m")
    errors = []

    def run(files):
        try:
            write(out, files)
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=run, args=({**SECOND, "hinf.c": b"c%d" % i},)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    got = tree(out)
    assert got["mine"] == b"m" and got["hinf.c"] in {b"c%d" % i for i in range(6)}
    marker = json.loads((out / MARKER).read_text())
    assert set(marker["files"]) == set(SECOND) and "pending" not in marker
    assert leftovers(tmp_path) == []
