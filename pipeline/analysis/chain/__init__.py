"""The analysis chain as library functions: window -> spectrum -> peaks, one module a stage
(:mod:`.window`, :mod:`.spectrum`, :mod:`.peaks`; :mod:`.inputs` for what the in-memory forms
take besides the data). The names below are the chain's: import them from here.

Each stage has an in-memory form (``*_product``: frames and metadata in, a frame and
its metadata out), and the spectrum and peaks an array form besides (:func:`spectrum`,
:func:`peaks`: arrays or DataFrames in, a :class:`~spinsail.pipeline.analysis.results.Spectrum`
or :class:`~spinsail.pipeline.analysis.results.Peaks` out, numpy arrays with their units). The
file forms (``cut_window``, ``take_spectrum``, ``pick_peaks``: paths in, the product written,
the same result returned) are thin wrappers over them. The CLI,
the campaign runner and the sweep workers all call these, so a window, a spectrum or
a peaks table means the same thing wherever it is made.

Products and their readers:

- window (Parquet, :data:`spinsail.core.schemas.WINDOW_COLUMNS`): :func:`read_window`;
- spectrum (Parquet, :func:`spinsail.core.schemas.spectrum_columns`): :func:`read_spectrum`;
- peaks (JSON, or CSV for people; columns :data:`spinsail.core.schemas.PEAK_COLUMNS`):
  :func:`write_peaks`, :func:`read_peaks`.
"""

from __future__ import annotations

from spinsail.pipeline.analysis.chain.inputs import PEAK_OPTIONS, SPECTRUM_OPTIONS, WINDOW_OPTIONS, instant_s, span_s
from spinsail.pipeline.analysis.chain.peaks import (DEFAULT_F_MIN_BINS, PeakParams, modal_estimates, peak_table, peaks,
                                                    peaks_product, pick_peaks, read_peaks, record_gaps,
                                                    start_sensitivity, write_peaks)
from spinsail.pipeline.analysis.chain.spectrum import (METHODS, SpectrumParams, read_spectrum, spectrum,
                                                       spectrum_product, take_spectrum)
from spinsail.pipeline.analysis.chain.window import WindowParams, cut_window, event_span, read_window, window_product


__all__ = ["DEFAULT_F_MIN_BINS", "METHODS", "PEAK_OPTIONS", "SPECTRUM_OPTIONS", "WINDOW_OPTIONS", "PeakParams",
           "SpectrumParams", "WindowParams", "cut_window", "event_span", "instant_s", "modal_estimates", "peak_table",
           "peaks", "peaks_product", "pick_peaks", "read_peaks", "read_spectrum", "read_window", "record_gaps",
           "span_s", "spectrum", "spectrum_product", "start_sensitivity", "take_spectrum", "window_product",
           "write_peaks"]
