"""Peak picking in a spectrum: local maxima above a prominence threshold, sub-bin frequency, uncertainty.

Pure functions of arrays and floats.

- Candidates are local maxima whose prominence (as scipy.signal.find_peaks measures it) exceeds
  ``max(floor_factor * noise floor, rel_prominence * highest peak, min_prominence)``.
  The noise floor is the median of the spectrum: most bins hold noise only.
- A candidate that sits below the taper's side-lobe envelope of a higher peak
  (within ``SIDELOBE_REACH`` resolution bins) is that peak's side lobe and is dropped.
- Frequency: a parabola through the logarithm of the three bins around the
  maximum (exact for a Gaussian lobe, close for Hann).
- Uncertainty ``f_unc`` (1 sigma) adds in quadrature: (1) white noise, the shift of the
  maximum of |X(f)| that the noise's in-phase slope produces, ``sigma_noise = 2 pi s floor
  / (sqrt(2 ln 2) height |curvature|)`` with ``s^2 = s_w^2 + (t_group - t_mid)^2`` (``s_w`` the
  taper's rms time spread weighted by w^2, ``t_group`` the signal's centroid in time from the
  phase slope at the peak; the median of a Rayleigh amplitude is rms|N| sqrt(ln 2));
  (2) the log-parabola's interpolation bias, its rms over the true frequency's offset from
  the bins; (3) the other peaks' leakage into this one's bins (their taper lobes and their
  negative-frequency images); (4) window leakage, the peak's own image at -f through the
  taper's lobes; (5) the error of linear interpolation across the filled gaps, of this peak's
  line and of the others (that error is also taken out of the median floor of term 1, which
  would count it a second time). Terms 3-5 need the record's length, sample period and gaps (and
  the phase); each line is taken as a damped cosine whose decay follows from its group delay,
  with independent uniform phases. docs/model.md, "The frequency uncertainty of a peak",
  derives each term. For a Welch PSD only terms 1 and 2 are given.
- A second, separate figure, :func:`window_start_spread`: the spread of each peak's frequency
  over a few windows starting at different points of the record.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import scipy.signal

from spinsail.core.errors import InputError
from spinsail.pipeline.analysis.spectrum import COSINE_TAPERS, DEFAULT_PAD, TAPERS, amplitude_spectrum

DEFAULT_FLOOR_FACTOR = 10.0  # noise peaks exceed 10 x the median amplitude with probability ~exp(-139)
DEFAULT_REL_PROMINENCE = 1.0e-3  # peaks below 0.1 % of the highest one are not reported
DEFAULT_MAX_PEAKS = 20
# Bound on the log-parabola bias on a pure tone, in FFT bins, any padding >= 1 (measured worst cases
# 0.016 Hann, 0.017 Hamming, 0.007 Blackman; boxcar 0.17 unpadded, 0.02 at pad 2; tests check them).
INTERP_BIAS_BINS = {"hann": 0.02, "hamming": 0.02, "blackman": 0.01, "boxcar": 0.2}
# The same bias's rms over offsets uniform within a bin, (unpadded, padded x2 or more), in FFT bins: the
# 1-sigma term of f_unc (padding more than x2 lowers it further; tests check the values).
INTERP_BIAS_RMS_BINS = {"hann": (0.0115, 0.0024), "hamming": (0.0115, 0.0024), "blackman": (0.0048, 0.0011),
                        "boxcar": (0.122, 0.015)}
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


# ---- the spectral frequency uncertainty: interpolation bias, leakage, gaps ----------------------
# docs/model.md, "The frequency uncertainty of a peak": a perturbation e_n added to the record
# moves the maximum of |X| at f0, to first order, by  df = 2 pi Im(D exp(-i theta)) / (A kappa),
# theta = arg X(f0), A kappa = |d^2 |X| / df^2| at the peak and
# D = (2 / sum w) sum_n w_n (t_n - t_c) e_n exp(-2 pi i f0 t_n), t_c the peak's group delay.

ALPHA_MAX_T = 60.0  # the fastest decay (or growth) a line is given: its amplitude changes by e^60 over the record


def taper_exponentials(taper: str) -> tuple[np.ndarray, np.ndarray]:
    """(b_k, k): the periodic cosine taper of N samples as w_n = sum_k b_k exp(2 pi i k n / N), k = -J..J."""
    coef = COSINE_TAPERS.get(taper)
    if coef is None:
        raise InputError(f"taper {taper!r}: choose one of {', '.join(TAPERS)}")
    k = np.arange(-(len(coef) - 1), len(coef))
    b = np.array([coef[abs(j)] * (1.0 if j == 0 else 0.5 * (-1) ** abs(j)) for j in k])
    return b, k


def tapered_exponential_sums(z: np.ndarray, n: int, taper: str) -> tuple[np.ndarray, np.ndarray]:
    """(sum_n w_n q^n, sum_n w_n n q^n) over n = 0..N-1, q = exp(z), for complex z of any shape.

    Closed forms of the geometric sums, so a record of any length costs the same; where
    |z + 2 pi i k / N| N < 1e-3 for a term k of the taper, that term's limits N and
    N (N - 1) / 2 are taken.
    """
    z = np.asarray(z, dtype=np.complex128)
    b, k = taper_exponentials(taper)
    zk = z[..., None] + 2j * math.pi * k / n
    small = np.abs(zk) * n < 1e-3
    safe = np.where(small, 1.0 / n, zk)
    em1, emn = np.expm1(safe), np.expm1(safe * n)  # q - 1 and q^N - 1
    s0 = np.where(small, n, emn / em1)
    s1 = np.where(small, 0.5 * n * (n - 1), n * (emn + 1.0) / em1 - (em1 + 1.0) * emn / em1**2)
    return (s0 * b).sum(axis=-1), (s1 * b).sum(axis=-1)


@functools.lru_cache(maxsize=16)
def _centroid_table(n: int, taper: str) -> tuple[np.ndarray, np.ndarray]:
    """(centroid [samples from N/2], alpha [1/sample]) of w_n exp(-alpha n) on a grid of alpha, centroid ascending."""
    alpha = np.linspace(ALPHA_MAX_T, -ALPHA_MAX_T, 4001) / n
    s0, s1 = tapered_exponential_sums(-alpha + 0j, n, taper)
    return s1.real / s0.real - 0.5 * n, alpha


def decay_rate_from_group_delay(offset_s: np.ndarray, n: int, dt: float, taper: str) -> np.ndarray:
    """Decay rate alpha [1/s] of a line exp(-alpha t) whose group delay is ``offset_s`` [s] from the record's centre.

    At its peak a line's spectral phase falls with f at 2 pi times the centroid of w(t) |x(t)|:
    a decaying line has it early (offset < 0), a growing one late. The centroid is tabulated
    for alpha in [-ALPHA_MAX_T, ALPHA_MAX_T] / T and inverted by interpolation (offsets beyond
    those of the bounds get the bound). The record's centre is sample N / 2, the taper's centre.
    """
    centroid, alpha = _centroid_table(int(n), taper)
    offset = np.atleast_1d(np.asarray(offset_s, dtype=np.float64)) / dt
    return np.interp(offset, centroid, alpha) / dt



def gap_samples(gaps: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(m, n0, n1): each filled sample m in 0..N-1 and the known samples n0 < m < n1 it was interpolated between.

    ``gaps`` holds rows (n0, n1) [sample index from the record's first sample, may lie outside
    0..N-1 when a gap runs past an end of the record].
    """
    rows = np.asarray(gaps, dtype=np.float64).reshape(-1, 2)
    ms, a, b = [np.zeros(0, np.int64)], [np.zeros(0)], [np.zeros(0)]
    for n0, n1 in rows:
        m = np.arange(max(math.floor(n0) + 1, 0), min(math.ceil(n1), n), dtype=np.int64)
        m = m[(m > n0) & (m < n1)]
        ms.append(m)
        a.append(np.full(m.size, n0))
        b.append(np.full(m.size, n1))
    return np.concatenate(ms), np.concatenate(a), np.concatenate(b)


