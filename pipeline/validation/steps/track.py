"""The tracking stage of a campaign: one telemetry source's modes followed through its whole record."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from spinsail.pipeline.compare import track


def track_source(telemetry: Path, dests: list[Path], config: Path, params: dict[str, Any]) -> None:
    """Track ``telemetry`` from the FMM modes of ``config``; write (tracks Parquet, change CSV, figure PNG) to ``dests``."""
    track.write_tracks(track.track(telemetry, config=config, **params), *dests)
