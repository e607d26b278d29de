"""Windows, spectra, peaks and the matrix pencil on synthetic signals with known modes, and bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
import scipy.signal
import scipy.stats
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from spinsail.core.telemetry import make_metadata, write_telemetry
from spinsail.pipeline.analysis import modal, peaks, spectrum, windows
from spinsail.pipeline.analysis.chain import read_spectrum, read_window
from spinsail.pipeline.cli import main

DT = 1.0
N = 8000
T = N * DT
TOL_HZ = 0.1 / T  # the bar: one tenth of the frequency resolution 1/T
# (frequency [Hz], damping ratio, amplitude [rad/s]): well separated, decaying over thousands of seconds
MODES = ((0.0371, 0.0015, 0.02), (0.0626, 0.0030, 0.003), (0.0830, 0.0020, 0.002))
NOISE = 5.0e-5  # rad/s, 1 sigma per sample


def damped_sum(t, modes, phases=None):
    phases = phases if phases is not None else [0.7 * k for k in range(len(modes))]
    x = np.zeros_like(t)
    for (f, zeta, a), ph in zip(modes, phases, strict=True):
        wd = 2 * math.pi * f
        wn = wd / math.sqrt(1 - zeta**2)
        x += a * np.exp(-zeta * wn * t) * np.cos(wd * t + ph)
    return x


def fft_peaks(x, dt=DT, taper="hann", pad=spectrum.DEFAULT_PAD, **kw):
    f, spec, info = spectrum.amplitude_spectrum(x, dt, taper, pad)
    kw.setdefault("f_min_hz", 5 * info.resolution_hz)
    return peaks.find_spectral_peaks(f, np.abs(spec), info.bin_hz, info.resolution_hz, info.noise_spread_s,
                                     phase=np.angle(spec), taper=taper, **kw), info


def nearest(values, target):
    return values[np.argmin(np.abs(values - target))]


@pytest.fixture(scope="module")
def noisy_modes():
    t = np.arange(N) * DT
    rng = np.random.default_rng(11)
    return t, damped_sum(t, MODES) + rng.normal(0.0, NOISE, N)


# ---- the bars on synthetic damped sinusoids ----------------------------------------------------


def test_fft_peaks_of_damped_sinusoids_within_tenth_of_resolution(noisy_modes):
    _, x = noisy_modes
    found, info = fft_peaks(x)
    assert found["rank"].size == len(MODES)
    for f, _, _ in MODES:
        assert abs(nearest(found["f_hz"], f) - f) < TOL_HZ


def test_matrix_pencil_recovers_frequency_and_damping_of_damped_sinusoids(noisy_modes):
    _, x = noisy_modes
    est = modal.estimate_modes(x, DT, f_max_hz=0.1, n_modes=len(MODES))
    for f, zeta, _ in MODES:
        j = int(np.argmin(np.abs(est["f_hz"] - f)))
        assert abs(est["f_hz"][j] - f) < TOL_HZ
        assert abs(est["zeta"][j] - zeta) < 0.2 * zeta


def test_matrix_pencil_is_exact_on_noise_free_exponentials():
    t = np.arange(600) * 0.5
    x = damped_sum(t, ((0.05, 0.01, 1.0), (0.13, 0.004, 0.3)))
    s, c = modal.matrix_pencil(x, 0.5, order=4)
    f, zeta = modal.modal_parameters(s)
    pos = f > 0
    order = np.argsort(f[pos])
    np.testing.assert_allclose(f[pos][order], [0.05, 0.13], rtol=1e-9)
    np.testing.assert_allclose(zeta[pos][order], [0.01, 0.004], rtol=1e-7)
    # Each real cosine is a conjugate pair of residues of half its amplitude.
    np.testing.assert_allclose(np.sort(2 * np.abs(c[f > 0])), [0.3, 1.0], rtol=1e-7)


def test_block_averaging_keeps_mode_frequency_and_damping():
    t = np.arange(9000) * DT
    x = damped_sum(t, ((0.0488, 0.002, 1.0),))
    est = modal.estimate_modes(x, DT, f_max_hz=0.06, n_modes=1)  # q = 6 samples per block
    assert est["f_hz"][0] == pytest.approx(0.0488, rel=1e-7)
    assert est["zeta"][0] == pytest.approx(0.002, rel=1e-5)
    assert est["amplitude"][0] == pytest.approx(1.0, rel=1e-4)


# ---- spectrum and peak-picking properties ------------------------------------------------------


@pytest.mark.parametrize("taper", spectrum.TAPERS)
@pytest.mark.parametrize("pad", [1, 2])
def test_log_parabola_bias_on_pure_tones_within_stated_bound(taper, pad):
    n = 4096
    worst = 0.0
    for offset in np.linspace(0.0, 1.0, 21):
        f0 = (500.0 + offset) / n
        x = np.cos(2 * math.pi * f0 * np.arange(n) + 0.3)
        f, spec, info = spectrum.amplitude_spectrum(x, 1.0, taper, pad)
        a = np.abs(spec)
        k = int(np.argmax(a))
        delta, _, _ = peaks.interpolate_peak(a, k)
        worst = max(worst, abs(f[k] + delta * info.bin_hz - f0) / info.bin_hz)
    assert worst <= peaks.INTERP_BIAS_BINS[taper]


@pytest.mark.parametrize("taper", spectrum.TAPERS)
@pytest.mark.parametrize("pad", [1, 2])
def test_log_parabola_bias_rms_over_bin_offsets_is_the_stated_one_sigma(taper, pad):
    # f_unc's bias term is this rms: tones spread evenly over a bin, as random frequencies are.
    n = 4096
    errors = []
    for offset in np.linspace(0.0, 1.0, 40, endpoint=False):
        f0 = (500.0 + offset) / n
        f, spec, info = spectrum.amplitude_spectrum(np.cos(2 * math.pi * f0 * np.arange(n) + 0.3), 1.0, taper, pad)
        k = int(np.argmax(np.abs(spec)))
        delta, _, _ = peaks.interpolate_peak(np.abs(spec), k)
        errors.append((f[k] + delta * info.bin_hz - f0) / info.bin_hz)
    assert math.sqrt(np.mean(np.square(errors))) == pytest.approx(peaks.interp_bias_rms_bins(taper, pad), rel=0.05)


@pytest.mark.parametrize("taper", spectrum.TAPERS)
@pytest.mark.parametrize(("n", "pad", "workers"), [(4096, 1, None), (4096, 2, None), (1000, 3, None),
                                                   (1009, 2, None), (1000, 1.5, None),
                                                   (spectrum.SPLIT_MIN_SAMPLES, 2, 2),
                                                   (spectrum.SPLIT_MIN_SAMPLES, 2, 1)])
def test_spectrum_equals_the_time_domain_taper_to_rounding(taper, n, pad, workers, monkeypatch):
    # 4096 x 1, 4096 x 2, 1000 x 3 take the frequency-domain stencil (the FFT length a multiple of n);
    # 1009 (prime) and 1000 x 1.5 taper in time; a long record padded x2 is split into two half-size
    # FFTs on two threads (or padded on one). All must equal scipy's window applied in time.
    monkeypatch.setattr(spectrum, "FFT_WORKERS", workers)
    rng = np.random.default_rng(n)
    x = damped_sum(np.arange(n) * 0.5, MODES) + rng.normal(0.0, NOISE, n)
    f, spec, info = spectrum.amplitude_spectrum(x, 0.5, taper, pad)
    w = scipy.signal.get_window(taper, n, fftbins=True)
    want = np.fft.rfft(w * x, info.n_fft) * (2.0 / w.sum())
    want[0] *= 0.5
    assert spec.shape == want.shape
    assert np.abs(spec - want).max() <= 1e-13 * np.abs(want).max()
    assert f[1] == pytest.approx(1.0 / (info.n_fft * 0.5))
    assert info.noise_spread_s == pytest.approx(
        0.5 * math.sqrt(np.sum(w**2 * (np.arange(n) - 0.5 * (n - 1)) ** 2) / np.sum(w**2)), rel=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 6), min_size=3, max_size=60), st.integers(0, 6))
def test_peaks_above_is_find_peaks_with_height_and_prominence(levels, threshold):
    # Small integers make plateaus, ties and maxima at the ends common.
    values = np.array(levels, dtype=np.float64)
    idx, prominence = peaks.peaks_above(values, float(threshold))
    want, props = scipy.signal.find_peaks(values, height=threshold, prominence=threshold)
    np.testing.assert_array_equal(idx, want)
    np.testing.assert_array_equal(prominence, props["prominences"])


def test_steady_sinusoid_amplitude_is_its_peak_height():
    n = 4096
    f0 = 300.0 / n  # on a bin: no scalloping
    x = 0.7 * np.sin(2 * math.pi * f0 * np.arange(n))
    for taper in spectrum.TAPERS:
        f, spec, _ = spectrum.amplitude_spectrum(x, 1.0, taper, pad=1)
        assert np.abs(spec).max() == pytest.approx(0.7, rel=1e-9)
        assert f[np.argmax(np.abs(spec))] == pytest.approx(f0)


def test_welch_psd_integrates_to_the_variance_of_white_noise():
    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 2.0e-3, 200_000)
    f, psd, info = spectrum.welch_psd(x, 0.5, segment_s=2048 * 0.5)
    assert info.quantity == "psd"
    assert np.trapezoid(psd, f) == pytest.approx(np.var(x), rel=0.02)


def test_hann_side_lobes_of_a_strong_tone_are_not_peaks():
    rng = np.random.default_rng(5)
    t = np.arange(N) * DT
    x = 0.05 * np.cos(2 * math.pi * 0.0417 * t) + rng.normal(0, 1e-6, N)
    found, _ = fft_peaks(x, rel_prominence=1e-6)
    assert found["rank"].size == 1
    assert abs(found["f_hz"][0] - 0.0417) < TOL_HZ


def test_peaks_ranked_by_height_not_frequency():
    t = np.arange(N) * DT
    x = damped_sum(t, ((0.0391, 0.003, 0.5), (0.0488, 0.002, 0.8), (0.0218, 0.0015, 0.06)))
    found, _ = fft_peaks(x)
    assert list(found["rank"]) == [1, 2, 3]
    assert np.all(np.diff(found["amplitude"]) < 0)
    assert abs(found["f_hz"][0] - 0.0488) < TOL_HZ  # the strongest first, as in Table 4


# ---- the frequency uncertainty, calibrated on realistic records ---------------------------------

CAL_N = 2048  # samples per record
CAL_DRAWS = 600


def calibration_draws(seed=7, draws=CAL_DRAWS, n=CAL_N):
    """Normalised errors z = (f_est - f_true) / f_unc of one line in records drawn as flight records are.

    Each record: a damped line (decay time 0.3 to 3 records, or steady) at a random offset
    from the bins, random phase; white noise of 10^-2 to 10^-0.5 of its amplitude per sample (the
    peak stands tens to thousands of times above the median of the spectrum, as the surrogate's
    modes do); up to two neighbouring lines 6 to 20 resolution bins away, 0.3 to 10 times as strong, with their
    own decay and phase; up to four gaps of 1 to 14 samples filled by linear interpolation
    as the window stage fills them. All records are made and transformed at once.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=np.float64)
    f1 = (rng.integers(150, 350, draws) + rng.uniform(0.0, 1.0, draws)) / n
    steady = rng.uniform(size=draws) < 0.2
    tau = np.where(steady, np.inf, rng.uniform(0.3, 3.0, draws) * n)
    x = np.exp(-t / tau[:, None]) * np.cos(2 * math.pi * f1[:, None] * t + rng.uniform(0, 2 * math.pi, (draws, 1)))
    n_neighbours = rng.integers(0, 3, draws)
    for k in range(2):
        d = rng.uniform(6.0, 20.0, draws) * rng.choice([-1.0, 1.0], draws) / n
        a = np.where(n_neighbours > k, 10.0 ** rng.uniform(-0.5, 1.0, draws), 0.0)
        tau_k = rng.uniform(0.3, 3.0, draws) * n
        x += (a[:, None] * np.exp(-t / tau_k[:, None])
              * np.cos(2 * math.pi * (f1 + d)[:, None] * t + rng.uniform(0, 2 * math.pi, (draws, 1))))
    x += rng.normal(0.0, 1.0, x.shape) * 10.0 ** rng.uniform(-2.0, -0.5, (draws, 1))
    gaps = []
    for i in range(draws):
        rows = []
        for _ in range(rng.integers(0, 5)):
            n0 = int(rng.integers(1, n - 20))
            n1 = n0 + int(rng.integers(2, 16))
            m = np.arange(n0 + 1, n1)
            u = (m - n0) / (n1 - n0)
            x[i, m] = (1.0 - u) * x[i, n0] + u * x[i, n1]
            rows.append((n0, n1))
        gaps.append(np.array(rows, dtype=np.float64).reshape(-1, 2))
    f, _, info = spectrum.amplitude_spectrum(x[0], DT, "hann", 2)
    w = scipy.signal.get_window("hann", n, fftbins=True)
    spec = np.fft.rfft(w * x, info.n_fft, axis=1) * (2.0 / w.sum())
    spec[:, 0] *= 0.5
    z = np.empty(draws)
    for i in range(draws):
        found = peaks.find_spectral_peaks(f, np.abs(spec[i]), info.bin_hz, info.resolution_hz, info.noise_spread_s,
                                          phase=np.angle(spec[i]), f_min_hz=5 * info.resolution_hz,
                                          sample_period_s=DT, gaps=gaps[i])
        j = int(np.argmin(np.abs(found["f_hz"] - f1[i])))
        z[i] = (found["f_hz"][j] - f1[i]) / found["f_unc_hz"][j]
    return z


