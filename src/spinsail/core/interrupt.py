"""Ctrl-C as a request to stop, for code that must not be interrupted mid-call.

A SIGINT that arrives while compiled code (the MPM's numba kernel) runs is raised as a
KeyboardInterrupt when that call returns to Python, which numba reports as a SystemError
("returned a result with an exception set") instead. Inside :func:`sigint_as_request`
Ctrl-C only sets a flag, which the caller polls between calls and stops at.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager


def _never() -> bool:
    return False


@contextmanager
def sigint_as_request() -> Iterator[Callable[[], bool]]:
    """While inside, Ctrl-C sets a flag instead of raising; yields a callable that tells whether it was pressed.

    Signals can be caught only in the main thread (a dask worker runs its tasks in others),
    and an ignored SIGINT (a background job, a dask worker of a local cluster) stays ignored:
    in both cases the callable always answers False. The previous handler is restored on exit.
    """
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        yield _never
        return
    pressed = threading.Event()

    def on_sigint(signum, frame) -> None:
        pressed.set()

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        yield pressed.is_set
    finally:
        signal.signal(signal.SIGINT, previous)


def ignore_sigint() -> None:
    """Ignore Ctrl-C in this process from now on (worker processes: the parent that started them handles it).

    Does nothing outside the main thread, where a handler cannot be set.
    """
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
