"""The event-detection stage of a campaign: the events found in one telemetry file, as a catalogue."""

from __future__ import annotations

from pathlib import Path

from spinsail.core.atomic import write_text
from spinsail.core.telemetry import read_telemetry
from spinsail.pipeline.analysis import events


def detected_events(telemetry: Path) -> tuple[list[events.Event], dict]:
    """(the events detection finds in ``telemetry``, its metadata); writes nothing."""
    frame, meta = read_telemetry(telemetry)
    flags = [c for c in frame.columns if "thruster" in c]
    t = frame["t"].to_numpy()
    found = events.detect_events(t, frame["wx"].to_numpy(), frame["wy"].to_numpy(), frame["wz"].to_numpy(),
                                 float(meta["sample_period_s"]), frame[flags[0]].to_numpy() if flags else None,
                                 events.DEFAULT_HALF_WINDOW_S)
    return events.candidates_to_events(found, float(t[-1]), meta.get("raw_file"), meta.get("epoch_utc")), meta


def detect(telemetry: Path, dest: Path) -> None:
    """Write the catalogue of the events detected in ``telemetry`` to ``dest``."""
    catalogue, meta = detected_events(telemetry)
    header = (f"Events detected in {telemetry.name} (source {meta['source']}).\n"
              "Window: start offset from the event [s] and duration [s].")
    write_text(dest, events.render_catalogue(catalogue, header))


def read_detected(catalogue: Path) -> list[events.Event]:
    """The events of a catalogue that :func:`detect` wrote (none when it found none)."""
    return events.load_catalogue(catalogue) if "[[event]]" in catalogue.read_text(encoding="utf-8") else []
