"""Stage lines on stderr for the commands that take long (``pygen sim`` on many steps,
``pygen bench``, ``pygen fil``, ``pygen report``) or may (``pygen design``, ``pygen build``).

A :class:`StageLog` is the ``log`` callable the analysis functions take: each call
prints ``pygen CMD: STAGE (12.3 s)`` (the time since the command started), and while a
stage lasts longer than ``every`` seconds the line is repeated as ``..., still running``,
so a long run is never silent. A ``quiet`` log (``pygen design`` and ``pygen build``,
a few seconds on the default design, minutes on some configs) writes only to a terminal,
and says nothing for the first :data:`QUIET_SECONDS`: a run that ends by then prints what it
always printed, a longer one prints the stage it is in and every later one; in a pipe or a
log file the command's stderr stays what it was, whatever the machine's load. Only stderr is
written: stdout (the table, or ``--json``) stays what it was.
"""
from __future__ import annotations

import sys
import threading
import time
from typing import TextIO

__all__ = ["StageLog", "HEARTBEAT_SECONDS", "QUIET_SECONDS"]

#: s between two lines while one stage lasts.
HEARTBEAT_SECONDS = 5.0
#: s a ``quiet`` log stays silent (read when the log is made).
QUIET_SECONDS = 5.0


def _is_terminal(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):  # no isatty, or closed
        return False


class StageLog:
    """``pygen COMMAND: STAGE (t s)`` on ``stream`` per stage, repeated every ``every`` s while it lasts.

    Parameters
    ----------
    command : str
        ``sim``, ``bench``, ...
    enabled : bool
        False: every call is a no-op (a run short enough to need no lines).
    every : float
        Seconds of silence after which the current stage is printed again.
    stream : TextIO, optional
        Default: ``sys.stderr`` when the log is made.
    quiet : bool
        Print only when ``stream`` is a terminal, and nothing until the command has run
        :data:`QUIET_SECONDS`; from then on, the current stage and every later one.

    Use as a context manager, so the repeating thread ends with the command.
    """

    def __init__(self, command: str, enabled: bool = True, every: float = HEARTBEAT_SECONDS,
                 stream: TextIO | None = None, quiet: bool = False) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.command, self.every = command, every
        self.enabled = enabled and (not quiet or _is_terminal(self.stream))
        self.after = QUIET_SECONDS if quiet else 0.0
        self._start = time.perf_counter()
        self._stage: str | None = None
        self._spoken = False  # a line was printed (a quiet log holds its lines until ``after``)
        self._last = self._start
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __call__(self, stage: str) -> None:
        """Start ``stage``: print its line now."""
        if not self.enabled:
            return
        with self._lock:
            self._stage = stage
            if time.perf_counter() - self._start >= self.after:
                self._write(stage)
        if self._thread is None:
            self._thread = threading.Thread(target=self._beat, name="pygen-stage-log", daemon=True)
            self._thread.start()

    def _write(self, text: str) -> None:
        now = time.perf_counter()
        self._last, self._spoken = now, True
        self.stream.write(f"pygen {self.command}: {text} ({now - self._start:.1f} s)\n")
        self.stream.flush()

    def _beat(self) -> None:
        while not self._stop.wait(min(1.0, self.every, self.after or 1.0)):
            with self._lock:
                now = time.perf_counter()
                if self._stage is None:
                    continue
                if not self._spoken:
                    if now - self._start >= self.after:
                        self._write(self._stage)
                elif now - self._last >= self.every:
                    self._write(f"{self._stage}, still running")

    def close(self) -> None:
        """End the repeating thread (no line is printed)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def __enter__(self) -> "StageLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
