"""The frequency band the spectra and spectrograms show, chosen from the model's modes.

Kept apart from :mod:`spinsail.pipeline.report.figures` (matplotlib) so that the report's
captions can name the band without importing a plotting library.
"""

from __future__ import annotations

from collections.abc import Mapping

# The band runs from 0 to this multiple of the highest FMM mode, so that the highest mode and
# a peak somewhat above it stay inside, and the modes fill most of the axis.
BAND_OVER_HIGHEST_MODE = 1.5
# Without modes to choose from, the band in multiples of the spin rate.
DEFAULT_BAND_F_NORM = 3.0


def band_f_norm(modes_f_norm: Mapping[str, float]) -> float:
    """Upper end of the band [f / f_spin]: ``BAND_OVER_HIGHEST_MODE`` times the highest finite, positive mode."""
    finite = [float(v) for v in modes_f_norm.values() if v is not None and 0 < float(v) < float("inf")]
    return BAND_OVER_HIGHEST_MODE * max(finite) if finite else DEFAULT_BAND_F_NORM


def band_words() -> str:
    """The band in words, for captions."""
    return f"0 to {BAND_OVER_HIGHEST_MODE:g} times the highest FMM mode"
