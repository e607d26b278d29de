"""Figures like the paper's Figs. 7, 8, 14 and 15, spectrograms, the mode diagram and the sail mesh.

The plotting functions take arrays and return a matplotlib Figure; `save` writes it
atomically as PNG. `event_figures` and `mesh_figure` read products (telemetry, spectra,
MPM snapshots) and save the figures of one event.
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy import signal  # noqa: E402

from spinsail.core.atomic import atomic_path  # noqa: E402
from spinsail.core.errors import InputError  # noqa: E402
from spinsail.core.schemas import FIGURE_RATE_SCALES, FIGURE_RATE_UNITS  # noqa: E402
from spinsail.core.inputs import input_file  # noqa: E402
from spinsail.core.telemetry import read_telemetry  # noqa: E402
from spinsail.core.telemetry import source_label as canonical_label  # noqa: E402
from spinsail.pipeline.analysis import guards  # noqa: E402
from spinsail.pipeline.analysis.chain import read_peaks, read_spectrum  # noqa: E402
from spinsail.pipeline.compare import fmmtables  # noqa: E402
from spinsail.pipeline.report import bands  # noqa: E402
from spinsail.sim import fmm  # noqa: E402

RAD_TO_DEG = 180.0 / np.pi
# The unit rates and their spectra are drawn in: one unit across an event's figures.
RATE_UNITS = FIGURE_RATE_SCALES
DEFAULT_RATE_UNIT = FIGURE_RATE_UNITS[0]
# A spacing beyond this multiple of the median is a data gap: lines break there.
GAP_FACTOR = 1.5
# A spectrogram segment that holds a data gap longer than this many spin periods is left blank:
# a straight bridge over a good part of an oscillation's period spreads a stripe over every
# frequency. Shorter gaps are bridged, as the spectrum stage does.
BRIDGED_GAP_SPIN_PERIODS = 0.1


def rate_scale(rate_unit: str) -> float:
    """The factor from rad/s to ``rate_unit`` (one of RATE_UNITS); ValueError naming the choices."""
    if rate_unit not in RATE_UNITS:
        raise ValueError(f"rate_unit {rate_unit!r}: give one of {', '.join(RATE_UNITS)}")
    return RATE_UNITS[rate_unit]
# A model's modes in its order (the FMM's B0, B1, B2); further modes are drawn in OTHER_MODE_COLOUR.
MODE_COLOURS = ("tab:red", "tab:green", "tab:purple")
OTHER_MODE_COLOUR = "tab:blue"
SWEEP_COLOURS = ("C0", "C1", "C2")


def save(fig, path: Path, dpi: int = 110) -> Path:
    # Fixed metadata: the same figure gives the same bytes (no creation date).
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi, metadata={"Software": None})
    plt.close(fig)
    return path


@dataclass(frozen=True)
class RateSeries:
    """One source's body rates through an event, on the time axis of the event.

    t_s: time since the event [s] (t = 0 at the event); wx, wy, wz: body rates [rad/s];
    window_s: the analysis window (start, end) [s since the event], or None; pulses_s: the
    thruster firings (start, end) [s since the event], shaded on the rates and spectrograms.
    """

    label: str
    t_s: np.ndarray
    wx: np.ndarray
    wy: np.ndarray
    wz: np.ndarray
    window_s: tuple[float, float] | None = None
    pulses_s: tuple[tuple[float, float], ...] = ()


def pulse_intervals(t_s: np.ndarray, flag: np.ndarray) -> tuple[tuple[float, float], ...]:
    """The (start, end) [s] of each run of samples with ``flag`` > 0 (a thruster_flag channel); a
    run ends one sample spacing after its last flagged sample."""
    on = np.asarray(flag, dtype=np.float64) > 0
    if not on.any():
        return ()
    dt = float(np.median(np.diff(t_s))) if t_s.size > 1 else 0.0
    edges = np.diff(np.concatenate(([0], on.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return tuple((float(t_s[a]), float(t_s[b]) + dt) for a, b in zip(starts, ends))


def gap_breaks(t: np.ndarray, *ys: np.ndarray) -> tuple[np.ndarray, ...]:
    """``t`` and ``ys`` with a NaN inserted after each sample followed by a data gap (a spacing
    beyond GAP_FACTOR times the median), so that a line plot breaks there instead of bridging it."""
    if t.size < 3:
        return (t, *ys)
    dt = np.diff(t)
    after = np.flatnonzero(dt > GAP_FACTOR * float(np.median(dt))) + 1
    if after.size == 0:
        return (t, *ys)
    return tuple(np.insert(np.asarray(a, dtype=np.float64), after, np.nan) for a in (t, *ys))


def _shade_pulses(ax, pulses_s, label: bool, ymin: float = 0.0) -> None:
    """Each firing shaded over its span, and a tick along the panel's top edge that stays visible
    when a pulse is far narrower than a pixel of a long time axis."""
    if not pulses_s:
        return
    for a, b in pulses_s:
        ax.axvspan(a, b, ymin=ymin, color="tab:orange", alpha=0.35, lw=0)
    mids = [0.5 * (a + b) for a, b in pulses_s]
    ax.vlines(mids, 0.93, 1.0, transform=ax.get_xaxis_transform(), color="tab:orange", lw=1.5,
              label="thruster firing" if label else None)


@dataclass(frozen=True)
class SpectrumSeries:
    """One source's amplitude spectrum of wx with its detected peaks and, for an MPM ensemble, its spread.

    f_hz [Hz], amp [rad/s]; spin_hz: the spin rate the spectrum is normalised by [Hz];
    peaks_f_hz [Hz], peaks_amp [rad/s], peaks_rank: the detected peaks; spread: (f [Hz], lowest,
    highest amplitude [rad/s] across the ensemble's members), or None.
    """

    label: str
    f_hz: np.ndarray
    amp: np.ndarray
    spin_hz: float
    peaks_f_hz: np.ndarray = field(default_factory=lambda: np.empty(0))
    peaks_amp: np.ndarray = field(default_factory=lambda: np.empty(0))
    peaks_rank: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=int))
    spread: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def envelope(t: np.ndarray, y: np.ndarray, bins: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(bin centre, lowest, highest ``y``) in ``bins`` equal spans of ``t``; the samples themselves if fewer than 2 per bin.

    Over a span much longer than an oscillation's period a line plot fills its whole band with
    ink; the envelope shows what is readable at that scale, the amplitude against time.
    """
    if t.size < 2 * bins:
        return t, y, y
    edges = np.linspace(t[0], t[-1], bins + 1)
    index = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, bins - 1)
    lo = np.full(bins, np.inf)
    hi = np.full(bins, -np.inf)
    np.minimum.at(lo, index, y)
    np.maximum.at(hi, index, y)
    empty = ~np.isfinite(lo)  # a bin inside a data gap: NaN, so that the band breaks there
    lo[empty] = np.nan
    hi[empty] = np.nan
    centre = 0.5 * (edges[:-1] + edges[1:])
    return centre, lo, hi


