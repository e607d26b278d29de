"""Modal estimation by the matrix pencil method: frequency and damping ratio of each mode.

A second estimator beside FFT peak picking, run on the same window. The signal is
modelled as a sum of damped exponentials ``x[n] = sum_k c_k z_k^n`` (Hua & Sarkar's
total-least-squares matrix pencil): the right singular vectors of the Hankel
matrix of x span the signal subspace, whose shift invariance gives the z_k.
Then ``s_k = ln(z_k) / dt``, ``f_k = Im(s_k) / 2 pi`` (damped frequency) and the
damping ratio ``zeta_k = -Re(s_k) / |s_k|``.

To keep the SVD small the window is averaged over blocks of q samples before
the pencil. A block mean is a linear filter followed by sub-sampling, and a
linear filter maps a damped exponential onto the same exponential (with another
complex amplitude), so frequencies and damping are unchanged; only the first
block carries the filter's start-up. q is chosen so that the highest frequency
asked for stays below 0.8 of the new Nyquist frequency.

Pure functions of arrays and floats.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import scipy.linalg
from threadpoolctl import ThreadpoolController

from spinsail.core.errors import InputError

DEFAULT_MAX_SAMPLES = 1500  # samples entering the pencil after block averaging (SVD cost grows as N^3)
EXTRA_MODES = 6  # extra pencil order to soak up noise and trend residue; the strongest modes are reported
NYQUIST_MARGIN = 0.8


@functools.cache
def _blas_controller() -> ThreadpoolController:
    """The process's thread pools, found once (finding them scans the loaded libraries; BLAS is loaded by now)."""
    return ThreadpoolController()


