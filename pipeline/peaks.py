"""Peak picking in a spectrum: local maxima above a prominence threshold, sub-bin frequency, uncertainty.

Pure functions of arrays and floats.

- Candidates are local maxima whose prominence (as scipy.signal.find_peaks measures it) exceeds
  ``max(floor_factor * noise floor, rel_prominence * highest peak, min_prominence)``.
  The noise floor is the median of the spectrum: most bins hold noise only.
- A candidate that sits below the taper's side-lobe envelope of a higher peak
  (within ``SIDELOBE_REACH`` resolution bins) is that peak's side lobe and is dropped.
- Frequency: a parabola through the logarithm of the three bins around the
  maximum (exact for a Gaussian lobe, close for Hann).
- Uncertainty: ``f_unc = sqrt(sigma_noise^2 + (INTERP_BIAS_BINS * bin)^2)``. The first
  term is the shift of the maximum of |X(f)| that white noise produces: the noise's
  in-phase slope d|N|/df has standard deviation ``2 pi s_w rms|N| / sqrt(2)``, where
  ``s_w`` is the taper's rms time spread (weighted by w^2) and rms|N| follows from the
  floor (the median of a Rayleigh amplitude is rms|N| sqrt(ln 2)); against the peak's
  curvature ``height * |d^2 ln|X| / df^2|`` (from the same log-parabola) it gives
  ``sigma_noise = 2 pi s_w floor / (sqrt(2 ln 2) height |curvature|)``. The spread is taken
  about the signal's own centroid in time: a decaying mode's energy sits early in the
  window, so when the phase is given its slope at the peak (the group delay) moves the
  centre, ``s^2 = s_w^2 + (t_group - t_mid)^2``. The second term
  bounds the interpolation bias (tests check the bound on pure tones and calibrate
  sigma_noise on noisy damped tones).
  For a Welch PSD the bias bound is taken the same as for its taper.
  Interference between neighbouring peaks is not included.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal

from spinsail.core.errors import InputError

DEFAULT_FLOOR_FACTOR = 10.0  # noise peaks exceed 10 x the median amplitude with probability ~exp(-139)
DEFAULT_REL_PROMINENCE = 1.0e-3  # peaks below 0.1 % of the highest one are not reported
DEFAULT_MAX_PEAKS = 20
# Bound on the log-parabola bias on a pure tone, in FFT bins, any padding >= 1 (measured worst cases
# 0.016 Hann, 0.017 Hamming, 0.007 Blackman; boxcar 0.17 unpadded, 0.02 at pad 2; tests check them).
INTERP_BIAS_BINS = {"hann": 0.02, "hamming": 0.02, "blackman": 0.01, "boxcar": 0.2}
SIDELOBE_REACH = 40.0  # resolution bins (1/T) within which side lobes are screened
PEAK_COLUMNS = ("rank", "f_hz", "f_norm", "amplitude", "prominence", "f_unc_hz")


def sidelobe_envelope(delta_bins: np.ndarray, taper: str) -> np.ndarray:
    """Upper envelope of a taper's side lobes relative to its main lobe, at delta_bins (of 1/T) off the peak."""
    d = np.maximum(np.abs(np.asarray(delta_bins, dtype=np.float64)), 1e-9)
    if taper == "hann":  # |W(d)| / W(0) = |sinc(d) / (1 - d^2)|
        return np.where(d < 2.0, 1.0, 1.0 / (math.pi * d * np.abs(1.0 - d**2)))
    if taper == "boxcar":
        return np.where(d < 1.0, 1.0, 1.0 / (math.pi * d))
    # Hamming, Blackman: their peak side-lobe level (-43 dB, -58 dB), a constant bound.
    level = {"hamming": 0.0075, "blackman": 0.0014}.get(taper, 1.0)
    return np.where(d < 3.0, 1.0, level)


FLOOR_SAMPLE_BINS = 1 << 20  # the median is taken over at most about this many bins, evenly strided