ENVELOPE_BINS = 600  # about one bin per pixel column of the panel
# Up to this many spin periods across the panel, wx and wy are drawn as lines; beyond, as their envelope.
MAX_LINE_PERIODS = 120.0
ZOOM_SPIN_PERIODS = 8.0  # the zoom panel spans this many spin periods from the window's start


def _shows_event(t_s: np.ndarray) -> bool:
    """Whether t = 0 (the event) is within the span, or at its start (an MPM run starts at its event)."""
    return bool(t_s.size) and t_s[0] - 0.01 * float(np.ptp(t_s)) <= 0 <= t_s[-1]


def _zoom_span(r: RateSeries) -> tuple[float, float]:
    spin_rad_s = float(np.nanmedian(np.abs(r.wz))) if r.wz.size else 0.0
    start = r.window_s[0] if r.window_s is not None else (0.0 if r.t_s.size and r.t_s[0] <= 0 <= r.t_s[-1]
                                                         else float(r.t_s[0]) if r.t_s.size else 0.0)
    length = ZOOM_SPIN_PERIODS * 2 * np.pi / spin_rad_s if spin_rad_s > 0 else 0.05 * float(np.ptp(r.t_s) or 1.0)
    if r.window_s is not None:
        length = min(length, r.window_s[1] - r.window_s[0])
    return start, start + length


def spin_mean(t: np.ndarray, wz: np.ndarray) -> np.ndarray:
    """wz averaged over one spin period about each sample (NaN kept out): the spin rate's own
    changes, without the sensor's quantisation and the flap modes, which fill a line plot of wz
    over thousands of seconds with a solid band."""
    if wz.size < 3:
        return wz
    spin_hz = float(np.nanmedian(np.abs(wz))) / (2 * np.pi)
    dt = float(np.nanmedian(np.diff(t)))
    n = int(round(1.0 / (spin_hz * dt))) if spin_hz > 0 and dt > 0 else 1
    n = max(1, min(n, wz.size))
    ok = np.isfinite(wz)
    kernel = np.ones(n)
    total = np.convolve(np.where(ok, wz, 0.0), kernel, mode="same")
    count = np.convolve(ok.astype(np.float64), kernel, mode="same")
    return np.where(count > 0, total / np.maximum(count, 1.0), np.nan)


