"""Progress of a campaign's running stages, from wherever they run, shown by the driver.

A stage's function reports through :mod:`spinsail.pipeline.orchestration.reporting` (the sending
side, which the stage's code hash includes; this module, the driver's side, it does not). What it
reports reaches the driver's :class:`Display`: directly when the stage runs in this process, as
dask events when it runs on a worker. The display shows one bar per running member in a terminal,
and plain lines otherwise (CI logs).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

from spinsail.pipeline.orchestration import reporting

# Plain lines: one each time a member passes another tenth of its simulated span.
LINE_STEP_PCT = 10.0


@contextmanager
def in_process(display: Display) -> Iterator[None]:
    """Inside: stages run in this process and report to ``display`` directly."""
    reporting.SINKS.append(display.receive)
    try:
        yield
    finally:
        reporting.SINKS.remove(display.receive)


@contextmanager
def from_workers(client, display: Display) -> Iterator[None]:
    """Inside: what stages report on ``client``'s workers reaches ``display`` (dask events)."""
    client.subscribe_topic(reporting.TOPIC, lambda event: display.receive(event[1]))
    try:
        yield
    finally:
        try:
            client.unsubscribe_topic(reporting.TOPIC)
        except Exception:  # noqa: BLE001 - a client already closing has no topics left to drop
            pass


def eta_text(seconds: float) -> str:
    """``1 h 02 min``, ``3 min 20 s``, ``45 s``; ``?`` before any rate is known."""
    if not math.isfinite(seconds):
        return "?"
    seconds = max(0.0, seconds)
    if seconds >= 3600:
        return f"{int(seconds // 3600)} h {int(seconds % 3600 // 60):02d} min"
    if seconds >= 60:
        return f"{int(seconds // 60)} min {int(seconds % 60):02d} s"
    return f"{seconds:.0f} s"


def eta_s(t_s: float, total_s: float, wall_s: float, t0_s: float) -> float:
    """Wall seconds left at the rate seen since the first report (simulated t0_s, wall_s ago)."""
    rate = (t_s - t0_s) / wall_s if wall_s > 0 else 0.0
    return (total_s - t_s) / rate if rate > 0 else math.inf


@dataclass
class _Member:
    total_s: float
    t0_s: float
    wall0: float = field(default_factory=time.monotonic)
    next_pct: float = LINE_STEP_PCT
    bar: object = None
    last_s: float = 0.0


class Display:
    """What the driver shows of the running stages' progress: a tqdm bar per running member
    (``bars``), else a plain line through ``report`` at every tenth of its span, with percent and ETA."""

    def __init__(self, report: Callable[[str], None], bars: bool = False):
        self.report = report
        self.bars = bars
        self.members: dict[str, _Member] = {}
        self.done: set[str] = set()  # a worker's last reports may arrive after its stage's result
        self.lock = threading.RLock()

    def __enter__(self) -> Display:
        return self

    def __exit__(self, *exc) -> None:
        for label in list(self.members):
            self.finished(label)

    def say(self, line: str) -> None:
        """One line of the runner's, above the bars when there are any (they are drawn again below it)."""
        with self.lock:
            if any(m.bar is not None for m in self.members.values()):
                from tqdm import tqdm

                with tqdm.external_write_mode():
                    self.report(line)
            else:
                self.report(line)

    def receive(self, message: dict) -> None:
        """One report of a running stage: a line of text, or its simulated time of its span."""
        with self.lock:
            label = str(message.get("label", ""))
            if label in self.done:
                return
            if "line" in message:
                if not self.bars:
                    self.report(f"    {label}: {message['line']}")
                return
            t_s, total_s = float(message["t_s"]), float(message["total_s"])
            member = self.members.get(label)
            if member is None:
                member = self.members[label] = _Member(total_s, t_s)
                if self.bars:
                    from tqdm import tqdm

                    member.bar = tqdm(total=total_s, desc=label, unit="sim s", dynamic_ncols=True, leave=False,
                                      position=len(self.members) - 1,
                                      bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} s sim "
                                                 "[{elapsed}<{remaining}]")
            if member.bar is not None:
                member.bar.update(t_s - member.last_s)
            member.last_s = t_s
            pct = 100.0 * t_s / total_s if total_s > 0 else 100.0
            if member.bar is None and pct >= member.next_pct:
                member.next_pct = (pct // LINE_STEP_PCT + 1) * LINE_STEP_PCT
                eta = eta_s(t_s, total_s, time.monotonic() - member.wall0, member.t0_s)
                self.report(f"    {label}: {pct:.0f} % ({t_s:.0f} of {total_s:g} s simulated), "
                            f"ETA {eta_text(eta)}")

    def finished(self, label: str) -> None:
        """The stage ``label`` is done: its bar goes."""
        with self.lock:
            self.done.add(label)
            member = self.members.pop(label, None)
            if member is not None and member.bar is not None:
                member.bar.close()