def test_frequency_uncertainty_is_a_calibrated_one_sigma():
    # If f_unc is a calibrated 1 sigma, z is N(0, 1) and (M - 1) var(z) follows chi-square with
    # M - 1 degrees of freedom. The band holds 99.9 % of that distribution; with M = 600 draws it
    # is about [0.82, 1.20] in variance, so an f_unc 1.2 x too large (var / 1.44) or too small
    # (var x 1.44) falls outside it, as the last two asserts show on these same draws.
    z = calibration_draws()
    dof = z.size - 1
    lo, hi = scipy.stats.chi2.ppf([0.0005, 0.9995], dof) / dof
    var = float(np.var(z, ddof=1))
    assert lo < var < hi, (lo, var, hi)
    assert abs(np.mean(z)) < 3.0 / math.sqrt(z.size)
    for wrong in (1.2, 1.0 / 1.2):
        assert not lo < float(np.var(z / wrong, ddof=1)) < hi, wrong


@pytest.mark.parametrize("taper", spectrum.TAPERS)
def test_tapered_exponential_sums_are_the_direct_sums(taper):
    n = 1000
    m = np.arange(n)
    w = scipy.signal.get_window(taper, n, fftbins=True)
    z = np.array([-3e-3 + 0.2j, 2e-3 - 0.05j, 0.031j, -1e-4 + 0j, 0j, 2j * math.pi / n])
    s0, s1 = peaks.tapered_exponential_sums(z, n, taper)
    for i, zi in enumerate(z):
        e = np.exp(zi * m)
        assert abs(s0[i] - np.sum(w * e)) <= 1e-9 * np.sum(w)
        assert abs(s1[i] - np.sum(w * m * e)) <= 1e-9 * np.sum(w * m)


