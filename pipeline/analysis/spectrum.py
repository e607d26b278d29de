"""Spectra of transverse rates: FFT amplitude spectrum (tapered, zero-padded) and Welch PSD.

Pure functions of arrays and floats. The amplitude spectrum is scaled so that a
steady sinusoid of amplitude A [rad/s] shows a peak of height A at its frequency
(bin-centred): ``amplitude = 2 |rfft(w x)| / sum(w)``. Frequencies are in Hz; the
caller normalises by the spin rate.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numba as nb
import numpy as np
import scipy.fft
import scipy.signal

from spinsail.core.errors import InputError

# Every taper offered is a cosine sum, w[n] = sum_j (-1)^j a_j cos(2 pi j n / N) (periodic, DFT-even;
# the coefficients are scipy.signal.get_window's), so it can be applied in the frequency domain.
COSINE_TAPERS = {"hann": (0.5, 0.5), "boxcar": (1.0,), "hamming": (0.54, 0.46), "blackman": (0.42, 0.5, 0.08)}
TAPERS = tuple(COSINE_TAPERS)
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
        raise InputError(f"--resolution-hz {resolution_hz:g} Hz: give a positive frequency resolution")
    need = required_duration_s(resolution_hz, taper)
    if duration_s < need * (1.0 - 1e-9):
        raise InputError(
            f"{what} is {duration_s:g} s long, too short to resolve {resolution_hz:g} Hz with a {taper} taper: "
            f"it needs at least {need:g} s ({MAIN_LOBE_HALF_WIDTH[taper]:g} / resolution); "
            "take a longer window or ask for a coarser resolution_hz (--resolution-hz)"
        )


def _coefficients(name: str) -> tuple[float, ...]:
    if name not in COSINE_TAPERS:
        raise InputError(f"taper {name!r}: choose one of {', '.join(TAPERS)}")
    return COSINE_TAPERS[name]


def taper_at(name: str, n: int, idx: np.ndarray) -> np.ndarray:
    """The periodic taper of n samples, at sample indices idx."""
    phase = (2.0 * math.pi / n) * np.asarray(idx, dtype=np.float64)
    w = np.zeros(phase.shape)
    for j, a in enumerate(_coefficients(name)):
        w += (-1) ** j * a * np.cos(j * phase)
    return w


def taper_spread_s(name: str, n: int, dt: float) -> float:
    """sqrt(sum w^2 (t - t_c)^2 / sum w^2) [s] for the taper of n samples every dt [s].

    More than 2^16 samples are summed over an even stride (a Riemann sum of a smooth
    integrand: relative error below 1e-8).
    """
    stride = max(1, n >> 16)
    idx = np.arange(0, n, stride)
    w2 = taper_at(name, n, idx) ** 2
    c = idx - 0.5 * (n - 1)
    return dt * math.sqrt(float(np.dot(w2, c * c)) / float(np.sum(w2)))


@nb.njit(parallel=True, cache=True)
def _taper_in_frequency(spec: np.ndarray, stencil: np.ndarray, shift: int, scale: float, n_fft: int) -> np.ndarray:
    """The tapered, scaled one-sided spectrum from the untapered one, ``spec`` (length n_fft // 2 + 1).

    out[k] = scale * sum_j stencil[j] (X[k - j shift] + X[k + j shift]) (j = 0 taken once),
    with X[-q] = conj X[q] and X[n_fft - q] = conj X[q] for the bins rfft does not return.
    """
    m = spec.size
    out = np.empty_like(spec)
    for k in nb.prange(m):
        acc = stencil[0] * spec[k]
        for j in range(1, stencil.size):
            lo = k - j * shift
            hi = k + j * shift
            below = np.conj(spec[-lo]) if lo < 0 else spec[lo]
            above = np.conj(spec[n_fft - hi]) if hi >= m else spec[hi]
            acc += stencil[j] * (below + above)
        out[k] = scale * acc
    return out


# From this many samples on, a record padded x2 is transformed as two half-size FFTs on two threads
# (when the process may use two CPUs).
SPLIT_MIN_SAMPLES = 1 << 18
_TWIDDLE_BLOCK = 1024


@nb.njit(cache=True, inline="always")
def _even_bin(even: np.ndarray, m: int, n: int) -> complex:
    """X[2m] (any integer m) of the 2n-point DFT X of x (n even) zero-padded to 2n, from even = rfft_n(x)."""
    if m < 0:
        return np.conj(even[-m])
    return even[m] if m <= n // 2 else np.conj(even[n - m])


@nb.njit(cache=True, inline="always")
def _odd_bin(odd: np.ndarray, r: int, n: int) -> complex:
    """X[2r + 1] (any integer r) of the same X, from odd[m] = X[4m + 1] (m < n/2).

    The others follow from X[-k] = conj X[k] and X[2n - k] = conj X[k]: X[4m + 3] = conj X[2n - 4m - 3].
    """
    flip = r < 0
    if flip:  # X[-(2r + 1)] = X[2(-r - 1) + 1]
        r = -r - 1
    v = odd[r // 2] if r % 2 == 0 else np.conj(odd[(n - r - 1) // 2])
    return np.conj(v) if flip else v


@nb.njit(parallel=True, cache=True)
def _split_taper_in_frequency(even: np.ndarray, odd: np.ndarray, stencil: np.ndarray, scale: float,
                              n: int) -> np.ndarray:
    """As _taper_in_frequency for n_fft = 2 n (a shift of 2 bins), from the two half-size transforms.

    A shift of 2 keeps each bin's parity, so even output bins need only ``even`` and odd ones ``odd``.
    """
    h = n // 2
    out = np.empty(n + 1, dtype=np.complex128)
    for mp in nb.prange(h + 1):
        m = np.int64(mp)  # a signed index: the stencil reaches below bin 0
        acc = stencil[0] * _even_bin(even, m, n)
        for j in range(1, stencil.size):
            acc += stencil[j] * (_even_bin(even, m - j, n) + _even_bin(even, m + j, n))
        out[2 * m] = scale * acc
        if m < h:
            acc = stencil[0] * _odd_bin(odd, m, n)
            for j in range(1, stencil.size):
                acc += stencil[j] * (_odd_bin(odd, m - j, n) + _odd_bin(odd, m + j, n))
            out[2 * m + 1] = scale * acc
    return out


@nb.njit(parallel=True, cache=True)
def _fold_for_odd_bins(x: np.ndarray, coarse: np.ndarray, fine: np.ndarray, block: int) -> np.ndarray:
    """z[j] = exp(-i pi j / n) (x[j] - i x[j + n/2]), j < n/2; its n/2-point FFT is X[4m + 1].

    The twiddle is coarse[j // block] * fine[j % block] (tables of exp(-i pi j / n)): a
    product of two correctly rounded factors instead of a sine and cosine per sample.
    """
    h = x.size // 2
    z = np.empty(h, dtype=np.complex128)
    for j in nb.prange(h):
        z[j] = coarse[j // block] * fine[j % block] * complex(x[j], -x[j + h])
    return z


FFT_WORKERS: int | None = None  # threads for the two half-size FFTs: None = two if the process may use two CPUs


def _fft_workers() -> int:
    if FFT_WORKERS is not None:
        return FFT_WORKERS
    return min(2, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


def _split_padded_spectrum(x: np.ndarray, stencil: np.ndarray, scale: float) -> np.ndarray:
    """The tapered spectrum of x (n even) padded x2, from rfft_n(x) and an n/2-point complex FFT.

    The padded 2n-point transform is exactly those two half-size transforms (even bins,
    and the bins 4m + 1 that give all odd ones by symmetry), run side by side on two threads.
    On one thread this is no faster than the padded FFT, so it is used only when the process
    may use two CPUs. Numerically it is the padded FFT: tests compare them.
    """
    n = x.size
    h = n // 2
    fine = np.exp(-1j * math.pi / n * np.arange(_TWIDDLE_BLOCK))
    coarse = np.exp(-1j * math.pi / n * _TWIDDLE_BLOCK * np.arange(h // _TWIDDLE_BLOCK + 1))
    with ThreadPoolExecutor(max_workers=1) as pool:
        even = pool.submit(np.fft.rfft, x)
        odd = np.fft.fft(_fold_for_odd_bins(x, coarse, fine, _TWIDDLE_BLOCK))
        even = even.result()
    return _split_taper_in_frequency(even, odd, stencil, scale, n)


def amplitude_spectrum(x: np.ndarray, dt: float, taper: str = "hann", pad: float = DEFAULT_PAD
                       ) -> tuple[np.ndarray, np.ndarray, SpectrumInfo]:
    """One-sided complex spectrum of x sampled every dt [s]: (f [Hz], X, info).

    ``|X|`` is the amplitude spectrum [unit of x]; ``arg X`` the phase [rad] with the time
    origin at the first sample.

    When the FFT length is a whole multiple p of n (the usual case: padding x2 of a
    5-smooth n), the taper is applied after the FFT as a (2 J + 1)-point stencil on bins
    p apart, a cosine of j cycles per record shifting the spectrum by j p bins. That saves
    the taper's n cosines and the product w x. A long record (SPLIT_MIN_SAMPLES or more)
    padded x2 is transformed as two half-size FFTs side by side (_split_padded_spectrum).
    The result equals the time-domain taper's to rounding (tests compare them).
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.size
    if n < 8:
        raise InputError(f"{n} samples: a spectrum needs at least 8")
    if pad < 1:
        raise InputError(f"--pad {pad:g}: the zero padding factor must be at least 1")
    coef = _coefficients(taper)
    n_fft = scipy.fft.next_fast_len(int(math.ceil(pad * n)), real=True)
    # Cosine sums of N periodic samples sum to a_0 N; amplitude 2 |X| / sum(w), DC once.
    scale = 2.0 / (coef[0] * n)
    # numpy's pocketfft: for a padded 2 x 10^7 transform it ran as fast as scipy.fft's best, with less spread.
    stencil = np.array([coef[0]] + [(-1) ** j * 0.5 * a for j, a in enumerate(coef) if j > 0])
    if n_fft == 2 * n and n % 2 == 0 and n >= SPLIT_MIN_SAMPLES and _fft_workers() > 1:
        spec = _split_padded_spectrum(x, stencil, scale)
    elif n_fft % n == 0 and len(coef) > 1:
        spec = _taper_in_frequency(np.fft.rfft(x, n_fft), stencil, n_fft // n, scale, n_fft)
    else:
        w = taper_at(taper, n, np.arange(n)) if len(coef) > 1 else np.ones(n)
        w *= x
        spec = np.fft.rfft(w, n_fft)
        spec *= scale
    spec[0] *= 0.5
    f = np.arange(spec.size, dtype=np.float64)
    f *= 1.0 / (n_fft * dt)
    info = SpectrumInfo(n, n * dt, 1.0 / (n * dt), 1.0 / (n_fft * dt), n_fft, taper, "fft", n * dt, "amplitude",
                        taper_spread_s(taper, n, dt))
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
        raise InputError(f"segment_s = {segment_s:g} s (--segment-s): the Welch segment must hold 8 samples to all "
                         f"of the record; give between {8 * dt:g} and {n * dt:g} s")
    if not 0 <= overlap < 1:
        raise InputError(f"overlap {overlap:g}: give a fraction in [0, 1)")
    _coefficients(taper)
    f, psd = scipy.signal.welch(x, fs=1.0 / dt, window=taper, nperseg=nper, noverlap=int(overlap * nper),
                                detrend=False, scaling="density")
    info = SpectrumInfo(n, n * dt, 1.0 / (nper * dt), 1.0 / (nper * dt), nper, taper, "welch", nper * dt, "psd",
                        taper_spread_s(taper, nper, dt))
    return f, psd, info