def body_rates(series: Sequence[RateSeries], title: str, rate_unit: str = DEFAULT_RATE_UNIT,
               time_label: str = "time since the event [s]"):
    """Body rates through an event (Figs. 7, 14), against time since the event, in ``rate_unit``.

    Per source: the spin rate wz on top (its mean over each spin period as a line, the samples'
    range per bin shaded); below, wx and wy over the whole span as their envelope (lowest and
    highest per bin), and beside it a zoom of a few spin periods from the analysis window's
    start, where the oscillation itself is seen. The analysis window and the thruster firings
    are shaded; lines break at data gaps.
    """
    k_unit = rate_scale(rate_unit)
    fig = plt.figure(figsize=(9.5, 5.4 * len(series)))
    grid = fig.add_gridspec(2 * len(series), 3, hspace=0.55, wspace=0.3)
    for k, r in enumerate(series):
        ax_z = fig.add_subplot(grid[2 * k, :])
        ax_xy = fig.add_subplot(grid[2 * k + 1, :2], sharex=ax_z)
        ax_zoom = fig.add_subplot(grid[2 * k + 1, 2])
        tz, zl, zh = envelope(r.t_s, r.wz * k_unit, ENVELOPE_BINS)
        if tz is not r.t_s:
            ax_z.fill_between(tz, zl, zh, color="0.75", lw=0, label="ωz, range per bin")
        tm, zm = gap_breaks(r.t_s, spin_mean(r.t_s, r.wz) * k_unit)
        ax_z.plot(tm, zm, color="k", lw=0.9, label="ωz, mean over a spin period")
        if np.isfinite(zm).any():
            lo, hi = np.nanmin(zm), np.nanmax(zm)
            pad = max(0.1 * (hi - lo), 1e-3 * max(abs(hi), abs(lo)), 1e-12)
            ax_z.set_ylim(lo - pad, hi + pad)  # the spin's own change, not the noise band, sets the scale
        ax_z.set_ylabel(f"ωz [{rate_unit}]")
        ax_z.set_title(f"{title}: {r.label}", fontsize=11)
        ax_z.legend(loc="upper right", fontsize=7)
        spin_hz = float(np.nanmedian(np.abs(r.wz))) / (2 * np.pi) if r.wz.size else 0.0
        periods = spin_hz * float(np.ptp(r.t_s)) if r.t_s.size else 0.0
        for name, y, colour in (("ωx", r.wx, "tab:blue"), ("ωy", r.wy, "tab:orange")):
            if periods > MAX_LINE_PERIODS:
                tc, lo, hi = envelope(r.t_s, y * k_unit, ENVELOPE_BINS)
                ax_xy.fill_between(tc, lo, hi, color=colour, alpha=0.45, lw=0, label=f"{name} (envelope)")
            else:
                ax_xy.plot(*gap_breaks(r.t_s, y * k_unit), lw=0.6, color=colour, label=name)
        z0, z1 = _zoom_span(r)
        inside = (r.t_s >= z0) & (r.t_s <= z1)
        ax_zoom.plot(*gap_breaks(r.t_s[inside], r.wx[inside] * k_unit), lw=0.9, color="tab:blue", label="ωx")
        ax_zoom.plot(*gap_breaks(r.t_s[inside], r.wy[inside] * k_unit), lw=0.9, color="tab:orange", label="ωy")
        ax_zoom.set_title("zoom: window start", fontsize=9)
        ax_zoom.set_xlabel(time_label)
        ax_xy.set_ylabel(f"ωx, ωy [{rate_unit}]")
        ax_xy.set_xlabel(time_label)
        for ax in (ax_z, ax_xy, ax_zoom):
            ax.grid(alpha=0.3)
            if r.window_s is not None:
                ax.axvspan(*r.window_s, color="tab:green", alpha=0.12, lw=0,
                           label="analysis window" if ax is ax_xy else None)
            _shade_pulses(ax, r.pulses_s, ax is ax_xy)
            if _shows_event(r.t_s):
                ax.axvline(0.0, color="tab:red", ls="--", lw=1, label="event" if ax is ax_xy else None)
        ax_zoom.set_xlim(z0, z1)
        ax_xy.legend(loc="upper right", fontsize=8, ncol=2)
    fig.subplots_adjust(top=1 - 0.35 / fig.get_figheight(), bottom=0.55 / fig.get_figheight(), left=0.09, right=0.98)
    return fig