def matrix_pencil(x: np.ndarray, dt: float, order: int, pencil: int | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Poles and residues of x (real or complex) sampled every dt [s]: (s_k [1/s, complex], c_k).

    ``x[n] ~ sum_k c_k exp(s_k n dt)``. ``order`` is the number of exponentials (a real
    sinusoid needs two); ``pencil`` the pencil parameter L (default N // 3).
    """
    x = np.asarray(x)
    n = x.size
    if pencil is None:
        pencil = n // 3
    if not order < pencil < n - order:
        raise InputError(f"matrix pencil: {n} samples cannot carry {order} exponentials; give a longer window")
    hankel = np.lib.stride_tricks.sliding_window_view(x, pencil + 1)  # (n - L, L + 1), rows x[i : i + L + 1]
    # One BLAS thread: problems of this size gain nothing from threads and lose badly when cores are shared.
    with _blas_controller().limit(limits=1, user_api="blas"):
        _, _, vh = scipy.linalg.svd(hankel, full_matrices=False, check_finite=False, lapack_driver="gesdd")
        v = vh[:order].T  # conj of the signal-subspace basis; shift-invariant like the Vandermonde columns
        z = scipy.linalg.eigvals(np.linalg.pinv(v[:-1]) @ v[1:]).astype(np.complex128)
        vander = z[np.newaxis, :] ** np.arange(n)[:, np.newaxis]
        c, *_ = np.linalg.lstsq(vander, x.astype(np.complex128), rcond=None)
    return np.log(z) / dt, c


def modal_parameters(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(damped frequency f [Hz], damping ratio zeta [1]) of continuous-time poles s [1/s]."""
    f = s.imag / (2.0 * math.pi)
    zeta = -s.real / np.maximum(np.abs(s), np.finfo(float).tiny)
    return f, zeta


def block_average(x: np.ndarray, q: int) -> np.ndarray:
    """Means of consecutive blocks of q samples (a trailing partial block is dropped)."""
    m = x.size // q
    return x[: m * q].reshape(m, q).mean(axis=1)


def estimate_modes(x: np.ndarray, dt: float, f_max_hz: float, n_modes: int,
                   max_samples: int = DEFAULT_MAX_SAMPLES) -> dict[str, np.ndarray]:
    """The ``n_modes`` strongest oscillatory modes of a real signal x below f_max_hz.

    Returns arrays ``f_hz`` (> 0), ``zeta``, ``amplitude`` (|2 c| at the window start,
    unit of x) and ``energy`` (sum of the mode's squared samples), strongest first.
    """
    x = np.asarray(x, dtype=np.float64)
    if n_modes < 1:
        raise InputError(f"modal estimate: ask for at least one mode (got {n_modes})")
    if f_max_hz <= 0 or f_max_hz * dt >= 0.5:
        raise InputError(f"modal estimate: f_max {f_max_hz:g} Hz must lie in (0, {0.5 / dt:g}) Hz")
    q = max(1, int(NYQUIST_MARGIN / (2.0 * f_max_hz * dt)))
    q = min(q, max(1, x.size // (4 * (n_modes + EXTRA_MODES))))
    y = block_average(x, q)
    if y.size > max_samples:
        y = y[:max_samples]  # the start of an event window carries most of the decaying modes
    dtq = q * dt
    order = 2 * (n_modes + EXTRA_MODES)
    s, c = matrix_pencil(y, dtq, order)
    f, zeta = modal_parameters(s)
    # A block mean maps c z1^n onto c gain zq^m with gain = (1 - z1^q) / (q (1 - z1)); undo it for amplitudes.
    z1 = np.exp(s * dt)
    gain = np.where(np.abs(1 - z1) > 1e-12, (1 - z1**q) / (q * np.where(np.abs(1 - z1) > 1e-12, 1 - z1, 1)), 1.0)
    c0 = c / gain
    growth = np.abs(np.exp(s * dtq)) ** 2
    m = y.size
    energy = q * np.abs(c) ** 2 * np.where(np.abs(growth - 1) > 1e-12,
                                           (1 - growth**m) / np.where(np.abs(growth - 1) > 1e-12, 1 - growth, 1), m)
    # A real mode is a conjugate pair: keep the positive-frequency member, twice its amplitude.
    ok = (f > 0) & (f <= f_max_hz) & (zeta > -0.01) & (zeta < 0.5)
    order_by = np.argsort(energy[ok])[::-1][:n_modes]
    return {
        "f_hz": f[ok][order_by],
        "zeta": zeta[ok][order_by],
        "amplitude": 2.0 * np.abs(c0[ok][order_by]),
        "energy": 2.0 * energy[ok][order_by],
    }


def autocorrelation(x: np.ndarray, n_lags: int) -> np.ndarray:
    """Unbiased autocorrelation of x (its mean removed) at lags 0 .. n_lags - 1 samples, by FFT."""
    x = np.asarray(x, dtype=np.float64) - float(np.mean(x))
    n = x.size
    if not 0 < n_lags <= n:
        raise InputError(f"autocorrelation: {n_lags} lags of {n} samples; give 1 to {n} lags")
    power = np.abs(np.fft.rfft(x, 2 * n)) ** 2
    return np.fft.irfft(power, 2 * n)[:n_lags] / (n - np.arange(n_lags))


def ambient_correlation(x: np.ndarray, lag_fraction: float = 1.0 / 3.0) -> np.ndarray:
    """The autocorrelation of x over its first ``lag_fraction`` of lags: what :func:`estimate_modes`
    is run on for a randomly forced response.

    The natural excitation technique (James, Carne & Lauffer 1995): under random forcing the
    response's correlation function is a sum of the modes' free decays, with the modes' own
    frequencies and damping, where a pencil on the response itself sees a nearly undamped
    stretch of a random line. On a free decay the correlation keeps the poles too. The
    amplitudes a pencil finds in it are the correlation's (unit of x squared), not the response's.
    """
    return autocorrelation(x, max(2, int(lag_fraction * np.asarray(x).size)))


def match_modes(peak_f_hz: np.ndarray, tolerance_hz: np.ndarray, modes: dict[str, np.ndarray]
                ) -> dict[str, np.ndarray]:
    """For each FFT peak, the nearest mode within its tolerance: arrays mode_f_hz, mode_zeta (nan if none)."""
    peak_f_hz = np.asarray(peak_f_hz, dtype=np.float64)
    out_f = np.full(peak_f_hz.size, np.nan)
    out_z = np.full(peak_f_hz.size, np.nan)
    if modes["f_hz"].size:
        for i, (fp, tol) in enumerate(zip(peak_f_hz, np.broadcast_to(tolerance_hz, peak_f_hz.shape), strict=True)):
            j = int(np.argmin(np.abs(modes["f_hz"] - fp)))
            if abs(modes["f_hz"][j] - fp) <= tol:
                out_f[i], out_z[i] = modes["f_hz"][j], modes["zeta"][j]
    return {"mode_f_hz": out_f, "mode_zeta": out_z}
