"""The dask plumbing of a campaign: a LocalCluster of single-threaded worker processes on
127.0.0.1, or a client of an existing scheduler (refused with one line when there is none).

The campaign itself (samples, runs, verdicts) is :mod:`pygen.analysis.robustness`.
dask.distributed is imported when a client is made, so that the commands which only read
this package's constants (``pygen sim``) do not load it.
"""
from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
from collections.abc import Iterator
from typing import TYPE_CHECKING

from pygen.core.errors import ConfigError

if TYPE_CHECKING:
    import distributed

__all__ = ["CONNECT_TIMEOUT", "connect_scheduler", "local_or_remote_client"]

#: s to wait for a scheduler given by ``--scheduler``.
CONNECT_TIMEOUT = 5.0


def connect_scheduler(address: str, timeout: float = CONNECT_TIMEOUT) -> distributed.Client:
    """A client of the dask scheduler at ``address``; one ``ConfigError`` line if there is none.

    The address is parsed before a client exists: a client whose constructor failed on it
    would try to close itself when collected and print a traceback 10 s later."""
    import distributed
    from distributed.comm.addressing import get_address_host_port

    try:
        get_address_host_port(address)
    except NotImplementedError:  # a scheme without host and port (inproc://): the client decides
        pass
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"--scheduler: cannot connect to a dask scheduler at {address!r}: {exc}") from None
    try:
        return distributed.Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"--scheduler: cannot connect to a dask scheduler at {address!r}: {reason}") from None


@contextlib.contextmanager
def local_or_remote_client(jobs: int, scheduler: str | None) -> Iterator[tuple[distributed.Client, int]]:
    """``(client, workers)``: the given scheduler's, or a LocalCluster of ``jobs`` processes on 127.0.0.1."""
    import distributed

    if scheduler is not None:
        client = connect_scheduler(scheduler)
        try:
            yield client, max(1, len(client.scheduler_info().get("workers", {})))
        finally:
            client.close()
        return
    # Workers inherit an ignored SIGINT (Ctrl-C reaches this process alone and ends the run with
    # one line) and one BLAS thread each (the matrices are tiny).
    with _single_threaded_blas(), _sigint_ignored():
        cluster = distributed.LocalCluster(
            n_workers=jobs, threads_per_worker=1, processes=True, host="127.0.0.1", protocol="tcp",
            dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR,
        )
    try:
        client = distributed.Client(cluster, set_as_default=False)
        try:
            yield client, jobs
        finally:
            client.close()
    finally:
        cluster.close()


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored while worker processes are started (an ignored signal survives exec)."""
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread may change signal handlers (and it alone gets SIGINT)
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def _single_threaded_blas():
    """Spawned workers inherit the environment: one BLAS thread each (the matrices are tiny)."""
    keys = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    saved = {k: os.environ.get(k) for k in keys}
    os.environ.update({k: "1" for k in keys})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