def spectra(series: Sequence[SpectrumSeries], modes_f_norm: Mapping[str, float], title: str,
            band_f_norm: float | None = None, f_max_hz: float | None = None, rate_unit: str = DEFAULT_RATE_UNIT):
    """Amplitude spectra of wx on a log axis (Figs. 8, 15): the FMM modes, the detected peaks, the MPM spread.

    The x axis is in Hz, with f / f_spin above it (each source's own spin rate); it runs to
    ``band_f_norm`` [f / f_spin] or, if given, ``f_max_hz`` [Hz]. ``modes_f_norm``: mode ->
    frequency [f / f_spin]. Amplitudes in ``rate_unit``, as the body rates.
    """
    k_unit = rate_scale(rate_unit)
    fig, axes = plt.subplots(len(series), 1, figsize=(9.5, 3.9 * len(series)), squeeze=False)
    for ax, s in zip(axes[:, 0], series):
        s = SpectrumSeries(s.label, s.f_hz, s.amp * k_unit, s.spin_hz, s.peaks_f_hz, s.peaks_amp * k_unit,
                           s.peaks_rank, None if s.spread is None else (s.spread[0], s.spread[1] * k_unit,
                                                                        s.spread[2] * k_unit))
        f_max = f_max_hz if f_max_hz is not None else (band_f_norm or bands.DEFAULT_BAND_F_NORM) * s.spin_hz
        keep = (s.f_hz > 0) & (s.f_hz <= f_max)
        if s.spread is not None:
            fs, lo, hi = s.spread
            inside = (fs > 0) & (fs <= f_max)
            ax.fill_between(fs[inside], np.maximum(lo[inside], 1e-30), np.maximum(hi[inside], 1e-30),
                            color="0.6", alpha=0.45, lw=0, label="MPM ensemble: lowest to highest")
        ax.semilogy(s.f_hz[keep], np.maximum(s.amp[keep], 1e-30), lw=0.8, color="k", label="|wx|")
        positive = s.amp[keep][s.amp[keep] > 0]
        if positive.size:
            ax.set_ylim(max(positive.min(), positive.max() * 1e-6), positive.max() * 8)
        for i, (name, fm) in enumerate(modes_f_norm.items()):
            ax.axvline(fm * s.spin_hz, color=_mode_colour(i, MODE_COLOURS), ls="--", lw=1.2,
                       label=f"FMM {name} = {fm:.3f} f_spin")
        shown = (s.peaks_f_hz > 0) & (s.peaks_f_hz <= f_max)
        if shown.any():
            ax.plot(s.peaks_f_hz[shown], s.peaks_amp[shown] * 1.6, "v", color="tab:orange", ms=7,
                    label="detected peaks (rank)")
            for f, a, rank in zip(s.peaks_f_hz[shown], s.peaks_amp[shown], s.peaks_rank[shown]):
                ax.annotate(str(int(rank)), (f, a * 1.6), xytext=(5, 2), textcoords="offset points", ha="left",
                            fontsize=9, color="tab:orange", fontweight="bold")
        ax.set_xlim(0, f_max)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel(f"|ωx| amplitude [{rate_unit}]")
        spin = s.spin_hz
        top = ax.secondary_xaxis("top", functions=(lambda f, spin=spin: f / spin, lambda x, spin=spin: x * spin))
        top.set_xlabel("frequency / spin rate [f/f_spin]")
        ax.set_title(f"{title}: {s.label}, spin {s.spin_hz:.4f} Hz", fontsize=11)
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


SPECTROGRAM_SPIN_PERIODS = 16.0  # segment length: resolves modes half a spin rate apart
SPECTROGRAM_DYNAMIC_DB = 60.0  # colour range below the strongest bin


