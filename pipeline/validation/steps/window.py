"""The window stage of a campaign's telemetry: an event's window cut from its telemetry."""

from __future__ import annotations

from pathlib import Path

from spinsail.pipeline.analysis import chain
from spinsail.pipeline.analysis.events import Event


def event_window(telemetry: Path, dest: Path, event: Event, max_gap_s: float, max_missing: float,
                 catalogue: Path) -> None:
    """The window of ``event`` (as the campaign file ``catalogue`` gives it) cut from ``telemetry`` into ``dest``."""
    chain.cut_window(telemetry, dest, event=event, max_gap_s=max_gap_s, max_missing=max_missing,
                     catalogue=str(catalogue))
