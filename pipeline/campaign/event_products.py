"""Where a campaign's products of one event go: the paths the runner writes and the report reads.

Both the runner (``spinsail.pipeline.validation.validate``) and the report import this module; it
imports neither.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from spinsail.ingest.canonical import read_metadata
from spinsail.pipeline.campaign.campaign import Campaign, CampaignEvent
from spinsail.pipeline.campaign.ensemble import REFERENCE, member_path


@dataclass
class EventProducts:
    event: CampaignEvent
    telemetry: Path
    window: Path
    spectrum: Path
    peaks: Path
    mpm: Path | None = None
    mpm_window: Path | None = None
    mpm_spectrum: Path | None = None
    mpm_peaks: Path | None = None
    ensemble: Path | None = None  # each mode's spread across the MPM ensemble
    table: Path | None = None
    verdict: Path | None = None
    figures: list[Path] = field(default_factory=list)


def event_products(c: Campaign, e: CampaignEvent, out: Path, telemetry: Path, source: str | None = None
                   ) -> EventProducts:
    """Where the products of one event go (the telemetry's source names its files; default: from its metadata)."""
    source = source if source is not None else read_metadata(telemetry)["source"]
    stem = f"{source}_{e.name}"
    p = EventProducts(e, telemetry, out / "windows" / f"{stem}.parquet", out / "spectra" / f"{stem}.parquet",
                      out / "tables" / f"peaks_{stem}.json", table=out / "tables" / f"{e.table}.csv",
                      verdict=out / "tables" / f"verdict_{e.name}.csv")
    p.figures = [out / "figures" / f"rates_{e.name}.png", out / "figures" / f"spectra_{e.name}.png",
                 out / "figures" / f"spectrogram_{e.name}.png"]
    if e.mpm is not None:
        p.mpm = out / "mpm" / f"{e.name}.parquet"
        p.mpm_window = out / "windows" / f"mpm_{e.name}.parquet"
        p.mpm_spectrum = out / "spectra" / f"mpm_{e.name}.parquet"
        p.mpm_peaks = out / "tables" / f"peaks_mpm_{e.name}.json"
        p.ensemble = out / "tables" / f"ensemble_{e.name}.csv"
        p.figures.append(out / "figures" / f"sail_mesh_{e.name}.png")
    return p


def member_files(out: Path, p: EventProducts, k: int) -> tuple[Path, Path, Path, Path]:
    """(MPM run, window, spectrum, peaks JSON) of MPM ensemble member ``k`` of an event (member 0: the event's own;
    ``ensemble.REFERENCE``: member 0 at the members' stiffness)."""
    run = member_path(p.mpm, k)
    if k == 0:
        return run, p.mpm_window, p.mpm_spectrum, p.mpm_peaks
    stem = f"mpm_{p.event.name}." + ("reference" if k == REFERENCE else f"member{k:02d}")
    return (run, out / "windows" / f"{stem}.parquet", out / "spectra" / f"{stem}.parquet",
            out / "tables" / f"peaks_{stem}.json")


def telemetry_path(c: Campaign, name: str, out: Path) -> Path:
    """The canonical telemetry of source ``name``: the user's canonical file, or the ingested one in ``out``."""
    src = c.telemetry[name]
    return src.canonical if src.canonical is not None else out / "telemetry" / f"{name}.parquet"