def line_perturbation_sums(f0_hz: np.ndarray, t_c_s: np.ndarray, f_line_hz: np.ndarray, alpha: np.ndarray,
                           n: int, dt: float, taper: str, gaps: np.ndarray | None = None
                           ) -> tuple[np.ndarray, np.ndarray]:
    """How each line j perturbs the peak p at f0_p: (S+, S-) of shape (P, J) [s].

    Line j is x_j(n) = Re(C_j exp(z_j n)) with z_j = (-alpha_j + 2 pi i f_j) dt [alpha 1/s,
    f Hz, dt s]. Its part in the peak's D (module note) is (C_j S+ + conj(C_j) S-) / sum(w),
    S+- = sum_n w_n (t_n - t_c) e_n^(+-) exp(-2 pi i f0 t_n) with e^(+) the line's complex
    exponential, e^(-) its conjugate, each as the record holds it: the line itself (its
    taper lobes, a closed form over the whole record) plus, at each filled sample m, the error
    of linear interpolation x(n0) (1 - u) + x(n1) u - x(m), u = (m - n0) / (n1 - n0).
    t_c_s: each peak's group delay [s from the first sample].
    """
    f0 = np.asarray(f0_hz, dtype=np.float64)[:, None]
    n_c = (np.asarray(t_c_s, dtype=np.float64) / dt)[:, None]
    zj = (-np.asarray(alpha, dtype=np.float64) + 2j * math.pi * np.asarray(f_line_hz, dtype=np.float64))[None, :] * dt
    shift = -2j * math.pi * f0 * dt
    m, n0, n1 = gap_samples(np.zeros((0, 2)) if gaps is None else gaps, n)
    if m.size:
        b, k = taper_exponentials(taper)
        w = (b[None, :] * np.exp(2j * math.pi * np.outer(m, k) / n)).sum(axis=1).real
        u = (m - n0) / (n1 - n0)
        weight = w * (m - n_c[..., None]) * dt * np.exp(shift[..., None] * m)  # (P, 1, M)
    out = []
    for z in (zj, np.conj(zj)):
        s0, s1 = tapered_exponential_sums(z + shift, n, taper)
        total = (s1 - n_c * s0) * dt
        if m.size:
            zz = z[..., None]
            err = (1.0 - u) * np.exp(zz * n0) + u * np.exp(zz * n1) - np.exp(zz * m)  # (1, J, M)
            total = total + (weight * err).sum(axis=-1)
        out.append(total)
    return out[0], out[1]