def test_decay_rate_follows_from_the_group_delay_of_a_damped_line():
    n, dt = 4000, 0.5
    t = np.arange(n) * dt
    for tau in (300.0, 1500.0, 8000.0, -3000.0):  # decaying, and one growing
        x = np.exp(-t / tau) * np.cos(2 * math.pi * 0.0713 * t + 0.4)
        found, info = fft_peaks(x, dt=dt, max_peaks=1)
        f, spec, _ = spectrum.amplitude_spectrum(x, dt)
        k = int(np.argmin(np.abs(f - found["f_hz"][0])))
        # The phase slope at the peak about the record's centre is -2 pi times the group delay.
        slope = np.angle(spec[k + 1] * np.conj(spec[k - 1]) * np.exp(2j * math.pi * (f[k + 1] - f[k - 1]) * n * dt / 2))
        offset = -slope / (2 * math.pi * (f[k + 1] - f[k - 1]))
        alpha = peaks.decay_rate_from_group_delay(offset, n, dt, "hann")[0]
        assert alpha == pytest.approx(1.0 / tau, rel=0.05, abs=2e-6)


def _rms_shift(x_of_phase, gaps=None, phases=48):
    """Rms over phases of (peak frequency with the perturbation - without), and the f_unc term it should match."""
    shifts = []
    for ph in np.linspace(0, 2 * math.pi, phases, endpoint=False):
        clean, perturbed = x_of_phase(ph)
        f_clean = fft_peaks(clean, max_peaks=1, sample_period_s=DT)[0]["f_hz"][0]
        shifts.append(fft_peaks(perturbed, max_peaks=1, sample_period_s=DT, gaps=gaps)[0]["f_hz"][0] - f_clean)
    return float(np.sqrt(np.mean(np.square(shifts))))


