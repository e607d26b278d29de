"""The peaks stage of a campaign: ranked peaks of a spectrum (JSON and CSV), matrix-pencil modes if asked."""

from __future__ import annotations

from pathlib import Path

from spinsail.pipeline.analysis import chain


def peaks(spectrum: Path, dest: Path, modal_window: Path | None) -> None:
    """The peaks of ``spectrum`` into ``dest`` (JSON) and beside it as CSV; with ``modal_window`` its modes too."""
    table, doc = chain.pick_peaks(spectrum, dest, modal_window=modal_window)
    chain.write_peaks(table, doc, dest.with_suffix(".csv"))