def noise_floor(values: np.ndarray) -> float:
    """Median of the spectrum above DC: the level of the noise bins.

    Long spectra are strided to about FLOOR_SAMPLE_BINS bins: a median of a million
    noise bins is already known to 0.1 %, and neighbouring bins are correlated anyway.
    """
    stride = max(1, (values.size - 1) // FLOOR_SAMPLE_BINS)
    return float(np.median(values[1::stride]))


def interpolate_peak(values: np.ndarray, k: int) -> tuple[float, float, float]:
    """(offset in bins, height, curvature of ln(values) per bin^2) of a log-parabola through bins k-1..k+1."""
    if k <= 0 or k >= values.size - 1:
        return 0.0, float(values[k]), math.nan
    a, b, c = np.log(np.maximum(values[k - 1 : k + 2], np.finfo(float).tiny))
    denom = a - 2.0 * b + c
    if denom >= 0:
        return 0.0, float(values[k]), math.nan
    delta = 0.5 * (a - c) / denom
    return float(delta), float(math.exp(b - 0.25 * (a - c) * delta)), float(denom)


def half_width_hz(f: np.ndarray, values: np.ndarray, k: int, height: float, power: bool) -> float:
    """Half the width of the peak at bin k where it falls to half power."""
    level = height * (0.5 if power else math.sqrt(0.5))
    sides = []
    for step in (-1, 1):
        i = k
        while 0 < i < values.size - 1 and values[i + step] > level:
            i += step
        j = i + step
        if not 0 <= j < values.size:
            sides.append(abs(f[i] - f[k]))
            continue
        # Linear interpolation between the last bin above and the first below the level.
        frac = (values[i] - level) / max(values[i] - values[j], np.finfo(float).tiny)
        sides.append(abs(f[i] + frac * (f[j] - f[i]) - f[k]))
    return 0.5 * (sides[0] + sides[1])


def peaks_above(values: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """(indices, prominences) of the local maxima of values at least ``threshold`` high and prominent.

    The same as ``scipy.signal.find_peaks(values, height=threshold, prominence=threshold)``
    (a test compares them), run on a shorter array: the bins at or above the threshold with
    their neighbours, and each run of bins between them (all below the threshold) replaced
    by its minimum. In a long spectrum that is a few thousand of 10^7 bins. No maximum or
    plateau is cut, as each kept block is bounded by bins below the threshold; and a
    prominence only needs, of such a run, its minimum, since nothing below the threshold
    stops the walk to a higher point.
    """
    above = np.flatnonzero(values >= threshold)
    if above.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    near = np.unique(np.concatenate((above - 1, above, above + 1)))
    near = near[(near >= 0) & (near < values.size)]
    gaps = np.setdiff1d(np.concatenate(([0], near + 1)), near)  # where each run between blocks starts
    starts = np.union1d(near, gaps[gaps < values.size])
    short = np.minimum.reduceat(values, starts)
    local, props = scipy.signal.find_peaks(short, height=threshold, prominence=threshold)
    return starts[local], props["prominences"]


def find_spectral_peaks(
    f: np.ndarray,
    values: np.ndarray,
    bin_hz: float,
    resolution_hz: float,
    noise_spread_s: float,
    *,
    phase: np.ndarray | None = None,
    taper: str = "hann",
    power: bool = False,
    f_min_hz: float = 0.0,
    f_max_hz: float = math.inf,
    floor_factor: float = DEFAULT_FLOOR_FACTOR,
    rel_prominence: float = DEFAULT_REL_PROMINENCE,
    min_prominence: float = 0.0,
    max_peaks: int = DEFAULT_MAX_PEAKS,
) -> dict[str, np.ndarray]:
    """Peaks of a spectrum ``values`` (amplitude, or PSD when ``power``) at frequencies f [Hz].

    ``bin_hz`` is the bin spacing, ``resolution_hz`` 1/T of the record (or segment),
    ``noise_spread_s`` the taper's rms time spread (see ``spectrum.SpectrumInfo``);
    ``phase`` [rad, time origin at the record's first sample] refines it (see the module text).
    ``f`` must be ascending.

    Returns arrays ``rank, f_hz, amplitude, prominence, f_unc_hz, half_width_hz`` sorted by
    height, highest first (rank 1). ``amplitude`` and ``prominence`` are in the unit of values.
    """
    f = np.asarray(f, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if f.size != values.size or f.size < 8:
        raise InputError(f"spectrum of {values.size} bins: need matching f and values, at least 8 bins")
    if max_peaks < 1:
        raise InputError(f"--max-peaks {max_peaks}: give at least 1")
    lo, hi = int(np.searchsorted(f, f_min_hz, side="left")), int(np.searchsorted(f, f_max_hz, side="right"))
    if lo >= hi:
        raise InputError(f"band [{f_min_hz:g}, {f_max_hz:g}] Hz holds no bins of the spectrum [0, {f[-1]:g}] Hz")
    floor = noise_floor(values)
    top = float(values[lo:hi].max())
    threshold = max(floor_factor * floor, rel_prominence * top, min_prominence)
    idx, prominence = peaks_above(values, threshold)
    keep = (idx >= lo) & (idx < hi)
    idx, prominence = idx[keep], prominence[keep]
    order = np.argsort(values[idx])[::-1]
    idx, prominence = idx[order], prominence[order]

    offsets, heights, curv = np.zeros(idx.size), np.zeros(idx.size), np.zeros(idx.size)
    for i, k in enumerate(idx):
        offsets[i], heights[i], curv[i] = interpolate_peak(values, int(k))
    f_peak = f[idx] + offsets * bin_hz

    # Screen side lobes of higher peaks (amplitudes compared, so PSD is square-rooted).
    amp_of = np.sqrt(heights) if power else heights
    accepted: list[int] = []
    for i in range(idx.size):
        lobe = False
        for j in accepted:
            d = abs(f_peak[i] - f_peak[j]) / resolution_hz
            if d < SIDELOBE_REACH and amp_of[i] < 2.0 * sidelobe_envelope(d, taper) * amp_of[j]:
                lobe = True
                break
        if not lobe:
            accepted.append(i)
        if len(accepted) == max_peaks:
            break
    sel = np.array(accepted, dtype=np.int64)

    floor_amp = math.sqrt(floor) if power else floor
    hw = np.array([half_width_hz(f, values, int(idx[i]), heights[i], power) for i in sel])
    spread = np.full(sel.size, noise_spread_s)
    if phase is not None:
        # Phase slope about the record's centre, so that wrapping is unambiguous for |offset| < T/2 (pad >= 1).
        turn = 2.0 * math.pi * bin_hz * (0.5 / resolution_hz)
        for i, j in enumerate(sel):
            k = int(idx[j])
            if 0 < k < phase.size - 1:
                d = [np.angle(np.exp(1j * (phase[m + 1] - phase[m] + turn))) for m in (k - 1, k)]
                offset_s = -0.5 * (d[0] + d[1]) / (2.0 * math.pi * bin_hz)
                spread[i] = math.hypot(noise_spread_s, offset_s)
    # Curvature of ln(amplitude) per Hz^2 (a PSD's log-curvature is twice the amplitude's).
    curv_amp = np.abs(curv[sel]) / bin_hz**2 * (0.5 if power else 1.0)
    sigma_noise = (2.0 * math.pi * spread * floor_amp
                   / (math.sqrt(2.0 * math.log(2.0)) * np.maximum(amp_of[sel], np.finfo(float).tiny) * curv_amp))
    sigma_noise = np.where(np.isfinite(sigma_noise), sigma_noise, hw)  # a flat-topped peak: its half-width
    f_unc = np.sqrt(sigma_noise**2 + (INTERP_BIAS_BINS.get(taper, 0.2) * bin_hz) ** 2)
    return {
        "rank": np.arange(1, sel.size + 1, dtype=np.int64),
        "f_hz": f_peak[sel],
        "amplitude": heights[sel],
        "prominence": prominence[sel],
        "f_unc_hz": f_unc,
        "half_width_hz": hw,
    }