def test_gap_term_is_the_shift_that_filling_a_gap_gives():
    # One damped line, no noise; a 14-sample gap a quarter of the way into the record filled by
    # a straight line moves the peak. Over phases its rms is what the gap term predicts.
    t = np.arange(N) * DT
    n0, n1 = 2000, 2015
    m = np.arange(n0 + 1, n1)
    u = (m - n0) / (n1 - n0)

    def record(ph):
        x = 0.01 * np.exp(-t / 5000.0) * np.cos(2 * math.pi * 0.0432 * t + ph)
        y = x.copy()
        y[m] = (1 - u) * x[n0] + u * x[n1]
        return x, y

    gaps = np.array([[n0, n1]], dtype=float)
    x, _ = record(0.0)
    found, info = fft_peaks(x, max_peaks=1, sample_period_s=DT)
    f, spec, _ = spectrum.amplitude_spectrum(x, DT)
    k = int(np.argmax(np.abs(spec)))
    _, height, curv = peaks.interpolate_peak(np.abs(spec), k)
    alpha = np.array([1.0 / 5000.0])  # the line's decay rate and its group delay
    s0, s1 = peaks.tapered_exponential_sums(-alpha * DT + 0j, N, "hann")
    t_c = s1.real / s0.real * DT
    a_kappa = np.array([height * abs(curv) / info.bin_hz**2])
    _, own = peaks.line_sigma_hz(found["f_hz"], t_c, np.array([height]), a_kappa, alpha, N, DT, "hann", gaps)
    assert _rms_shift(record, gaps) == pytest.approx(own[0], rel=0.25)


