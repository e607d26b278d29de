"""The ensemble stage of a campaign: each mode's spread across an event's MPM members.

It imports the ensemble's table module only, not the MPM: a change to the MPM's code reruns the
members (whose runs then change this stage's inputs), not this stage by itself.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from spinsail.pipeline.analysis import chain
from spinsail.pipeline.campaign.ensemble_table import EnsembleSpec, ensemble_stats, write_ensemble


def ensemble_table(event: str, member_peaks: Sequence[Path], modes: dict[str, float], tolerance: float,
                   spec: EnsembleSpec, dest: Path, reference_peaks: Path | None = None) -> None:
    """The ensemble table of ``event`` from its members' peaks files (and member 0's at the members'
    stiffness, ``reference_peaks``), into ``dest``."""
    read = [chain.read_peaks(path) for path in member_peaks]
    ref = None
    if reference_peaks is not None:
        frame, meta = chain.read_peaks(reference_peaks)
        ref = (frame, float(meta["spin_rate_hz"]))
    frame = ensemble_stats(event, [f for f, _ in read], [float(d["spin_rate_hz"]) for _, d in read], modes,
                           tolerance, ref)
    write_ensemble(frame, dest, spec)