def spectrogram_data(t_s: np.ndarray, x: np.ndarray, wz: np.ndarray, band_f_norm: float, n_rows: int = 240
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A spectrogram of ``x`` against f / f_spin, each segment normalised by its own mean spin rate.

    t_s [s], x [rad/s] (resampled onto a uniform grid at the median sample spacing), wz [rad/s].
    Short-time Fourier transform (:class:`scipy.signal.ShortTimeFFT`, Hann window, 3/4 overlap,
    each segment's linear trend removed), scaled so that a steady sinusoid of amplitude A shows
    A / 2; only segments that lie wholly inside the record. A segment that holds a data gap
    longer than BRIDGED_GAP_SPIN_PERIODS spin periods is NaN.
    Returns (segment centres [s], f / f_spin rows, amplitude [rad/s] of shape (rows, segments)).
    """
    dt = float(np.median(np.diff(t_s)))
    grid = np.arange(t_s[0], t_s[-1], dt)
    xs = np.interp(grid, t_s, x)
    zs = np.interp(grid, t_s, wz)
    spin_hz = float(np.nanmedian(np.abs(zs))) / (2 * np.pi)
    per = int(round(SPECTROGRAM_SPIN_PERIODS / spin_hz / dt)) if spin_hz > 0 else grid.size // 8
    per = max(16, min(per, grid.size // 4))
    hop = per - 3 * per // 4
    stft = signal.ShortTimeFFT(signal.windows.hann(per, sym=False), hop=hop, fs=1.0 / dt, scale_to="magnitude")
    p0, p1 = stft.lower_border_end[1], stft.upper_border_begin(grid.size)[1]
    mag = np.abs(stft.stft_detrend(xs, "linear", p0=p0, p1=p1))
    f = stft.f
    tc = stft.t(grid.size, p0=p0, p1=p1)  # segment centres from the grid's start [s]
    # each segment's own spin: the spin rate changes through an event (a deployment slows it)
    cum = np.concatenate(([0.0], np.cumsum(np.abs(zs))))
    i0 = np.clip(np.round(tc / dt - per / 2).astype(int), 0, grid.size)
    i1 = np.clip(i0 + per, 0, grid.size)
    seg_spin_hz = (cum[i1] - cum[i0]) / np.maximum(i1 - i0, 1) / (2 * np.pi)
    # grid points strictly between the two samples of a gap too long to bridge
    longest = max(GAP_FACTOR * dt, BRIDGED_GAP_SPIN_PERIODS / spin_hz if spin_hz > 0 else 0.0)
    bad = np.zeros(grid.size, dtype=bool)
    for k in np.flatnonzero(np.diff(t_s) > longest):
        bad[np.searchsorted(grid, t_s[k], "right"):np.searchsorted(grid, t_s[k + 1], "left")] = True
    bad_count = np.concatenate(([0], np.cumsum(bad)))
    gapped = bad_count[i1] - bad_count[i0] > 0
    rows = np.linspace(0.0, band_f_norm, n_rows)
    out = np.full((n_rows, tc.size), np.nan)
    for k, spin in enumerate(seg_spin_hz):
        if spin > 0 and not gapped[k]:
            out[:, k] = np.interp(rows, f / spin, mag[:, k], right=np.nan)
    return grid[0] + tc, rows, out


def spectrogram(series: Sequence[RateSeries], modes_f_norm: Mapping[str, float], title: str, band_f_norm: float,
                rate_unit: str = DEFAULT_RATE_UNIT):
    """Spectrograms of wx (f / f_spin against time since the event), the FMM modes as horizontal
    lines, the thruster firings as ticks along the top, segments holding a long data gap blank."""
    k_unit = rate_scale(rate_unit)
    fig, axes = plt.subplots(len(series), 1, figsize=(9.5, 3.6 * len(series)), squeeze=False)
    for ax, r in zip(axes[:, 0], series):
        tc, rows, amp = spectrogram_data(r.t_s, r.wx, r.wz, band_f_norm)
        db = 20 * np.log10(np.maximum(amp * k_unit, 1e-30))
        top = float(np.nanmax(db)) if np.isfinite(db).any() else 0.0
        ax.set_facecolor("0.85")  # what a blank (gap) segment shows
        mesh = ax.pcolormesh(tc, rows, db, shading="nearest", cmap="viridis", vmin=top - SPECTROGRAM_DYNAMIC_DB,
                             vmax=top, rasterized=True)
        for i, (name, fm) in enumerate(modes_f_norm.items()):
            ax.axhline(fm, color=_mode_colour(i, MODE_COLOURS), ls="--", lw=1.3, label=f"FMM {name} = {fm:.3f}")
        if r.window_s is not None:
            for edge in r.window_s:
                ax.axvline(edge, color="w", ls=":", lw=1.2)
        _shade_pulses(ax, r.pulses_s, True, ymin=0.93)
        if np.isnan(amp).all(axis=0).any():
            ax.fill_between([], [], color="0.85", label="data gap (blank)")
        if _shows_event(r.t_s):
            ax.axvline(0.0, color="tab:red", ls="--", lw=1)
        ax.set_ylim(0, band_f_norm)
        ax.set_xlim(r.t_s[0], r.t_s[-1])
        ax.set_xlabel("time since the event [s]")
        ax.set_ylabel("frequency / spin rate [f/f_spin]")
        ax.set_title(f"{title}: {r.label}", fontsize=11)
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
        fig.colorbar(mesh, ax=ax, label=f"|ωx| amplitude [dB re 1 {rate_unit}]", pad=0.01)
    fig.tight_layout()
    return fig


def sail_mesh(positions_m: np.ndarray, triangles: np.ndarray, title: str, snapshots: Sequence[str] = ()):
    """The sail mesh: plan view and out-of-plane deflection, coloured by z [m].

    Two snapshots a row, so that the figure keeps its fonts readable at the report's width.
    """
    frames = positions_m if positions_m.ndim == 3 else positions_m[None]
    labels = list(snapshots) or [f"snapshot {i}" for i in range(len(frames))]
    ncols = min(2, len(frames))
    nrows = -(-len(frames) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols + 1.2, 4.4 * nrows), squeeze=False)
    zmax = max(float(np.abs(p[:, 2]).max()) for p in frames) or 1.0
    # One scale for every snapshot, so that the sail's spreading is seen as it is.
    half = 1.05 * max(float(np.abs(p[:, :2]).max()) for p in frames)
    for ax in axes.flat[len(frames):]:
        ax.set_visible(False)
    for k, (ax, p, label) in enumerate(zip(axes.flat, frames, labels)):
        tpc = ax.tripcolor(p[:, 0], p[:, 1], triangles, p[:, 2], cmap="coolwarm", vmin=-zmax, vmax=zmax,
                           shading="gouraud")
        ax.triplot(p[:, 0], p[:, 1], triangles, lw=0.15, color="k", alpha=0.4)
        ax.set_aspect("equal")
        ax.set_xlim(-half, half)
        ax.set_ylim(-half, half)
        ax.set_xlabel("x (inertial) [m]", fontsize=11)
        if k % ncols == 0:
            ax.set_ylabel("y (inertial) [m]", fontsize=11)
        ax.tick_params(labelsize=10)
        ax.set_title(label, fontsize=12)
    bar = fig.colorbar(tpc, ax=axes.ravel().tolist(), shrink=0.8)
    bar.set_label("out-of-plane z [m]", fontsize=11)
    bar.ax.tick_params(labelsize=10)
    fig.suptitle(title, fontsize=13)
    return fig


def _mode_colour(index: int, palette: Sequence[str]) -> str:
    """The colour of a model's ``index``-th mode."""
    return palette[index] if index < len(palette) else OTHER_MODE_COLOUR


def mode_diagram(rows: Sequence[Mapping], nsc: float, i1_over_ix: float, source: str,
                 printed: Sequence[tuple[str, Sequence[str]]] = ()):
    """The FMM's modes [f / f_spin] against I2/I1 (rows of a mode sweep), published values as crosses.

    printed: (I2/I1, (one value per mode)) as printed in a publication (e.g. the paper's Table 2).
    """
    q = np.array([r["i2_over_i1"] for r in rows])
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    for name in fmm.MODE_NAMES:
        key = fmmtables.sweep_column(name, "over_fspin")
        y = np.array([np.nan if r[key] is None else r[key] for r in rows], dtype=float)
        ax.plot(q, y, label=f"{name} (nutation)" if name == fmm.NUTATION else name)
    for qs, row in printed:
        ax.plot([float(qs)] * len(row), [float(v) for v in row], "kx", ms=6)
    if printed:
        ax.plot([], [], "kx", label="published (Table 2)")
    ax.set_yscale("log")
    ax.set_xlim(0.0, 1.0)
    ax.set_xlabel("flap inertia ratio I2 / I1 [1]")
    ax.set_ylabel("mode frequency / spin rate [f/f_spin]")
    ax.set_title(f"FMM modes, Nsc = {nsc:.4g}, I1/Ix = {i1_over_ix:.4g} ({source})", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return fig


def sweep_modes(frame, keys: Sequence[str], name: str, mode_names: Sequence[str]):
    """A sweep's measured MPM modes (dots), linear MPM lines (squares) and FMM modes (lines) [f / f_spin]
    against each varied key.

    mode_names: the modes' column keys (``fmm_KEY``, ``mpm_KEY``), as the sweep writes them.
    """
    done = frame[frame["status"] == "done"]
    fig, axes = plt.subplots(1, len(keys), figsize=(5.5 * len(keys), 4.2), squeeze=False)
    colors = {m: _mode_colour(i, SWEEP_COLOURS) for i, m in enumerate(mode_names)}
    for ax, key in zip(axes[0], keys):
        others = [k for k in keys if k != key]
        groups = done.groupby(others, dropna=False) if others else [((), done)]
        for _, g in groups:
            g = g.sort_values(key)
            for m in mode_names:
                if f"fmm_{m}" in g and g[f"fmm_{m}"].notna().any():
                    ax.plot(g[key], g[f"fmm_{m}"], "-", color=colors[m], lw=1.2, alpha=0.8)
                if f"mpm_{m}" in g and g[f"mpm_{m}"].notna().any():
                    ax.plot(g[key], g[f"mpm_{m}"], "o", color=colors[m], ms=5)
                if f"linear_{m}" in g and g[f"linear_{m}"].notna().any():
                    ax.plot(g[key], g[f"linear_{m}"], "s", mfc="none", color=colors[m], ms=5)
        kinds = [label for column, label in (("mpm", "MPM peak (o)"), ("linear", "linear MPM (squares)"),
                                             ("fmm", "FMM (line)"))
                 if any(f"{column}_{m}" in done for m in mode_names)]
        for m in mode_names:
            ax.plot([], [], "-o", color=colors[m], label=f"{m.upper()}: " + ", ".join(kinds))
        ax.set_xlabel(key)
        ax.set_ylabel("peak frequency / spin rate [1]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    failed = int((frame["status"] != "done").sum())
    fig.suptitle(f"sweep {name}: {len(done)} runs" + (f" ({failed} failed, not shown)" if failed else ""))
    fig.tight_layout()
    return fig


def source_label(meta: dict) -> str:
    """The label of a product's data in a figure: its source in words (spinsail.core.telemetry.source_label)."""
    return canonical_label(meta.get("source"))


def _times(event_t_s: float | Sequence[float | None] | None, n: int) -> list[float | None]:
    if event_t_s is None or isinstance(event_t_s, (int, float)):
        return [event_t_s] * n
    times = list(event_t_s)
    if len(times) != n:
        raise ValueError(f"{len(times)} event times for {n} telemetry files; give one per file, or one for all")
    return times


def _ensemble_spread(member_spectra: Sequence[Path], spin_hz: float) -> tuple[np.ndarray, ...] | None:
    """(f [Hz], lowest, highest |wx| [rad/s]) across an ensemble's members, compared at equal f / f_spin."""
    if len(member_spectra) < 2:
        return None
    curves = [read_spectrum(path) for path in member_spectra]
    f_norm = curves[0][0]["f_norm"].to_numpy()
    amps = np.array([np.interp(f_norm, frame["f_norm"].to_numpy(), frame["amp_wx"].to_numpy())
                     for frame, _ in curves if "amp_wx" in frame])
    return f_norm * spin_hz, amps.min(axis=0), amps.max(axis=0)


def event_figures(title: str, telemetry: Sequence[Path], spectrum_files: Sequence[Path], modes: dict[str, float],
                  rates_png: Path, spectra_png: Path, event_t_s: float | Sequence[float | None] | None = None,
                  f_max_hz: float | None = None, *, spectrogram_png: Path | None = None,
                  peak_files: Sequence[Path] = (), member_spectra: Sequence[Path] = (),
                  rate_unit: str = DEFAULT_RATE_UNIT) -> tuple[Path, ...]:
    """An event's body rates, wx spectra and (with ``spectrogram_png``) wx spectrograms, as PNGs.

    ``telemetry`` and ``spectrum_files`` pair up in order (the telemetry, then the MPM run);
    ``event_t_s``: the event's time in each telemetry file's own time [s], one per file or one
    for all (None: t = 0 is the event). ``modes``: the FMM modes [f / f_spin]. ``peak_files``:
    the peaks JSON of each spectrum, in the same order, marked on the spectra. ``member_spectra``:
    the spectra of an MPM ensemble's members, drawn as a band on the MPM spectrum. The spectra
    run to ``f_max_hz`` [Hz] if given, else over :func:`spinsail.pipeline.report.bands.band_f_norm`.
    Rates and amplitudes are drawn in ``rate_unit``; a telemetry file's ``thruster_flag`` channel,
    where it has one, gives the firings shaded on the rates and spectrograms.
    """
    rate_scale(rate_unit)  # a wrong unit fails before anything is read
    if peak_files and len(peak_files) != len(spectrum_files):
        raise ValueError(f"{len(peak_files)} peaks files for {len(spectrum_files)} spectra; give one per spectrum")
    band = bands.band_f_norm(modes)
    metas = []
    spec_series = []
    for k, path in enumerate(spectrum_files):
        frame, meta = read_spectrum(path)
        if "amp_wx" not in frame:
            raise InputError(f"{path}: no amp_wx column; make an amplitude spectrum with spinsail spectrum")
        spin = meta.get("spin_rate_hz")
        if spin is None:
            raise InputError(f"{path}: no spin_rate_hz in its metadata; rerun spinsail spectrum")
        metas.append(meta)
        peaks = read_peaks(peak_files[k])[0] if peak_files else None
        spread = _ensemble_spread(member_spectra, spin) if meta.get("source") == "mpm" else None
        spec_series.append(SpectrumSeries(
            source_label(meta), frame["f_hz"].to_numpy(), frame["amp_wx"].to_numpy(), float(spin),
            *((peaks["f_hz"].to_numpy(), peaks["amplitude"].to_numpy(), peaks["rank"].to_numpy())
              if peaks is not None else ()), spread=spread))
    series = []
    for k, (path, t0) in enumerate(zip(telemetry, _times(event_t_s, len(telemetry)))):
        frame, meta = read_telemetry(path)
        t0 = 0.0 if t0 is None else float(t0)
        window = (metas[k].get("window") or {}) if k < len(metas) else {}
        span = ((window["start_s"] - t0, window["start_s"] + window["duration_s"] - t0)
                if window.get("start_s") is not None and window.get("duration_s") is not None else None)
        t_event = frame["t"].to_numpy() - t0
        pulses = pulse_intervals(t_event, frame["thruster_flag"].to_numpy()) if "thruster_flag" in frame else ()
        series.append(RateSeries(source_label(meta), t_event, frame["wx"].to_numpy(),
                                 frame["wy"].to_numpy(), frame["wz"].to_numpy(), span, pulses))
    save(body_rates(series, title, rate_unit), rates_png)
    save(spectra(spec_series, modes, title, band, f_max_hz, rate_unit), spectra_png)
    if spectrogram_png is None:
        return rates_png, spectra_png
    save(spectrogram(series, modes, title, band, rate_unit), spectrogram_png)
    return rates_png, spectra_png, spectrogram_png


def series_panels(t_s: np.ndarray, columns: Mapping[str, tuple[np.ndarray, str]], title: str):
    """One panel per column against time [s] (a diagnostics table's energies, angular momentum, ...):
    ``columns`` maps a name to (values, unit)."""
    fig, axes = plt.subplots(len(columns), 1, figsize=(9.5, 1.6 + 1.5 * len(columns)), sharex=True, squeeze=False)
    for ax, (name, (values, unit)) in zip(axes[:, 0], columns.items()):
        ax.plot(*gap_breaks(t_s, np.asarray(values, dtype=np.float64)), lw=0.8, color="k")
        ax.set_ylabel(f"{name}\n[{unit or '1'}]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    axes[0, 0].set_title(title, fontsize=11)
    fig.tight_layout()
    return fig


def mesh_figure(snapshots: Path, dest: Path, title: str, count: int = 4) -> Path:
    """The sail mesh at a few instants of an MPM run (its snapshots file)."""
    if not Path(snapshots).is_file():
        if Path(snapshots).exists():
            input_file(snapshots, "product")  # says what it is instead (a folder, a pipe, a device)
        raise InputError(f"{snapshots}: no such snapshot file; spinsail mpm run writes one beside its output")
    try:
        data = np.load(snapshots)
        t, x, tri = data["t"], data["x"], data["triangles"]  # s, m (inertial), node indices
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{snapshots}: not an MPM snapshot file ({type(exc).__name__}: {exc})") from None
    guards.snapshot_arrays(t, x, tri, snapshots)
    pick = np.unique(np.linspace(0, len(t) - 1, min(count, len(t))).round().astype(int))
    # Plot in the body's spin plane: remove each snapshot's mean offset along z.
    frames = x[pick] - x[pick].mean(axis=1, keepdims=True) * np.array([0.0, 0.0, 1.0])
    return save(sail_mesh(frames, tri, title, [f"t = {t[i]:.0f} s" for i in pick]), dest)