def test_neighbour_term_is_the_shift_that_a_neighbouring_line_gives():
    # A line 8 resolution bins from a stronger one: its leakage moves the weaker peak by an
    # amount that depends on their relative phase; the rms over phases is the neighbour term.
    t = np.arange(N) * DT
    f1, f2 = 0.0432, 0.0432 + 8.0 / T

    def record(ph):
        x = 0.01 * np.cos(2 * math.pi * f1 * t + 0.3)
        return x, x + 0.03 * np.cos(2 * math.pi * f2 * t + ph)

    both, info = fft_peaks(record(0.0)[1], sample_period_s=DT)
    j = int(np.argmin(np.abs(both["f_hz"] - f1)))
    alone = fft_peaks(record(0.0)[0], max_peaks=1, sample_period_s=DT)[0]
    neighbour_term = math.sqrt(both["f_unc_hz"][j] ** 2 - alone["f_unc_hz"][0] ** 2)

    shifts = []
    for ph in np.linspace(0, 2 * math.pi, 48, endpoint=False):
        found = fft_peaks(record(ph)[1], sample_period_s=DT)[0]
        shifts.append(nearest(found["f_hz"], f1) - alone["f_hz"][0])
    assert float(np.sqrt(np.mean(np.square(shifts)))) == pytest.approx(neighbour_term, rel=0.25)


