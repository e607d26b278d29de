"""A dask cluster for one command: where MPM ensemble members and sweep runs go.

:func:`dask_client` connects to an existing scheduler, or starts a LocalCluster of one-thread
worker processes on this machine and shuts it down at the end: the client first, then the
workers, then the scheduler, each with a timeout. Ctrl-C is this process's to handle: the local
workers ignore it (the terminal sends it to them too, and a worker interrupted inside the
numba kernel dies with a SystemError), and the end of the command closes them. What the
distributed loggers say while the cluster shuts down (a heartbeat that met a closed scheduler,
comms closed under a worker) is kept out of stderr: it is the shutdown, not an error of the run.
Nor does a local worker log a task that failed ("Compute Failed" and its traceback): the task's
exception comes back to this process, which reports it as every command does (one line for bad
input or a full disk; an internal error's traceback in its log). A scheduler address that
answers nothing is bad input naming ``--scheduler``.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from spinsail.core.errors import InputError

# Each worker runs one MPM run at a time on one thread: numba's own threads and BLAS threads
# would otherwise oversubscribe the cores that the other workers are using.
WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "MKL_NUM_THREADS": "1"}
# How long each step of the shutdown may take [s] before it is cut short.
CLOSE_TIMEOUT_S = 30.0
# A heartbeat that failed is retried by the worker; a scheduler that is really gone fails the tasks.
HEARTBEAT_FAILURE = "Failed to communicate with scheduler during heartbeat"
# What a worker logs of a task that raised: the exception reaches the client, which reports it.
TASK_FAILURE = "Compute Failed"
# How long connecting to an existing scheduler may take [s] before its address is refused.
CONNECT_TIMEOUT_S = 20.0


class TaskFailed(Exception):
    """A task's error as its worker sends it back: the error's type and message in words, which always pickle."""


def sendable(exc: BaseException, label: str = "") -> BaseException:
    """``exc`` as a worker can send it back to the client: itself when it pickles, else a
    :class:`TaskFailed` with its type and message (after ``label``).

    A MemoryError is always replaced: its traceback holds the frames, and their arrays, that
    filled the memory, and sending them needs more. An exception that does not pickle would
    never reach the client, which would then wait for the task for ever.
    """
    import pickle

    if not isinstance(exc, MemoryError):
        try:
            pickle.dumps(exc)
            return exc
        except Exception:  # noqa: BLE001 (whatever pickling raises, the words still go back)
            pass
    words = str(exc) or ("out of memory" if isinstance(exc, MemoryError) else "no message")
    return TaskFailed(f"{label}: " * bool(label) + f"{type(exc).__name__}: {words}")


def local_cluster(n_workers: int | None):
    """A LocalCluster of one-thread worker processes; n_workers None: one per core.

    The dashboard goes on a free port (":0"): a fixed one clashes with other clusters on the machine.
    """
    from dask.distributed import LocalCluster

    n = n_workers or os.cpu_count() or 1
    return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                        env=WORKER_ENV, silence_logs=logging.ERROR)


class _WorkerQuiet(logging.Filter):
    """Drops a worker's log records once it is shutting down, its heartbeat failures and its failed tasks."""

    def __init__(self, worker):
        super().__init__()
        self.worker = worker

    def filter(self, record: logging.LogRecord) -> bool:
        from distributed.core import Status

        running = self.worker.status in (Status.running, Status.paused, Status.init)
        return running and not record.getMessage().startswith((HEARTBEAT_FAILURE, TASK_FAILURE))


def _worker_plugin():
    """The plugin that sets up each local worker (restarted ones too): Ctrl-C ignored, its logs quiet."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class LocalWorkerSetup(WorkerPlugin):
        name = "spinsail-local-worker"

        def setup(self, worker) -> None:
            from spinsail.core.interrupt import ignore_sigint

            ignore_sigint()
            quiet = _WorkerQuiet(worker)
            for handler in logging.getLogger("distributed").handlers:
                handler.addFilter(quiet)

    return LocalWorkerSetup()


@contextmanager
def _distributed_logs_silenced() -> Iterator[None]:
    """Nothing from the distributed loggers of this process (scheduler, nannies, client) while inside."""
    root = logging.getLogger("distributed")
    level = root.level
    root.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        root.setLevel(level)


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Ctrl-C is ignored while inside (in the main thread), and by every process started inside for good.

    An ignored signal stays ignored across exec and Python keeps it so: the worker processes
    the cluster spawns would otherwise die of a Ctrl-C while they import (before any handler of
    theirs is set), tracebacks and all. The price: a Ctrl-C while the cluster starts is lost.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def close_quietly(client=None, cluster=None) -> None:
    """Close ``client``, then ``cluster`` (its workers first, then its scheduler), with timeouts, logs silenced.

    A second Ctrl-C while this runs is ignored: cut short, the shutdown would leave the cluster to
    distributed's exit handler, which reports it with a traceback.
    """
    with _sigint_ignored(), _distributed_logs_silenced():
        try:
            if client is not None:
                client.close(timeout=CLOSE_TIMEOUT_S)
        finally:
            if cluster is not None:
                cluster.close(timeout=CLOSE_TIMEOUT_S)


@contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None) -> Iterator:
    """A dask Client for this command: to ``scheduler`` (tcp://HOST:PORT) if given, else to a LocalCluster
    of ``workers`` one-thread processes (None: one per core) started here and shut down on exit."""
    from dask.distributed import Client

    if scheduler is not None:
        try:
            with _distributed_logs_silenced():
                client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, ValueError, TypeError) as exc:
            raise InputError(f"--scheduler {scheduler}: no dask scheduler answers there ({exc}); give the address "
                             "of a running one (tcp://HOST:PORT), or leave --scheduler out to run here") from None
        try:
            yield client
        finally:
            close_quietly(client)
        return
    cluster = client = None
    try:
        with _sigint_ignored():
            cluster = local_cluster(workers)
        client = Client(cluster)
        client.register_plugin(_worker_plugin())
        yield client
    finally:
        close_quietly(client, cluster)
