"""The catalogue of a campaign run's products: where each one goes under the output folder.

Every path a campaign's stages write, and the report and ``spinsail report`` read, is named here
and only here; the stages name products through these functions, not by writing paths. (Each
product's format, reader and writer are still the modules that make it: ``spinsail.core.products``,
``chain``, ``tables``, ``verdict``, ``ensemble_table``.)
"""

from __future__ import annotations

from pathlib import Path

from spinsail.core.telemetry import read_metadata
from spinsail.ingest.raw_to_canonical import quarantine_path
from spinsail.pipeline.campaign.campaign import Campaign, CampaignEvent
from spinsail.pipeline.campaign.ensemble import REFERENCE, member_path
from spinsail.pipeline.campaign.event_products import EventProducts


def detected_path(out: Path, source: str) -> Path:
    """The catalogue of the events detected in telemetry source ``source``."""
    return out / "tables" / f"events_detected_{source}.toml"


def fmm_table_path(out: Path) -> Path:
    """The published FMM table reproduced (CSV; its Markdown beside it)."""
    return out / "tables" / "table2_fmm.csv"


def fmm_diagram_path(out: Path) -> Path:
    return out / "figures" / "fmm_mode_diagram.png"


def fmm_sweep_path(out: Path) -> Path:
    """The FMM modes against I2/I1 that the diagram draws (CSV)."""
    return out / "tables" / "fmm_sweep.csv"


def track_paths(out: Path, source: str) -> tuple[Path, Path, Path]:
    """The mode tracks of telemetry source ``source``: (tracks Parquet, change-point CSV, figure PNG)."""
    from spinsail.pipeline.compare.track import product_paths

    return product_paths(out / "tracks", source)


def report_path(out: Path) -> Path:
    return out / "report.html"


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
