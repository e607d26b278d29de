"""What a running stage reports of its progress, sent to the runner's display wherever it runs.

In this process the message goes to the display directly; on a dask worker it goes as an event of
topic :data:`TOPIC`, which the driver subscribes to (:mod:`spinsail.pipeline.orchestration.progress`).
This module is the sending side only: a stage that reports imports it, and its code hash then
covers these few lines, not the display.
"""

from __future__ import annotations

import contextvars
import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

TOPIC = "spinsail-progress"
# At most one message a second from each stage: one per sample would flood the scheduler, and
# a person reads no faster.
SEND_PERIOD_S = 1.0
_label: contextvars.ContextVar[str] = contextvars.ContextVar("spinsail_stage_label", default="")
SINKS: list[Callable[[dict], None]] = []  # the driver's display, while stages run in this process


@contextmanager
def running(label: str) -> Iterator[None]:
    """Inside: the stage named ``label`` runs (in this thread), and its reports carry that name."""
    token = _label.set(label)
    try:
        yield
    finally:
        _label.reset(token)


def _send(message: dict) -> None:
    if SINKS:
        SINKS[-1](message)
        return
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        return  # not run by a runner: nobody to tell
    worker.log_event(TOPIC, message)


def sample_reporter(total_s: float) -> Callable[[float], None]:
    """An ``on_sample(t)`` that reports the running stage's simulated time t of ``total_s`` [s]."""
    label = _label.get()
    last = [-math.inf]

    def on_sample(t_s: float) -> None:
        now = time.monotonic()
        if now - last[0] >= SEND_PERIOD_S or t_s >= total_s:
            last[0] = now
            _send({"label": label, "t_s": float(t_s), "total_s": float(total_s)})

    return on_sample


def line_reporter() -> Callable[[str], None]:
    """A ``report(line)`` that passes the running stage's lines (an MPM run's header) to the driver."""
    label = _label.get()
    return lambda line: _send({"label": label, "line": str(line)})