def test_window_start_spread_measures_a_drifting_line_and_is_small_for_a_steady_one():
    rng = np.random.default_rng(4)
    t = np.arange(N) * DT
    drift = 2.0e-8  # Hz/s: the line's frequency moves by 1.6 resolution bins over the record
    steady = 0.01 * np.cos(2 * math.pi * 0.0432 * t) + rng.normal(0, 1e-4, N)
    drifting = 0.01 * np.cos(2 * math.pi * (0.0432 * t + 0.5 * drift * t**2)) + rng.normal(0, 1e-4, N)
    tol = np.array([1.0 / T])
    quiet = peaks.window_start_spread(steady, DT, np.array([0.0432]), tol)[0]
    moving = peaks.window_start_spread(drifting, DT, np.array([0.0432 + drift * T / 2]), tol)[0]
    # Each sub-record sees the frequency at its centre; the 5 centres span 0.2 T evenly.
    want = drift * 0.2 * T * float(np.std(np.linspace(0, 1, 5), ddof=1))
    assert moving == pytest.approx(want, rel=0.2)
    assert quiet < 0.1 * want


def test_gap_error_spectrum_is_the_spectrum_of_the_filling_error_and_comes_out_of_the_floor():
    # A strong damped line, weak white noise and four 14-sample gaps filled by straight lines.
    # The modelled error spectrum is the spectrum of (filled - true record); the interpolation
    # error raises the spectrum's median above the white noise's, and with it removed the
    # floor is the white noise's again, which the noise term needs.
    rng = np.random.default_rng(12)
    t = np.arange(N) * DT
    sigma, f1, alpha, phase0 = 2e-4, 0.0813, 1.0 / 6000.0, 0.5
    true = np.exp(-alpha * t) * np.cos(2 * math.pi * f1 * t + phase0)
    x = true + rng.normal(0.0, sigma, N)
    rows = np.array([[700, 715], [2900, 2915], [5100, 5115], [7300, 7315]], dtype=float)
    filled, line = x.copy(), true.copy()
    for n0, n1 in rows.astype(int):
        m = np.arange(n0 + 1, n1)
        filled[m] = x[n0] + (m - n0) / (n1 - n0) * (x[n1] - x[n0])
        line[m] = true[n0] + (m - n0) / (n1 - n0) * (true[n1] - true[n0])
    w = scipy.signal.get_window("hann", N, fftbins=True)
    f, spec, info = spectrum.amplitude_spectrum(filled, DT)
    want = np.fft.rfft(w * (line - true), info.n_fft) * (2.0 / w.sum())
    probe = np.arange(1, f.size, 37)
    c = np.array([np.exp(1j * phase0) / w.sum()])  # C / sum(w) of the line Re(C exp((-alpha + 2 pi i f1) t))
    got = peaks.gap_error_spectrum(f[probe], np.array([f1]), np.array([alpha]), c, N, DT, "hann", rows)
    assert np.abs(got - want[probe]).max() < 1e-9 * np.abs(want).max()
    white = 2.0 * sigma * math.sqrt(np.sum(w**2)) / np.sum(w) * math.sqrt(math.log(2.0))  # a Rayleigh median
    floor = float(np.median(np.abs(spec[probe])))
    assert floor > 1.3 * white
    assert floor * peaks.white_floor_share(spec[probe], got) == pytest.approx(white, rel=0.1)


# ---- windows -----------------------------------------------------------------------------------


