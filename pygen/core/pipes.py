"""Opening an input file that may be a pipe, without waiting for ever on a FIFO nobody writes to.

``--config``, ``--controller`` and ``--lock`` read a file, a pipe or ``/dev/stdin``
(``pygen design --config <(make-config)``). Opening a named FIFO that no process writes to
blocks for ever, and the command would sit silent; :func:`open_input` opens a FIFO without
blocking and waits at most :data:`PIPE_WAIT_SECONDS` for its first byte (or its end), then
raises ``TimeoutError``, which the reader turns into its one-line refusal.
"""
from __future__ import annotations

import os
import select
import stat
from pathlib import Path
from typing import BinaryIO

__all__ = ["PIPE_WAIT_SECONDS", "open_input"]

#: s a FIFO may stay silent (no byte, no end) before it is refused.
PIPE_WAIT_SECONDS = 10.0


def open_input(path: str | Path, wait: float | None = None) -> BinaryIO:
    """``open(path, "rb")``, but a FIFO that gives nothing within ``wait`` seconds raises ``TimeoutError``.

    Parameters
    ----------
    path : str or Path
        A regular file, a device, or a pipe.
    wait : float, optional
        Seconds to wait for a FIFO's first byte or end (default :data:`PIPE_WAIT_SECONDS`).

    Returns
    -------
    BinaryIO
        The open file (a FIFO in blocking mode again, ready to read to its end).

    Raises
    ------
    OSError
        As ``open`` raises it; ``TimeoutError`` for the silent FIFO.
    """
    try:
        fifo = stat.S_ISFIFO(os.stat(path).st_mode)
    except (OSError, ValueError):
        fifo = False  # open() below raises the error the caller reports
    if not fifo:
        return open(path, "rb")
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # a FIFO opens at once this way, writer or not
    try:
        poll = select.poll()
        poll.register(fd, select.POLLIN | select.POLLHUP)
        seconds = PIPE_WAIT_SECONDS if wait is None else wait
        if not poll.poll(int(seconds * 1000)):
            raise TimeoutError(f"nothing was written to this pipe in {seconds:g} s")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
