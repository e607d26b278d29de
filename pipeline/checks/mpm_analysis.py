"""Pure functions the MPM checks use: mesh mass moments, FMM modes of a mesh, spectral peaks and modes."""

from __future__ import annotations

import math

import numpy as np

from scipy.optimize import least_squares

from spinsail.pipeline.analysis.peaks import find_spectral_peaks, interpolate_peak
from spinsail.pipeline.analysis.spectrum import amplitude_spectrum
from spinsail.pipeline.compare.match import assign_modes
from spinsail.sim.fmm import FmmParams, modes
from spinsail.sim.mpm.mesh import Mesh

# Zero-padding factor of the peak search: the peak is then refined by a parabola through
# the three highest log-magnitude bins, far finer than the 1/T bin width for one clean line.
PEAK_PAD = 8


def mesh_moments(mesh: Mesh, x: np.ndarray | None = None, ra: float | None = None) -> dict[str, float]:
    """I1, I2, I3 [kg m^2] of the sail particles at ``x`` (default: the flat mesh) about hinge ``ra``."""
    x = mesh.x0 if x is None else x
    ra = mesh.attachment_radius_m if ra is None else ra
    r = np.hypot(x[:, 0], x[:, 1])
    m = mesh.mass
    return {"i1": float(np.sum(m * r * r)), "i2": float(np.sum(m * r * (r - ra))),
            "i3": float(np.sum(m * (r - ra) ** 2))}


def fmm_modes_of_mesh(mesh: Mesh, x: np.ndarray | None = None, ra: float | None = None,
                      exact: bool = False) -> tuple[float, float, float]:
    """(B0, B1, B2) of the FMM fed with this mesh's own masses (body inertia from the mesh)."""
    mo = mesh_moments(mesh, x, ra)
    ix, iz = mesh.body_inertia_kg_m2[0], mesh.body_inertia_kg_m2[2]
    p = FmmParams.from_inertia(ix, iz, mo["i1"], mo["i2"], ra_m=ra or mesh.attachment_radius_m,
                               i3=mo["i3"] if exact else None)
    return modes(p).as_tuple()


def rigid_nutation(mesh: Mesh, x: np.ndarray | None = None) -> float:
    """(J - I) / I of the whole craft taken rigid, with particles at ``x`` (about the spin axis, X)."""
    x = mesh.x0 if x is None else x
    m = mesh.mass
    j = mesh.body_inertia_kg_m2[2] + float(np.sum(m * (x[:, 0] ** 2 + x[:, 1] ** 2)))
    i = mesh.body_inertia_kg_m2[0] + float(np.sum(m * (x[:, 1] ** 2 + x[:, 2] ** 2)))
    return (j - i) / i


def band_peak(t: np.ndarray, x: np.ndarray, f_lo: float, f_hi: float) -> tuple[float, float]:
    """(frequency [Hz], amplitude) of the highest peak of x's spectrum in [f_lo, f_hi] [Hz].

    Uses the pipeline's own stages: :func:`pipeline.analysis.spectrum.amplitude_spectrum`
    (Hann taper, zero padded) and :func:`pipeline.analysis.peaks.interpolate_peak` (log
    parabola). ``t`` must be evenly spaced [s]; the mean is removed first.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float) - np.mean(x)
    dt = float(np.median(np.diff(t)))
    f, spec, _ = amplitude_spectrum(x, dt, taper="hann", pad=PEAK_PAD)
    amp = np.abs(spec)
    sel = np.nonzero((f >= f_lo) & (f <= f_hi))[0]
    if sel.size < 3:
        raise ValueError(f"band [{f_lo}, {f_hi}] Hz holds fewer than 3 spectral lines")
    k = int(sel[np.argmax(amp[sel])])
    delta, height, _ = interpolate_peak(amp, k)
    return float(f[k] + delta * (f[1] - f[0])), height


def mode_peaks_of(t: np.ndarray, x: np.ndarray, spin_hz: float, modes: dict[str, float], tolerance: float
                  ) -> tuple[float, ...]:
    """Each mode's measured counterpart [f / f_spin] in the spectrum of x: the highest peak assigned to it.

    The spectrum is the pipeline's (Hann, zero padded PEAK_PAD times, mean removed); its peaks are
    assigned by :func:`spinsail.pipeline.compare.match.assign_modes` (strategy "highest"). NaN where a mode
    has no peak within ``tolerance``.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float) - np.mean(x)
    dt = float(np.median(np.diff(t)))
    f, spec, info = amplitude_spectrum(x, dt, taper="hann", pad=PEAK_PAD)
    found = find_spectral_peaks(f, np.abs(spec), info.bin_hz, info.resolution_hz, info.noise_spread_s,
                                taper="hann", f_min_hz=2.0 * info.resolution_hz, floor_factor=3.0,
                                rel_prominence=1e-4, max_peaks=50)
    f_norm = found["f_hz"] / spin_hz
    a = assign_modes(f_norm, modes, amplitude=found["amplitude"], strategy="highest", tolerance=tolerance)
    return tuple(a.mode_f_norm(f_norm).values())


