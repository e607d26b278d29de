"""make bench-spectrum: spectrum + peaks of a 10^7-sample window, as a ratio to numpy.fft.rfft of the same array.

The spectrum step is what `spinsail spectrum` computes per axis with its defaults
(Hann taper, zero padding x2, amplitude and phase; also timed unpadded); the peaks step is
`spinsail peaks`' picking (noise floor, prominence, side-lobe screen, sub-bin
frequency, uncertainty). The reference is one numpy.fft.rfft of the same,
unpadded, untapered array. Each is timed as the best of a few repeats. Target:
ratio under 3. Prints BENCH lines at the end.

A record padded x2 is transformed as two half-size FFTs, side by side on two threads
when two CPUs are free (numba's loops use them too); the figure on one thread is
printed as well, so that the gain of each part can be seen.
"""

from __future__ import annotations

import argparse
import math
import time

import numba
import numpy as np

from spinsail.pipeline.analysis import peaks, spectrum


def signal(n: int, dt: float, seed: int = 0) -> np.ndarray:
    """IKAROS-like transverse rate [rad/s]: three damped modes plus white noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    x = rng.normal(0.0, 5e-5, n)
    for f, zeta, a in ((0.0371, 1e-6, 0.02), (0.0626, 2e-6, 0.003), (0.0830, 1.5e-6, 0.002)):
        x += a * np.exp(-zeta * 2 * math.pi * f * t) * np.cos(2 * math.pi * f * t)
    return x


def spectrum_and_peaks(x: np.ndarray, dt: float, pad: float = spectrum.DEFAULT_PAD) -> dict:
    f, spec, info = spectrum.amplitude_spectrum(x, dt, pad=pad)
    amp, phase = np.abs(spec), np.angle(spec)
    return peaks.find_spectral_peaks(f, amp, info.bin_hz, info.resolution_hz, info.noise_spread_s, phase=phase,
                                     f_min_hz=5 * info.resolution_hz)


def best_of(fn, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=10_000_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    dt = 1.0
    x = signal(args.samples, dt)
    found = spectrum_and_peaks(x, dt)  # warm-up, and a check that the modes are found
    t_rfft = best_of(lambda: np.fft.rfft(x), args.repeats)
    t_ours = best_of(lambda: spectrum_and_peaks(x, dt), args.repeats)
    t_unpadded = best_of(lambda: spectrum_and_peaks(x, dt, pad=1), args.repeats)
    threads = spectrum._fft_workers()
    spectrum.FFT_WORKERS, numba_threads = 1, numba.get_num_threads()
    numba.set_num_threads(1)
    t_one = best_of(lambda: spectrum_and_peaks(x, dt), args.repeats)
    spectrum.FFT_WORKERS = None
    numba.set_num_threads(numba_threads)
    print(f"window of {args.samples} samples: peaks at {', '.join(f'{v:.6f}' for v in found['f_hz'][:5])} Hz")
    print(f"numpy.fft.rfft: {t_rfft:.3f} s; spectrum + peaks: {t_ours:.3f} s (pad {spectrum.DEFAULT_PAD:g}), "
          f"{t_unpadded:.3f} s (pad 1); {threads} threads; on one thread {t_one:.3f} s (pad 2)")
    print(f"BENCH spectrum_peaks_seconds {t_ours:.4f} s")
    print(f"BENCH rfft_seconds {t_rfft:.4f} s")
    print(f"BENCH spectrum_peaks_over_rfft {t_ours / t_rfft:.3f} ratio")
    print(f"BENCH spectrum_peaks_unpadded_over_rfft {t_unpadded / t_rfft:.3f} ratio")
    print(f"BENCH spectrum_peaks_one_thread_over_rfft {t_one / t_rfft:.3f} ratio")


if __name__ == "__main__":
    main()
