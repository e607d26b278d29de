"""The record of one event's products: the paths the runner writes and the report reads.

Where each path is is the catalogue's (:mod:`spinsail.pipeline.campaign.catalog`). Both the runner
of campaigns (``spinsail.pipeline.validation.validate``) and the report import this module; it
imports neither.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from spinsail.pipeline.campaign.campaign import CampaignEvent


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