def compare_modes(modes: dict[str, float], peaks: list[dict], reference: list[dict] | None = None,
                  tol_rel: float = 0.03, search_rel: float = 0.06) -> list[dict]:
    """One row per mode: a run's peak for it, its relative error, and against a reference run.

    Parameters
    ----------
    modes : mode name -> f_norm [1] (e.g. the FMM's B1, B2).
    peaks : the run's peak records (``f_norm`` [1], ``amplitude`` [rad/s]) as the peaks stage writes them.
    reference : another run's peak records (e.g. plume off), or None.
    tol_rel : a mode passes if its peak is within this relative error [1].
    search_rel : the assignment tolerance: peaks further than this from every mode are not assigned [1].

    Returns
    -------
    rows with mode, fmm_f_norm, f_norm, rel_error, amplitude, passed and, with a reference,
    ref_f_norm, ref_amplitude, amplitude_ratio (run / reference) and f_shift_rel (run / reference - 1).
    """
    def pick(records: list[dict]) -> dict[str, dict | None]:
        f = np.array([r["f_norm"] for r in records], dtype=float)
        amp = np.array([r["amplitude"] for r in records], dtype=float)
        a = assign_modes(f, modes, amplitude=amp, strategy="highest", tolerance=search_rel)
        return {m: (records[i] if i is not None else None) for m, i in a.chosen.items()}

    run = pick(peaks)
    ref = pick(reference) if reference is not None else {}
    rows = []
    for name, f in modes.items():
        p = run[name]
        row = {"mode": name, "fmm_f_norm": float(f), "f_norm": None, "rel_error": None, "amplitude": None,
               "passed": False}
        if p is not None:
            err = p["f_norm"] / f - 1.0
            row.update(f_norm=float(p["f_norm"]), rel_error=float(err), amplitude=float(p["amplitude"]),
                       passed=bool(abs(err) <= tol_rel))
        if reference is not None:
            r = ref[name]
            row.update(ref_f_norm=None if r is None else float(r["f_norm"]),
                       ref_amplitude=None if r is None else float(r["amplitude"]),
                       amplitude_ratio=None if (r is None or p is None) else float(p["amplitude"] / r["amplitude"]),
                       f_shift_rel=None if (r is None or p is None) else float(p["f_norm"] / r["f_norm"] - 1.0))
        rows.append(row)
    return rows


def sine_frequency(t: np.ndarray, x: np.ndarray, f_guess: float) -> float:
    """Frequency [Hz] of a least-squares fit x = a cos(2 pi f t) + b sin(2 pi f t) + c, from ``f_guess``."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)

    def resid(p):
        w = 2 * np.pi * p[0]
        return p[1] * np.cos(w * t) + p[2] * np.sin(w * t) + p[3] - x

    w0 = 2 * np.pi * f_guess
    basis = np.stack([np.cos(w0 * t), np.sin(w0 * t), np.ones_like(t)], axis=1)
    coef = np.linalg.lstsq(basis, x, rcond=None)[0]
    sol = least_squares(resid, np.concatenate([[f_guess], coef]), x_scale="jac")
    return float(sol.x[0])


def relative_drift(series: np.ndarray) -> float:
    """max |s - s0| / |s0| of a series (of scalars or rows of vectors)."""
    s = np.asarray(series, dtype=float)
    if s.ndim == 1:
        return float(np.max(np.abs(s - s[0])) / abs(s[0]))
    return float(np.max(np.linalg.norm(s - s[0], axis=1)) / np.linalg.norm(s[0]))


def spin_rate_hz(wz: np.ndarray) -> float:
    """Mean spin rate [Hz] from body-frame wz samples [rad/s]."""
    return float(np.mean(wz)) / (2.0 * math.pi)