def test_short_gaps_are_filled_and_flagged_and_the_spin_estimated():
    t = np.arange(0.0, 3000.0)
    spin = 2 * math.pi * 0.0417
    wz = spin + 1e-7 * (t - 1500.0)
    keep = ~((t >= 1000) & (t < 1010))
    w = windows.make_window(t[keep], np.sin(0.2 * t[keep]), np.cos(0.2 * t[keep]), wz[keep], 500.0, 2000.0, 1.0)
    assert w.t.size == 2000 and np.all(np.diff(w.t) == 1.0)
    assert w.interpolated.sum() == 10
    assert np.all(w.interpolated[(w.t >= 1000) & (w.t < 1010)])
    # The spin rate is the fitted wz at the window's centre.
    assert w.spin.rate_hz == pytest.approx((spin + 1e-7 * (w.t_mid_s - 1500.0)) / (2 * math.pi), rel=1e-12)
    assert w.spin.drift_hz_per_s == pytest.approx(1e-7 / (2 * math.pi), rel=1e-6)
    assert abs(np.mean(w.rates["wz"])) < 1e-15  # the spin fit is the trend of wz


def test_off_grid_start_runs_the_grid_through_the_samples():
    t = np.arange(0.0, 3000.0)
    w = windows.make_window(t, np.sin(0.2 * t), np.cos(0.2 * t), np.full(t.size, 0.26), 500.4, 2000.0, 1.0)
    assert w.t[0] == 501.0 and not w.interpolated.any()


def test_linear_drift_is_removed_from_transverse_rates():
    t = np.arange(0.0, 4000.0)
    x = 3e-3 + 2e-7 * t + 1e-3 * np.sin(2 * math.pi * 0.05 * t)
    w = windows.make_window(t, x, x, np.full(t.size, 0.26), 0.0, 4000.0, 1.0)
    # The oscillation projects onto a line by about A / (w T^2) ~ 4e-9 rad/s^2: 2 % of the drift.
    assert w.trend["wx"][1] == pytest.approx(2e-7, rel=0.03)
    assert abs(np.mean(w.rates["wx"])) < 1e-9


# ---- bad input through the CLI: one line, exit code 2 -------------------------------------------


def canonical(path, t, spin_hz=0.0417, seed=0):
    rng = np.random.default_rng(seed)
    frame = pd.DataFrame({
        "t": t.astype(np.float64),
        "wx": damped_sum(t, MODES[:1]) + rng.normal(0, NOISE, t.size),
        "wy": rng.normal(0, NOISE, t.size),
        "wz": 2 * math.pi * spin_hz + rng.normal(0, NOISE, t.size),
    })
    meta = make_metadata(frame, source="surrogate", spacecraft="IKAROS", epoch_utc="2010-06-09T00:00:00Z",
                         raw_file="synthetic.csv")
    write_telemetry(frame, meta, path)
    return path


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def assert_bad_input(result, *words):
    assert result.exit_code == 2, result.output
    text = result.output + (result.stderr if hasattr(result, "stderr") else "")
    assert "error:" in text
    for w in words:
        assert w in text, text


@pytest.fixture()
def telemetry(tmp_path):
    return canonical(tmp_path / "tel.parquet", np.arange(0.0, 6000.0))


def test_window_outside_the_data_is_refused(telemetry, tmp_path):
    r = run("window", telemetry, "--start-s", 5000, "--duration-s", 3000, "--out", tmp_path / "w.parquet")
    assert_bad_input(r, "outside the data")
    assert not (tmp_path / "w.parquet").exists()


def test_window_too_short_for_the_resolution_says_the_length_needed(telemetry, tmp_path):
    assert run("window", telemetry, "--start-s", 0, "--duration-s", 1000, "--out", tmp_path / "w.parquet").exit_code == 0
    r = run("spectrum", tmp_path / "w.parquet", "--resolution-hz", 0.001, "--out", tmp_path / "s.parquet")
    assert_bad_input(r, "needs at least 2000 s")
    assert not (tmp_path / "s.parquet").exists()


