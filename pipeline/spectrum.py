"""Spectra of transverse rates: FFT amplitude spectrum (tapered, zero-padded) and Welch PSD.

Pure functions of arrays and floats. The amplitude spectrum is scaled so that a
steady sinusoid of amplitude A [rad/s] shows a peak of height A at its frequency
(bin-centred): ``amplitude = 2 |rfft(w x)| / sum(w)``. Frequencies are in Hz; the
caller normalises by the spin rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft
import scipy.signal

from ingest.errors import InputError

TAPERS = ("hann", "boxcar", "hamming", "blackman")
# Half-width of each taper's main lobe in bins of 1/T: two peaks closer than this merge.
MAIN_LOBE_HALF_WIDTH = {"hann": 2.0, "boxcar": 1.0, "hamming": 2.0, "blackman": 3.0}
DEFAULT_PAD = 2  # zero padding factor: the FFT length is at least pad * N
DEFAULT_WELCH_SEGMENT_FRACTION = 0.25


@dataclass(frozen=True)
class SpectrumInfo:
    n_samples: int
    duration_s: float  # T = n * dt
    resolution_hz: float  # 1 / T
    bin_hz: float  # FFT bin spacing after zero padding (or of a Welch segment)
    n_fft: int
    taper: str
    method: str  # "fft" | "welch"
    segment_s: float  # Welch segment length (= T for fft)
    quantity: str  # "amplitude" [rate unit] | "psd" [rate unit^2 / Hz]
    noise_spread_s: float  # rms time spread of the taper weighted by w^2 (sets noise's effect on peak positions)


def required_duration_s(resolution_hz: float, taper: str = "hann") -> float:
    """Shortest record that separates two peaks ``resolution_hz`` apart with ``taper``."""
    return MAIN_LOBE_HALF_WIDTH[taper] / resolution_hz


def check_resolution(duration_s: float, resolution_hz: float | None, taper: str, what: str = "window") -> None:
    """Refuse a record too short to give the asked resolution; say how long it must be."""
    if resolution_hz is None:
        return
    if resolution_hz <= 0:
        raise InputError(f"--resolution {resolution_hz:g} Hz: give a positive frequency resolution")
    need = required_duration_s(resolution_hz, taper)
    if duration_s < need * (1.0 - 1e-9):
        raise InputError(
            f"{what} is {duration_s:g} s long, too short to resolve {resolution_hz:g} Hz with a {taper} taper: "
            f"it needs at least {need:g} s ({MAIN_LOBE_HALF_WIDTH[taper]:g} / resolution); "
            "take a longer window or ask for a coarser --resolution"
        )


def taper_spread_s(w: np.ndarray, dt: float) -> float:
    """sqrt(sum w^2 (t - t_c)^2 / sum w^2) [s] for taper w sampled every dt.

    A smooth taper of more than 2^16 samples is summed over an even stride (a Riemann
    sum of a smooth integrand: relative error below 1e-8).
    """
    stride = max(1, w.size >> 16)
    n = np.arange(0, w.size, stride) - 0.5 * (w.size - 1)
    w2 = w[::stride] ** 2
    return dt * math.sqrt(float(np.dot(w2, n * n)) / float(np.sum(w2)))


def _taper(name: str, n: int) -> np.ndarray:
    """Periodic (DFT-even) taper of n samples."""
    if name not in TAPERS:
        raise InputError(f"taper {name!r}: choose one of {', '.join(TAPERS)}")
    if name == "hann":  # = scipy.signal.get_window("hann", n), in place and six times faster for 10^7 samples
        w = np.arange(n, dtype=np.float64)
        w *= 2.0 * math.pi / n
        np.cos(w, out=w)
        w *= -0.5
        w += 0.5
        return w
    return scipy.signal.get_window(name, n, fftbins=True)


def amplitude_spectrum(x: np.ndarray, dt: float, taper: str = "hann", pad: float = DEFAULT_PAD
                       ) -> tuple[np.ndarray, np.ndarray, SpectrumInfo]:
    """One-sided complex spectrum of x sampled every dt [s]: (f [Hz], X, info).

    ``|X|`` is the amplitude spectrum [unit of x]; ``arg X`` the phase [rad] with the time
    origin at the first sample.
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.size
    if n < 8:
        raise InputError(f"{n} samples: a spectrum needs at least 8")
    if pad < 1:
        raise InputError(f"--pad {pad:g}: the zero padding factor must be at least 1")
    w = _taper(taper, n)
    n_fft = scipy.fft.next_fast_len(int(math.ceil(pad * n)), real=True)
    w_sum = float(np.sum(w))
    spread = taper_spread_s(w, dt)
    w *= x
    # numpy's pocketfft: for a padded 2 x 10^7 transform it ran as fast as scipy.fft's best, with less spread.
    spec = np.fft.rfft(w, n_fft)
    spec *= 2.0 / w_sum
    spec[0] *= 0.5
    f = np.arange(spec.size) * (1.0 / (n_fft * dt))
    info = SpectrumInfo(n, n * dt, 1.0 / (n * dt), 1.0 / (n_fft * dt), n_fft, taper, "fft", n * dt, "amplitude",
                        spread)
    return f, spec, info


def welch_psd(x: np.ndarray, dt: float, segment_s: float | None = None, taper: str = "hann",
              overlap: float = 0.5) -> tuple[np.ndarray, np.ndarray, SpectrumInfo]:
    """One-sided Welch PSD of x: (f [Hz], psd [unit^2/Hz], info); segments of segment_s [s], overlap fraction."""
    x = np.asarray(x, dtype=np.float64)
    n = x.size
    if segment_s is None:
        segment_s = DEFAULT_WELCH_SEGMENT_FRACTION * n * dt
    nper = int(round(segment_s / dt))
    if nper < 8 or nper > n:
        raise InputError(f"Welch segment of {segment_s:g} s: give between {8 * dt:g} and {n * dt:g} s")
    if not 0 <= overlap < 1:
        raise InputError(f"overlap {overlap:g}: give a fraction in [0, 1)")
    w = _taper(taper, nper)
    f, psd = scipy.signal.welch(x, fs=1.0 / dt, window=taper, nperseg=nper, noverlap=int(overlap * nper),
                                detrend=False, scaling="density")
    info = SpectrumInfo(n, n * dt, 1.0 / (nper * dt), 1.0 / (nper * dt), nper, taper, "welch", nper * dt, "psd",
                        taper_spread_s(w, dt))
    return f, psd, info
