"""The reference paper's published values (docs/model.md section 4), for comparison only.

Mori et al., "Attitude Control Dynamics of Spinning Solar Sail IKAROS Considering
Thruster Plume", Tables 2-4. Table 4's normalised values are printed a factor of ten
too small together with the spin rate ("0.247Hz"); the corrected values are kept
here, as docs/model.md section 4 derives them (0.0488 / 0.0247 = 1.98 and so on).
"First" and "second" peak are ranked by height, not by frequency.
"""

from __future__ import annotations

from dataclasses import dataclass

from spinsail.sim.fmm import MODE_NAMES, TABLE2_PRINTED

# Table 2's row for IKAROS (I2/I1 = 0.78), the FMM values the paper quotes beside Tables 3 and 4.
TABLE2_IKAROS = {name: float(v) for name, v in zip(MODE_NAMES, dict(TABLE2_PRINTED)["0.78"])}


@dataclass(frozen=True)
class PublishedPeak:
    source: str  # "flight" or "mpm" (the paper's two spectra)
    rank: int  # by peak height, 1 = highest
    f_hz: float
    f_norm: float  # f / spin rate, as printed (Table 4 corrected)
    mode: str  # the FMM mode the paper attributes it to


@dataclass(frozen=True)
class PublishedEvent:
    name: str
    table: str
    spin_rate_hz: float
    peaks: tuple[PublishedPeak, ...]
    fmm: dict  # mode -> normalised value the paper quotes for this event

    def peak(self, source: str, mode: str) -> PublishedPeak | None:
        """The paper's peak of ``source`` ("flight" or "mpm") that it attributes to ``mode``."""
        for p in self.peaks:
            if p.source == source and p.mode == mode:
                return p
        return None


DEPLOYMENT = PublishedEvent(
    name="deployment",
    table="Table 3",
    spin_rate_hz=0.0417,
    peaks=(
        PublishedPeak("flight", 1, 0.0371, 0.890, "B0"),
        PublishedPeak("mpm", 1, 0.0366, 0.878, "B0"),
    ),
    fmm={"B0": 0.884},
)

REORIENTATION = PublishedEvent(
    name="reorientation",
    table="Table 4",
    spin_rate_hz=0.0247,  # printed "0.247Hz": a factor of ten off (docs/model.md section 4)
    peaks=(
        PublishedPeak("flight", 1, 0.0488, 1.98, "B2"),
        PublishedPeak("flight", 2, 0.0391, 1.58, "B1"),
        PublishedPeak("mpm", 1, 0.0371, 1.50, "B1"),
        PublishedPeak("mpm", 2, 0.0469, 1.90, "B2"),
    ),
    fmm={"B2": 1.99, "B1": 1.50},
)

EVENTS = {e.name: e for e in (DEPLOYMENT, REORIENTATION)}