def test_too_much_missing_data_is_refused(tmp_path):
    t = np.arange(0.0, 6000.0)
    keep = np.ones(t.size, bool)
    for start in range(100, 5900, 100):  # 20 s missing in every 100 s: 20 % of the window
        keep[(t >= start) & (t < start + 20)] = False
    tel = canonical(tmp_path / "holey.parquet", t[keep])
    r = run("window", tel, "--start-s", 0, "--duration-s", 5000, "--out", tmp_path / "w.parquet")
    assert_bad_input(r, "missing", "--max-missing")


def test_gap_longer_than_the_limit_is_refused(tmp_path):
    t = np.arange(0.0, 6000.0)
    tel = canonical(tmp_path / "gap.parquet", t[(t < 2000) | (t >= 2100)])
    r = run("window", tel, "--start-s", 1000, "--duration-s", 3000, "--out", tmp_path / "w.parquet")
    assert_bad_input(r, "gap of 100 s", "--max-gap-s")
    assert run("window", tel, "--start-s", 1000, "--duration-s", 3000, "--max-gap-s", 150, "--max-missing", 0.05,
               "--out", tmp_path / "w.parquet").exit_code == 0


def test_no_spin_to_normalise_by_is_refused(tmp_path):
    tel = canonical(tmp_path / "still.parquet", np.arange(0.0, 6000.0), spin_hz=0.0)
    assert run("window", tel, "--start-s", 0, "--duration-s", 5000, "--out", tmp_path / "w.parquet").exit_code == 0
    r = run("spectrum", tmp_path / "w.parquet", "--out", tmp_path / "s.parquet")
    assert_bad_input(r, "no spin to normalise by", "--spin-hz")
    ok = run("spectrum", tmp_path / "w.parquet", "--spin-hz", 0.0417, "--out", tmp_path / "s.parquet")
    assert ok.exit_code == 0, ok.output


def test_unknown_event_and_non_window_input_are_bad_input(telemetry, tmp_path):
    assert_bad_input(run("window", telemetry, "--event", "nope"), "no event named")
    assert_bad_input(run("spectrum", telemetry), "not a window file")


# ---- the CLI chain on a synthetic window -------------------------------------------------------


def test_cli_chain_writes_declared_schemas_with_units(telemetry, tmp_path):
    assert run("window", telemetry, "--start-s", 0, "--duration-s", 5000, "--out", tmp_path / "w.parquet").exit_code == 0
    frame, wmeta = read_window(tmp_path / "w.parquet")
    assert list(frame.columns) == ["t", "wx", "wy", "wz", "interpolated"]
    assert wmeta["columns"]["wx"] == "rad/s" and wmeta["source"] == "surrogate"
    assert wmeta["spin_rate_hz"] == pytest.approx(0.0417, rel=1e-5)
    assert run("spectrum", tmp_path / "w.parquet", "--out", tmp_path / "s.parquet").exit_code == 0
    spec, smeta = read_spectrum(tmp_path / "s.parquet")
    assert list(spec.columns) == ["f_hz", "f_norm", "amp_wx", "phase_wx", "amp_wy", "phase_wy"]
    np.testing.assert_allclose(spec["f_norm"], spec["f_hz"] / smeta["spin_rate_hz"])
    r = run("peaks", tmp_path / "s.parquet", "--modal", tmp_path / "w.parquet", "--json", "--out", tmp_path / "p.csv")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.output)
    assert doc["columns"]["f_hz"] == "Hz" and doc["columns"]["amplitude"] == "rad/s"
    top = doc["peaks"][0]
    assert abs(top["f_hz"] - MODES[0][0]) < 0.1 / 5000.0
    assert top["f_norm"] == pytest.approx(top["f_hz"] / doc["spin_rate_hz"])
    assert top["mode_zeta"] == pytest.approx(MODES[0][1], rel=0.2)
    csv = pd.read_csv(tmp_path / "p.csv", comment="#")
    assert list(csv.columns[:6]) == list(peaks.PEAK_COLUMNS)
    welch = run("spectrum", tmp_path / "w.parquet", "--method", "welch", "--out", tmp_path / "sw.parquet")
    assert welch.exit_code == 0, welch.output
    assert run("peaks", tmp_path / "sw.parquet").exit_code == 0