def line_sigma_hz(f0_hz: np.ndarray, t_c_s: np.ndarray, height: np.ndarray, a_kappa: np.ndarray,
                  alpha: np.ndarray, n: int, dt: float, taper: str, gaps: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(sigma_others, sigma_self) [Hz]: what the record's lines do to each of P peaks' frequencies.

    The lines are the P peaks themselves: peak p at f0_p [Hz], group delay t_c_p [s from the
    first sample], height A_p and A_p kappa_p = |d^2 |X| / df^2| [unit / Hz^2], a damped cosine
    of decay rate alpha_p [1/s] scaled to show the height A_p. Phases are independent and
    uniform, so each other line j adds 1/2 |C_j / sum w|^2 (|S+|^2 + |S-|^2) to the variance
    of 2 pi Im(D exp(-i theta)) (its leakage and its interpolation error together):
    sigma_others. The peak's own line adds its image's leakage and the error of filling the
    gaps across it: 1/2 |C_p / sum w|^2 |S-|^2 plus (Im S+)^2 |C_p / sum w|^2, the in-phase
    part of its own interpolation error, which does not depend on the phase: sigma_self.
    """
    alpha = np.asarray(alpha, dtype=np.float64)
    s0, _ = tapered_exponential_sums(-alpha * dt + 0j, n, taper)
    c = np.asarray(height, dtype=np.float64) / s0.real  # |C_j| / sum(w)
    sp_, sm = line_perturbation_sums(f0_hz, t_c_s, f0_hz, alpha, n, dt, taper, gaps)
    scale = 2.0 * math.pi / np.maximum(np.asarray(a_kappa, dtype=np.float64), np.finfo(float).tiny)
    each = 0.5 * c[None, :] ** 2 * (np.abs(sp_) ** 2 + np.abs(sm) ** 2)
    d = np.arange(c.size)
    each[d, d] = 0.0
    own = c**2 * (sp_[d, d].imag ** 2 + 0.5 * np.abs(sm[d, d]) ** 2)
    return scale * np.sqrt(each.sum(axis=1)), scale * np.sqrt(own)


def gap_error_spectrum(f_hz: np.ndarray, f_line_hz: np.ndarray, alpha: np.ndarray, c: np.ndarray, n: int,
                       dt: float, taper: str, gaps: np.ndarray) -> np.ndarray:
    """The spectrum E(f) (complex, unit of X) at f_hz [Hz] of the interpolation error across the gaps.

    Lines as in :func:`line_perturbation_sums`, with ``c`` = C_j / sum(w) (complex: amplitude
    and phase, time origin at the first sample). E = sum_j (C_j G+ + conj(C_j) G-) / sum(w)
    with G+- = sum_m w_m e_m^(+-) exp(-2 pi i f t_m) over the filled samples m.
    """
    m, n0, n1 = gap_samples(gaps, n)
    f_hz = np.asarray(f_hz, dtype=np.float64)
    out = np.zeros(f_hz.shape, dtype=np.complex128)
    if not m.size:
        return out
    b, k = taper_exponentials(taper)
    w = (b[None, :] * np.exp(2j * math.pi * np.outer(m, k) / n)).sum(axis=1).real
    u = (m - n0) / (n1 - n0)
    phase = np.exp(-2j * math.pi * dt * np.outer(f_hz, m)) * w  # (K, M)
    for fj, aj, cj in zip(np.asarray(f_line_hz, float), np.asarray(alpha, float), np.asarray(c, complex), strict=True):
        z = (-aj + 2j * math.pi * fj) * dt
        for zz, cc in ((z, cj), (np.conj(z), np.conj(cj))):
            err = (1.0 - u) * np.exp(zz * n0) + u * np.exp(zz * n1) - np.exp(zz * m)
            out += cc * (phase * err).sum(axis=1)
    return out


FLOOR_GAP_BINS = 512  # bins (evenly strided) on which the gaps' share of the noise floor is measured


def white_floor_share(spectrum_bins: np.ndarray, gap_error: np.ndarray) -> float:
    """The share of the noise floor (a median amplitude) that is not the gaps' interpolation error.

    The ratio of the medians, over the same bins, of |X - E_gap| and |X| (complex X): the
    gaps' error raises the median of a spectrum, but the gap term of f_unc already counts it
    where it sits in time.
    """
    total = float(np.median(np.abs(spectrum_bins)))
    if not total > 0:
        return 1.0
    return min(1.0, float(np.median(np.abs(spectrum_bins - gap_error))) / total)


def interp_bias_rms_bins(taper: str, pad: float) -> float:
    """The log-parabola bias's rms over the true frequency's offset within a bin [FFT bins], zero padding ``pad``."""
    unpadded, padded = INTERP_BIAS_RMS_BINS.get(taper, INTERP_BIAS_RMS_BINS["boxcar"])
    return unpadded if pad < 2.0 - 1e-6 else padded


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
    sample_period_s: float | None = None,
    gaps: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Peaks of a spectrum ``values`` (amplitude, or PSD when ``power``) at frequencies f [Hz].

    ``bin_hz`` is the bin spacing, ``resolution_hz`` 1/T of the record (or segment),
    ``noise_spread_s`` the taper's rms time spread (see ``spectrum.SpectrumInfo``);
    ``phase`` [rad, time origin at the record's first sample] refines it (see the module text).
    ``f`` must be ascending. With the ``phase`` of an amplitude spectrum and the record's
    ``sample_period_s`` [s], f_unc also holds the leakage of the peaks into each other's bins
    and of each peak's own image; ``gaps`` (rows n0, n1: the known samples [index from the
    record's first sample] that each filled gap was interpolated between) adds the
    interpolation error across them.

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
        raise InputError(f"f_min_hz = {f_min_hz:g}, f_max_hz = {f_max_hz:g} (--f-min-hz, --f-max-hz; f_min_hz "
                         f"defaults to 5/T): the band holds no bins of the spectrum [0, {f[-1]:g}] Hz; give a band "
                         "inside it")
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
    offsets_s = np.zeros(sel.size)  # group delay from the record's centre [s]
    if phase is not None:
        # Phase slope about the record's centre, so that wrapping is unambiguous for |offset| < T/2 (pad >= 1).
        turn = 2.0 * math.pi * bin_hz * (0.5 / resolution_hz)
        for i, j in enumerate(sel):
            k = int(idx[j])
            if 0 < k < phase.size - 1:
                d = [np.angle(np.exp(1j * (phase[m + 1] - phase[m] + turn))) for m in (k - 1, k)]
                offsets_s[i] = -0.5 * (d[0] + d[1]) / (2.0 * math.pi * bin_hz)
                spread[i] = math.hypot(noise_spread_s, offsets_s[i])
    # Curvature of ln(amplitude) per Hz^2 (a PSD's log-curvature is twice the amplitude's).
    curv_amp = np.abs(curv[sel]) / bin_hz**2 * (0.5 if power else 1.0)
    a_kappa = np.maximum(amp_of[sel], np.finfo(float).tiny) * curv_amp
    sigma_noise = 2.0 * math.pi * spread * floor_amp / (math.sqrt(2.0 * math.log(2.0)) * a_kappa)
    sigma_noise = np.where(np.isfinite(sigma_noise), sigma_noise, hw)  # a flat-topped peak: its half-width
    bias = interp_bias_rms_bins(taper, resolution_hz / bin_hz) * bin_hz
    f_unc = np.sqrt(sigma_noise**2 + bias**2)
    if phase is not None and not power and sample_period_s is not None and sel.size:
        n = int(round(1.0 / (resolution_hz * sample_period_s)))
        t_c = 0.5 * n * sample_period_s + offsets_s
        alpha = decay_rate_from_group_delay(offsets_s, n, sample_period_s, taper)
        others, own = line_sigma_hz(f_peak[sel], t_c, amp_of[sel], a_kappa, alpha, n, sample_period_s, taper, gaps)
        if gaps is not None and len(gaps):
            # The gaps' error also raises the median floor; take it out of the white-noise term. Each line's
            # C / sum(w): its height over the tapered envelope, its phase at the peak (from the bin's phase).
            s0, _ = tapered_exponential_sums(-alpha * sample_period_s + 0j, n, taper)
            k_peak = idx[sel]
            arg = phase[k_peak] - 2.0 * math.pi * (f_peak[sel] - f[k_peak]) * t_c
            c = amp_of[sel] / s0.real * np.exp(1j * arg)
            stride = max(1, (values.size - 1) // FLOOR_GAP_BINS)
            probe = np.arange(1, values.size, stride)[:FLOOR_GAP_BINS]
            error = gap_error_spectrum(f[probe], f_peak[sel], alpha, c, n, sample_period_s, taper, gaps)
            share = white_floor_share(values[probe] * np.exp(1j * phase[probe]), error)
            f_unc = np.sqrt((sigma_noise * share) ** 2 + bias**2)
        lines = np.hypot(others, own)
        f_unc = np.sqrt(f_unc**2 + np.where(np.isfinite(lines) & np.isfinite(a_kappa), lines, 0.0) ** 2)
    return {
        "rank": np.arange(1, sel.size + 1, dtype=np.int64),
        "f_hz": f_peak[sel],
        "amplitude": heights[sel],
        "prominence": prominence[sel],
        "f_unc_hz": f_unc,
        "half_width_hz": hw,
    }


DEFAULT_START_SHIFTS = 5  # window starts for the window-start sensitivity
DEFAULT_START_SPAN = 0.2  # the starts span this fraction of the record; each sub-record is the rest of it


def window_start_spread(x: np.ndarray, dt: float, f_peaks_hz: np.ndarray, tol_hz: np.ndarray, *,
                        taper: str = "hann", pad: float = DEFAULT_PAD, n_starts: int = DEFAULT_START_SHIFTS,
                        span: float = DEFAULT_START_SPAN, f_min_bins: float = 5.0,
                        floor_factor: float = DEFAULT_FLOOR_FACTOR, rel_prominence: float = DEFAULT_REL_PROMINENCE,
                        max_peaks: int = DEFAULT_MAX_PEAKS) -> np.ndarray:
    """Window-start sensitivity [Hz]: the spread of each peak's frequency over ``n_starts`` window starts.

    Sub-records of (1 - span) N samples of x (sampled every dt [s]) start at k span N / (n_starts - 1),
    k = 0..n_starts - 1, each with its mean and slope removed; each one's spectrum is searched
    for peaks as the whole record's was, and the peak nearest each of f_peaks_hz [Hz] within
    tol_hz [Hz] is taken. Returns the standard deviation (ddof 1) of those frequencies, NaN
    where fewer than two starts find the peak. It holds the noise of the shorter records and
    whatever changes the lines over the record (a drifting spin, a changing mode); it is a
    separate figure from f_unc, not part of it.
    """
    x = np.asarray(x, dtype=np.float64)
    f_peaks_hz = np.atleast_1d(np.asarray(f_peaks_hz, dtype=np.float64))
    tol_hz = np.broadcast_to(np.asarray(tol_hz, dtype=np.float64), f_peaks_hz.shape)
    if n_starts < 2 or not 0.0 < span < 1.0:
        raise InputError(f"window starts: {n_starts} starts over {span:g} of the record; give at least 2 and a "
                         "span between 0 and 1")
    length = int(round((1.0 - span) * x.size))
    if length < 8 or f_peaks_hz.size == 0:
        return np.full(f_peaks_hz.shape, np.nan)
    found = np.full((n_starts, f_peaks_hz.size), np.nan)
    t = np.arange(length) * dt
    for k in range(n_starts):
        start = int(round(k * (x.size - length) / (n_starts - 1)))
        sub = x[start:start + length]
        sub = sub - np.polyval(np.polyfit(t, sub, 1), t)
        f, spec, info = amplitude_spectrum(sub, dt, taper, pad)
        try:
            peaks = find_spectral_peaks(f, np.abs(spec), info.bin_hz, info.resolution_hz, info.noise_spread_s,
                                        phase=np.angle(spec), taper=taper, f_min_hz=f_min_bins * info.resolution_hz,
                                        floor_factor=floor_factor, rel_prominence=rel_prominence,
                                        max_peaks=max_peaks)
        except InputError:
            continue
        if peaks["f_hz"].size == 0:
            continue
        near = np.abs(peaks["f_hz"][None, :] - f_peaks_hz[:, None])
        j = np.argmin(near, axis=1)
        ok = near[np.arange(f_peaks_hz.size), j] <= tol_hz
        found[k, ok] = peaks["f_hz"][j[ok]]
    counts = np.isfinite(found).sum(axis=0)
    spread = np.full(f_peaks_hz.shape, np.nan)
    for i in np.flatnonzero(counts >= 2):
        spread[i] = float(np.std(found[np.isfinite(found[:, i]), i], ddof=1))
    return spread
