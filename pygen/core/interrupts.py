"""Stop signals (SIGINT, SIGTERM, SIGHUP) as an exception, with checkpoints.

While :func:`handled` is active, a stop signal raises :class:`Interrupted`
wherever Python happens to be, so every ``finally`` and staging cleanup runs.
Some code swallows it (a bare ``except:`` in a library's optional import) or
cannot propagate it (a weakref callback): the signal is therefore also
remembered, and :func:`check` raises it again at the points where going on
would be wrong, such as before an output directory is changed.
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator

from pygen.core.errors import Interrupted

__all__ = ["STOP_SIGNALS", "handled", "check", "pending", "held"]

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_pending: list[int] = []


def _raise(signum: int, _frame) -> None:
    _pending.append(signum)
    raise Interrupted(signum)


def _redeliver(hook_args) -> None:
    """An Interrupted that Python could only print and drop: send the signal again, so it
    lands in ordinary code a moment later."""
    if isinstance(hook_args.exc_value, Interrupted):
        # Not raise_signal() here: the handler would run inside this hook and be lost again.
        timer = threading.Timer(0.01, os.kill, (os.getpid(), hook_args.exc_value.signum))
        timer.daemon = True
        timer.start()
    else:
        sys.__unraisablehook__(hook_args)


def pending() -> int | None:
    """The stop signal that arrived while :func:`handled` was active, if any."""
    return _pending[0] if _pending else None


@contextlib.contextmanager
def held() -> Iterator[None]:
    """Hold stop signals: they arrive when the block ends.

    For the imports of numpy, scipy and friends: an exception raised inside a C
    extension's initialisation or during class creation comes out as an
    ImportError or RuntimeError with a traceback printed on the way.
    """
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def check() -> None:
    """Raise :class:`Interrupted` if a stop signal arrived and was swallowed on the way."""
    if _pending:
        raise Interrupted(_pending[0])


@contextlib.contextmanager
def handled() -> Iterator[None]:
    """Stop signals raise :class:`Interrupted` inside the block; the previous handlers after."""
    # SIGINT too: an Interrupted rather than a KeyboardInterrupt, so that no library's Ctrl-C
    # handling and no interpreter exit path turns it into a traceback or a death by signal.
    previous = {sig: signal.signal(sig, _raise) for sig in STOP_SIGNALS}
    previous_hook, sys.unraisablehook = sys.unraisablehook, _redeliver
    _pending.clear()
    try:
        yield
    finally:
        sys.unraisablehook = previous_hook
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        _pending.clear()
