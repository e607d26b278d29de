"""The figure stages of a campaign: an event's body rates and spectra, and the MPM sail mesh.

Matplotlib's state is per process and not safe across threads, and a dask worker given with
``--scheduler`` may run several stages at once on threads: so figures are drawn one at a time
in each process.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from pathlib import Path

from spinsail.pipeline.report import figures

DRAWING = threading.Lock()  # one figure at a time in this process


def event_figures(title: str, telemetry: Sequence[Path], spectrum_files: Sequence[Path], modes: dict[str, float],
                  rates_png: Path, spectra_png: Path, spectrogram_png: Path, event_t_s: Sequence[float | None],
                  peak_files: Sequence[Path], member_spectra: Sequence[Path],
                  rate_unit: str = figures.DEFAULT_RATE_UNIT) -> None:
    """:func:`spinsail.pipeline.report.figures.event_figures`, one drawing at a time."""
    with DRAWING:
        figures.event_figures(title, telemetry, spectrum_files, modes, rates_png, spectra_png, event_t_s,
                              spectrogram_png=spectrogram_png, peak_files=peak_files, member_spectra=member_spectra,
                              rate_unit=rate_unit)


def mesh_figure(snapshots: Path, dest: Path, title: str) -> None:
    """:func:`spinsail.pipeline.report.figures.mesh_figure`, one drawing at a time."""
    with DRAWING:
        figures.mesh_figure(snapshots, dest, title)
