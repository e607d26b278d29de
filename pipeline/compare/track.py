"""Modes tracked through a whole record: sliding windows, a line per mode per window, change points.

For each window [start, start + window_s) of canonical telemetry, a hop apart
(docs/tracking.md says how each step is done and why):

1. flags: a thruster pulse in the window (``thruster_flag`` non-zero), a gap longer than
   ``max_gap_s`` or too many missing samples, a spin change (the window's straight-line fit
   of wz moves by more than ``spin_tolerance`` of the spin rate), no spin. A flagged window
   is recorded, and kept out of the tracks and the change detection;
2. identification: the window is cut, its spectrum taken and its peaks picked as the event
   stages do (:mod:`spinsail.pipeline.analysis.chain`), the matrix pencil run on the same
   samples (:func:`spinsail.pipeline.analysis.modal.estimate_modes`) and matched to the peaks
   (:func:`~spinsail.pipeline.analysis.modal.match_modes`): each line's frequency and amplitude
   (the FFT peak's) and damping ratio (the pencil's), one sigma each;
3. following: each line goes to the mode whose recent f/f_spin (the FMM's at the start) is
   nearest, within ``tolerance``, and each mode takes the highest of its lines
   (:func:`spinsail.pipeline.compare.match.assign_modes`, strategy "highest"); a mode without
   a line is ``missing`` in that window, never filled with another mode's line;
4. change points: per mode, where f/f_spin leaves the windows just before (a step) or its
   reference since the start or the last change (a drift) by more than ``k_sigma`` sigma for
   ``m_windows`` consecutive tracked windows (:func:`detect_changes`).

Windows are identified in batches of consecutive windows, each batch reading only its own span
of the file (:func:`spinsail.core.telemetry.read_telemetry_span`), so memory is bounded by the
batch, not the record; the batches run in this process or as tasks on dask (``workers``,
``scheduler``). Following and change detection are a pass over the small per-window results.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from spinsail.core import arguments, products
from spinsail.core.errors import InputError
from spinsail.core.schemas import CHANGE_COLUMNS, TRACK_COLUMNS
from spinsail.core.telemetry import read_metadata, read_telemetry_span, source_label, telemetry_time_span
from spinsail.pipeline.analysis import chain, modal, windows
from spinsail.pipeline.analysis.peaks import noise_floor
from spinsail.pipeline.compare.match import DEFAULT_TOLERANCE, assign_modes

# A window holds this many periods of the lowest mode: B0 then sits 128 resolution bins above 0 Hz and,
# at f/f_spin 0.88 and 1.50, 90 bins below B1; a randomly excited line's frequency scatters less the
# longer the window (as 1 / sqrt(T)), and a change is located to within a hop.
WINDOW_PERIODS = 128.0
HOP_FRACTION = 0.5  # hop = half a window: every sample is in two windows
DEFAULT_K_SIGMA = 4.0  # under Gaussian scatter a mean beyond 4 sigma has p ~ 6e-5 per test
DEFAULT_M_WINDOWS = 8  # consecutive windows averaged: a single stray line (a noise peak taken) is not a change
DEFAULT_REFERENCE_WINDOWS = 32  # tracked windows that set a mode's reference after the start or a change
SPIN_TOLERANCE = 1.0e-3  # largest change of the spin rate across a window, relative to the rate
F_MAX_MARGIN = 1.25  # the band searched reaches this far above the highest mode
EXTRA_LINES = 2  # pencil modes asked for beyond the tracked modes (a split line, a noise line)
TRACK_MEMORY = 8  # tracked windows whose median is where a mode is expected next
# Consecutive windows whose autocorrelations are averaged for one span damping (and read from the file
# together): at the default window, tens of decay times of a lightly damped mode, where one window holds a few.
DEFAULT_DAMPING_WINDOWS = 64
MAX_DAMPING_WINDOWS = 1024  # a span is read whole: its rows, not the record's, bound the memory
MIN_WINDOW_SAMPLES = 64  # shorter windows resolve no mode
MAX_WINDOWS = 1_000_000  # a year at 1 Hz with the default window has about 18 000
FLAG_THRUSTER, FLAG_GAP, FLAG_SPIN, FLAG_NO_SPIN, FLAG_MISSING = "thruster", "gap", "spin_change", "no_spin", "missing"
FLAGS = (FLAG_THRUSTER, FLAG_GAP, FLAG_SPIN, FLAG_NO_SPIN, FLAG_MISSING)
THRUSTER_COLUMN = "thruster_flag"
MEDIAN_EFFICIENCY = math.sqrt(math.pi / 2.0)  # sigma of a Gaussian sample's median over its mean's
# The rms of a noise bin's in-phase part over the median of its amplitude (a Rayleigh variable's median
# is rms |N| sqrt(ln 2)): the 1 sigma of a line's amplitude from the spectrum's median floor.
AMPLITUDE_SIGMA_PER_FLOOR = 1.0 / math.sqrt(2.0 * math.log(2.0))
TRACK_COLOURS = ("tab:red", "tab:green", "tab:purple", "tab:blue", "tab:orange")  # of the modes, in order


def bundled_config() -> Path:
    """The bundled craft config (IKAROS), whose FMM modes are the tracks' starting values."""
    return Path(str(resources.files("spinsail.sim.configs") / "ikaros.toml"))


def fmm_modes(config: str | os.PathLike | None = None) -> dict[str, float]:
    """The FMM's modes (name -> f/f_spin [1]) of the craft ``config`` (default the bundled IKAROS)."""
    from spinsail.sim.config import load_config
    from spinsail.sim.fmm import craft_modes, mode_dict

    path = bundled_config() if config is None else Path(config)
    return mode_dict(craft_modes(load_config(path)), str(path))


def default_window_s(spin_rate_hz: float, modes: Mapping[str, float], sample_period_s: float) -> float:
    """WINDOW_PERIODS periods of the lowest mode at ``spin_rate_hz`` [Hz], a whole number of samples [s]."""
    lowest_hz = min(modes.values()) * spin_rate_hz
    return math.ceil(WINDOW_PERIODS / lowest_hz / sample_period_s) * sample_period_s


@dataclass(frozen=True)
class TrackParams:
    """How a record is tracked.

    Parameters
    ----------
    window_s, hop_s : float, optional
        Window length and hop [s]; default WINDOW_PERIODS periods of the lowest mode at the
        record's spin rate (measured on its first window) and half of that.
    tolerance : float
        Largest ``|f - f_last| / f_last`` [1] of the line a mode takes, f_last its last tracked f/f_spin.
    k_sigma : float
        A change needs f/f_spin this many sigma [1] from the windows just before (a step) or from
        the reference since the start or the last change (a drift) ...
    m_windows : int
        ... in this many consecutive tracked windows.
    reference_windows : int
        Tracked windows that set the reference after the start and after each change.
    max_gap_s : float
        A window with a longer gap [s] is flagged ``gap`` (shorter ones are filled, as in spinsail window).
    max_missing : float
        A window with a larger share of missing samples [1] is flagged ``gap``.
    spin_tolerance : float
        A window whose spin rate changes by more than this share across it is flagged ``spin_change``.
    damping_windows : int
        Consecutive windows (a span) whose autocorrelations are averaged for the span damping
        ``damping_span``; also the windows read from the file together.

    Examples
    --------
    >>> import spinsail
    >>> spinsail.TrackParams(window_s=7200.0, k_sigma=5.0).m_windows
    8
    >>> spinsail.TrackParams(m_windows=0)
    Traceback (most recent call last):
    ...
    spinsail.core.arguments.BadValue: m_windows = 0: out of range; give an integer 1 <= x <= 1e+06
    """

    window_s: float | None = None
    hop_s: float | None = None
    tolerance: float = DEFAULT_TOLERANCE
    k_sigma: float = DEFAULT_K_SIGMA
    m_windows: int = DEFAULT_M_WINDOWS
    reference_windows: int = DEFAULT_REFERENCE_WINDOWS
    max_gap_s: float = windows.DEFAULT_MAX_GAP_S
    max_missing: float = windows.DEFAULT_MAX_MISSING
    spin_tolerance: float = SPIN_TOLERANCE
    damping_windows: int = DEFAULT_DAMPING_WINDOWS

    def __post_init__(self) -> None:
        arguments.optional(arguments.positive, "window_s", self.window_s, unit="s")
        arguments.optional(arguments.positive, "hop_s", self.hop_s, unit="s")
        arguments.fraction("tolerance", self.tolerance, open=True)
        arguments.positive("k_sigma", self.k_sigma, unit="(sigma)")
        arguments.integer("m_windows", self.m_windows, min=1, max=arguments.MAX_COUNT)
        arguments.integer("reference_windows", self.reference_windows, min=2, max=arguments.MAX_COUNT)
        arguments.non_negative("max_gap_s", self.max_gap_s, unit="s")
        arguments.fraction("max_missing", self.max_missing)
        arguments.positive("spin_tolerance", self.spin_tolerance, unit="(share of the spin rate)")
        arguments.integer("damping_windows", self.damping_windows, min=1, max=MAX_DAMPING_WINDOWS)


# ---- one window ----------------------------------------------------------------------------------

def _gap_flag(t: np.ndarray, start_s: float, window_s: float, period: float, params: TrackParams) -> bool:
    if t.size < 2:
        return True
    edges = np.concatenate(([start_s - period], t, [start_s + window_s]))
    longest_gap = float(np.max(np.diff(edges))) - period
    missing = 1.0 - t.size / round(window_s / period)
    return longest_gap > params.max_gap_s or missing > params.max_missing


def identify_window(frame: pd.DataFrame, meta: dict[str, Any], start_s: float, window_s: float,
                    modes: Mapping[str, float], params: TrackParams) -> dict[str, Any]:
    """Flags, spin rate and lines of the window [start_s, start_s + window_s) of telemetry held in memory.

    Returns a dict: ``start_s``, ``duration_s`` [s], ``spin_rate_hz`` [Hz] (nan where none),
    ``flags`` (list of str) and, for an unflagged window, ``lines``: arrays ``f_hz`` [Hz],
    ``f_unc_hz`` [Hz], ``amplitude``, ``amplitude_unc`` [rad/s], ``zeta``, ``zeta_unc`` [1]
    (nan where the pencil has no mode beside the FFT peak), and ``correlation``, the window's
    autocorrelation of wx (:func:`~spinsail.pipeline.analysis.modal.ambient_correlation`,
    [(rad/s)^2]) for the span damping.
    """
    period = float(meta["sample_period_s"])
    t_all = frame["t"].to_numpy()
    lo, hi = np.searchsorted(t_all, [start_s, start_s + window_s])
    rows = frame.iloc[lo:hi]
    out: dict[str, Any] = {"start_s": float(start_s), "duration_s": float(window_s), "spin_rate_hz": math.nan,
                           "flags": [], "lines": None}
    if THRUSTER_COLUMN in rows.columns and bool((rows[THRUSTER_COLUMN].to_numpy() != 0).any()):
        out["flags"].append(FLAG_THRUSTER)
    if _gap_flag(rows["t"].to_numpy(), start_s, window_s, period, params):
        out["flags"].append(FLAG_GAP)
        return out
    w_params = chain.WindowParams(start_s=start_s, duration_s=window_s, max_gap_s=params.max_gap_s,
                                  max_missing=params.max_missing)
    try:
        window, wmeta, w = chain.window_product(rows, meta, w_params)
    except InputError:  # the gaps' own rule of spinsail window (a filled share, an edge) refused the window
        out["flags"].append(FLAG_GAP)
        return out
    if not w.spin.present:
        out["flags"].append(FLAG_NO_SPIN)
        return out
    out["spin_rate_hz"] = spin = float(w.spin.rate_hz)
    if abs(w.spin.drift_hz_per_s) * window_s > params.spin_tolerance * spin:
        out["flags"].append(FLAG_SPIN)
    if out["flags"]:
        return out
    f_max = min(F_MAX_MARGIN * max(modes.values()) * spin, 0.45 / period)
    spectrum, smeta = chain.spectrum_product(window, wmeta)
    table = chain.peak_table(spectrum, smeta, chain.PeakParams(axis="wx", f_max_hz=f_max))
    f_hz = table["f_hz"].to_numpy()
    f_unc = table["f_unc_hz"].to_numpy()
    zeta = np.full(f_hz.size, math.nan)
    correlation = modal.ambient_correlation(window["wx"].to_numpy())
    if f_hz.size:
        pencil = modal.estimate_modes(correlation, period, f_max, len(modes) + EXTRA_LINES)
        zeta = modal.match_modes(f_hz, np.maximum(3.0 * f_unc, float(smeta["resolution_hz"])), pencil)["mode_zeta"]
    floor = noise_floor(spectrum["amp_wx"].to_numpy())
    out["lines"] = {
        "f_hz": f_hz, "f_unc_hz": f_unc,
        "amplitude": table["amplitude"].to_numpy(), "amplitude_unc": np.full(f_hz.size, AMPLITUDE_SIGMA_PER_FLOOR * floor),
        # For one damped exponential in white noise the decay rate's Cramer-Rao bound is the angular
        # frequency's: sigma(zeta w) = sigma(w), so sigma(zeta) = sigma(f) / f.
        "zeta": zeta, "zeta_unc": np.where(np.isfinite(zeta), f_unc / np.maximum(f_hz, np.finfo(float).tiny), math.nan),
        "correlation": correlation, "f_max_hz": f_max,
    }
    return out


def span_poles(results: list[dict[str, Any]], period: float, n_modes: int) -> dict[str, np.ndarray]:
    """The matrix pencil's modes of the mean autocorrelation of a span's identified windows.

    ``results``: :func:`identify_window`'s dicts of consecutive windows; those without lines
    (flagged) are left out. Returns arrays ``f_hz`` and ``zeta`` (empty when no window is left).
    Averaging the correlations of many windows, each a few decay times long, before the pencil
    gives the damping of many decay times (docs/tracking.md).
    """
    lines = [r["lines"] for r in results if r["lines"] is not None]
    if not lines:
        return {"f_hz": np.empty(0), "zeta": np.empty(0)}
    n = min(x["correlation"].size for x in lines)
    mean = np.mean([x["correlation"][:n] for x in lines], axis=0)
    poles = modal.estimate_modes(mean, period, min(x["f_max_hz"] for x in lines), n_modes)
    return {"f_hz": poles["f_hz"], "zeta": poles["zeta"]}


def identify_batch(path: str, meta: dict[str, Any], starts: list[float], window_s: float,
                   modes: Mapping[str, float], params: TrackParams) -> dict[str, Any]:
    """:func:`identify_window` of each window starting at ``starts`` [s] (a span), from one read of the
    span of ``path``, and the span's poles (:func:`span_poles`): {"windows": [...], "poles": {...}}.
    The windows' correlations are dropped once the span's poles are taken."""
    frame = read_telemetry_span(path, starts[0], starts[-1] + window_s, meta=meta)
    results = [identify_window(frame, meta, s, window_s, modes, params) for s in starts]
    poles = span_poles(results, float(meta["sample_period_s"]), len(modes) + EXTRA_LINES)
    for r in results:
        if r["lines"] is not None:
            del r["lines"]["correlation"], r["lines"]["f_max_hz"]
    return {"windows": results, "poles": poles}


# ---- following and change detection (pure) ------------------------------------------------------

def with_span_damping(tracks: pd.DataFrame, poles: list[dict[str, np.ndarray]], span_windows: int, window_s: float,
                      hop_s: float) -> pd.DataFrame:
    """The tracks with ``damping_span`` and its 1 sigma ``damping_span_unc`` on each tracked row.

    ``poles``: per span, the ``span_windows`` consecutive windows from window k * span_windows,
    its poles ``f_hz``, ``zeta`` (:func:`span_poles`). For each mode the span's pole nearest
    the mode's median tracked frequency in the span, within max(3 f_unc, 1 / window_s), gives
    the damping of every tracked row of the mode in the span; its sigma is the standard
    deviation of the mode's window dampings in the span over the square root of the windows
    counted as independent (n hop / window). NaN where no pole is near or fewer than two
    windows have a damping.
    """
    out = tracks.copy()
    out["damping_span"] = math.nan
    out["damping_span_unc"] = math.nan
    tracked = out[out["flags"] == ""]
    for (k, _), g in tracked.groupby([tracked["window"] // span_windows, "mode"], sort=False):
        span = poles[k]
        zeta = g["damping"].to_numpy()
        zeta = zeta[np.isfinite(zeta)]
        if span["f_hz"].size == 0 or zeta.size < 2:
            continue
        f = float(np.median(g["f_hz"]))
        tolerance = max(3.0 * float(np.median(g["f_unc"] * g["spin_rate_hz"])), 1.0 / window_s)
        j = int(np.argmin(np.abs(span["f_hz"] - f)))
        if abs(span["f_hz"][j] - f) > tolerance:
            continue
        independent = max(zeta.size * hop_s / window_s, 1.0)
        out.loc[g.index, "damping_span"] = float(span["zeta"][j])
        out.loc[g.index, "damping_span_unc"] = float(np.std(zeta, ddof=1)) / math.sqrt(independent)
    return out


def with_damping_scatter(tracks: pd.DataFrame, neighbours: int = DEFAULT_REFERENCE_WINDOWS) -> pd.DataFrame:
    """The tracks with each damping's 1 sigma raised to the scatter of the mode's damping around it.

    A randomly excited mode's damping, from a window a few decay times long, scatters from
    window to window far beyond the bound ``damping_unc`` starts with (docs/tracking.md). Per
    mode, over its windows with a damping, the scatter at a window is the standard deviation of
    the ``neighbours`` such windows around it (the damping taken as steady over that span; not a
    robust spread, since the estimates have a long tail); ``damping_unc`` becomes the larger.
    """
    out = tracks.copy()
    for _, g in out[np.isfinite(out["damping"])].groupby("mode", sort=False):
        z = g.sort_values("t_s")["damping"]
        r = min(neighbours, z.size)
        if r < 3:
            continue
        blocks = np.lib.stride_tricks.sliding_window_view(z.to_numpy(), r)
        scatter = np.std(blocks, axis=1, ddof=1)
        centred = np.clip(np.arange(z.size) - r // 2, 0, blocks.shape[0] - 1)
        out.loc[z.index, "damping_unc"] = np.maximum(out.loc[z.index, "damping_unc"].to_numpy(), scatter[centred])
    return out


def follow_modes(results: list[dict[str, Any]], modes: Mapping[str, float], tolerance: float = DEFAULT_TOLERANCE
                 ) -> pd.DataFrame:
    """The tracks: one row per window and mode (columns :data:`spinsail.core.schemas.TRACK_COLUMNS`).

    In each unflagged window a line is labelled with the mode whose expected f/f_spin is
    nearest, within ``tolerance`` (the median of the mode's last TRACK_MEMORY tracked values,
    the value in ``modes`` until it is first tracked), and each mode takes the highest of its
    lines (a split line's side peaks and noise peaks are weaker); a mode without a line is
    flagged ``missing``. Flagged windows carry their flags and no values.
    """
    history: dict[str, list[float]] = {name: [] for name in modes}
    rows = []
    for k, r in enumerate(results):
        spin = r["spin_rate_hz"]
        lines = r["lines"]
        chosen: dict[str, int | None] = dict.fromkeys(modes)
        if lines is not None and lines["f_hz"].size:
            expected = {name: float(np.median(h[-TRACK_MEMORY:])) if h else modes[name] for name, h in history.items()}
            chosen = assign_modes(lines["f_hz"] / spin, expected, amplitude=lines["amplitude"], strategy="highest",
                                  tolerance=tolerance).chosen
        for name in modes:
            row = {"window": k, "t_s": r["start_s"] + 0.5 * r["duration_s"], "start_s": r["start_s"],
                   "duration_s": r["duration_s"], "spin_rate_hz": spin, "mode": name}
            i = chosen[name]
            if lines is None or i is None:
                flags = r["flags"] or [FLAG_MISSING]
                row.update({c: math.nan for c in ("f_hz", "f_norm", "f_unc", "damping", "damping_unc",
                                                  "amplitude", "amplitude_unc")}, flags=",".join(flags))
            else:
                row.update(f_hz=lines["f_hz"][i], f_norm=lines["f_hz"][i] / spin, f_unc=lines["f_unc_hz"][i] / spin,
                           damping=lines["zeta"][i], damping_unc=lines["zeta_unc"][i],
                           amplitude=lines["amplitude"][i], amplitude_unc=lines["amplitude_unc"][i], flags="")
                history[name].append(row["f_norm"])
            rows.append(row)
    frame = pd.DataFrame(rows, columns=list(TRACK_COLUMNS))
    return frame.astype({"window": np.int64})


def _mean_and_sigma(x: np.ndarray, u: np.ndarray, overlap_factor: float) -> tuple[float, float]:
    """Mean of window values x and its 1 sigma: the larger of their scatter and their own sigmas,
    over the square root of the number of independent windows (``len(x) / overlap_factor``)."""
    scatter = float(np.std(x, ddof=1)) if x.size > 1 else 0.0
    spread = max(scatter, float(np.median(u)))
    return float(np.mean(x)), spread / math.sqrt(max(x.size / overlap_factor, 1.0))


def _split(x: np.ndarray, lo: int, hi: int, reach: int) -> int:
    """The index k in [lo, hi] that best splits x into a level before and one after (least squares
    over up to ``reach`` values each side): the first value of the new level."""
    best, best_cost = lo, math.inf
    for k in range(max(lo, 1), min(hi, x.size - 1) + 1):
        left, right = x[max(0, k - reach):k], x[k:k + reach]
        cost = float(np.sum((left - left.mean()) ** 2) + np.sum((right - right.mean()) ** 2))
        if cost < best_cost:
            best, best_cost = k, cost
    return best


@dataclass(frozen=True)
class _ModeTrack:
    """One mode's tracked windows in time order, and the rule's settings (for :func:`detect_changes`)."""

    x: np.ndarray  # f_norm [1]
    u: np.ndarray  # its 1 sigma [1]
    tc: np.ndarray  # window centres [s]
    start: np.ndarray  # window starts [s]
    end: np.ndarray  # window ends [s]
    k_sigma: float
    m_windows: int
    reference_windows: int
    overlap_factor: float


def _confirmed(m: _ModeTrack, kind: str, t_change: float, before: np.ndarray, after: np.ndarray
               ) -> dict[str, Any] | None:
    """The change's record if the means of the windows ``before`` and ``after`` (indices) differ by more
    than k_sigma times their difference's sigma (:func:`_mean_and_sigma`); None otherwise."""
    b, b_unc = _mean_and_sigma(m.x[before], m.u[before], m.overlap_factor)
    a, a_unc = _mean_and_sigma(m.x[after], m.u[after], m.overlap_factor)
    size_unc = math.hypot(a_unc, b_unc)
    if not abs(a - b) > m.k_sigma * size_unc:
        return None
    return {"kind": kind, "time_s": float(t_change), "before_f_norm": b, "before_f_norm_unc": b_unc,
            "after_f_norm": a, "after_f_norm_unc": a_unc, "size_f_norm": a - b, "size_f_norm_unc": size_unc,
            "size_sigma": (a - b) / size_unc if size_unc > 0 else math.inf,
            "n_before": int(before.size), "n_after": int(after.size)}


def _confirmed_step(m: _ModeTrack, base: int, j: int) -> tuple[int, dict[str, Any], int] | None:
    """The step the run of windows from j points at, if the means before and after it differ by more
    than k_sigma times their difference's sigma: (first window of the new level, the change's record,
    first window wholly after it); None otherwise."""
    r = m.reference_windows
    k = _split(m.x, max(base + r // 2, j - 1), j + m.m_windows, r)
    t_change = 0.5 * (m.tc[k - 1] + m.tc[k])
    before = np.nonzero((m.end <= t_change) & (np.arange(m.x.size) >= base))[0][-r:]
    after_all = np.nonzero(m.start >= t_change)[0]
    after = after_all[:r]
    if after.size < 2 or before.size < 2:
        return None
    change = _confirmed(m, "step", t_change, before, after)
    return None if change is None else (k, change, int(after_all[0]))


def _confirmed_drift(m: _ModeTrack, base: int, j: int) -> tuple[int, dict[str, Any], int] | None:
    """The move away from the reference (the first reference_windows windows from base) that the run
    from j shows, if the mean of up to reference_windows windows from j differs from the reference's
    by more than k_sigma times their difference's sigma: (j, the change's record, j); None otherwise."""
    r = m.reference_windows
    reference, after = np.arange(base, base + r), np.arange(j, min(j + r, m.x.size))
    if after.size < 2:
        return None
    t_change = 0.5 * (m.tc[j] + m.tc[j + m.m_windows - 1])  # the middle of the run that crossed the level
    change = _confirmed(m, "drift", t_change, reference, after)
    return None if change is None else (j, change, j)


def _mode_changes(m: _ModeTrack) -> list[tuple[int, dict[str, Any]]]:
    """The change points of one mode: (index of the first window of the new level, record), in time order."""
    r, w = m.reference_windows, m.m_windows
    m_eff = max(w / m.overlap_factor, 1.0)
    n_eff = max(r / m.overlap_factor, 1.0)
    scale = m.k_sigma * MEDIAN_EFFICIENCY * math.sqrt(1.0 / m_eff + 1.0 / n_eff)
    runs = np.median(np.lib.stride_tricks.sliding_window_view(m.x, w), axis=1)  # of x[j : j + w]
    blocks = np.lib.stride_tricks.sliding_window_view(m.x, r)  # x[i : i + r]
    ref = np.median(blocks, axis=1)
    spread = np.maximum(1.4826 * np.median(np.abs(blocks - ref[:, np.newaxis]), axis=1),
                        np.median(np.lib.stride_tricks.sliding_window_view(m.u, r), axis=1))
    # The recent reference of run j: the r windows that end at or before window j starts (none overlaps it).
    recent = np.searchsorted(m.end, m.start[: runs.size], side="right") - r
    out = []
    base = 0
    while base + r + w <= m.x.size:
        j_all = np.arange(base + r, runs.size)
        i = recent[j_all]
        step = (i >= base) & (np.abs(runs[j_all] - ref[np.maximum(i, 0)]) > scale * spread[np.maximum(i, 0)])
        drift = np.abs(runs[j_all] - ref[base]) > scale * spread[base]
        found = None
        for n in np.nonzero(step | drift)[0]:
            j = int(j_all[n])
            found = _confirmed_step(m, base, j) if step[n] else None
            if found is None and drift[n]:
                found = _confirmed_drift(m, base, j)
            if found is not None:
                break
        if found is None:
            break
        k, change, base = found
        out.append((k, change))
    return out


def detect_changes(tracks: pd.DataFrame, k_sigma: float = DEFAULT_K_SIGMA, m_windows: int = DEFAULT_M_WINDOWS,
                   reference_windows: int = DEFAULT_REFERENCE_WINDOWS, overlap_factor: float = 1.0) -> pd.DataFrame:
    """Change points of each mode's f/f_spin (columns :data:`spinsail.core.schemas.CHANGE_COLUMNS`).

    Per mode, over its tracked windows in time order (docs/tracking.md), with ``r`` =
    ``reference_windows`` and ``m`` = ``m_windows``. A reference is the median of r windows and
    its scatter ``s`` per window the larger of 1.4826 times their median absolute deviation and
    their median sigma. A run, the median of m consecutive windows, is beyond a reference when
    ``|run - ref| > k_sigma 1.2533 s sqrt(1 / m_eff + 1 / r_eff)``, m_eff and r_eff the windows
    counted as independent (``overlap_factor`` = window / hop overlapping windows as one;
    1.2533 = sqrt(pi / 2), the median's sigma over the mean's). A median, so that one stray line
    in the run does not make a change. Two references, two kinds of change:

    - ``step``: the run is beyond the r windows that end before it starts. The step is placed
      at the least-squares split of the values around the run, its time halfway between the
      centres of the windows either side; it is reported if the means of up to r windows wholly
      before and wholly after that time differ by more than ``k_sigma`` times their
      difference's sigma (:func:`_mean_and_sigma`).
    - ``drift``: the run is beyond the first r windows after the start (or the previous change),
      and the mean of up to r windows from the run differs from theirs by more than
      ``k_sigma`` sigma: a move too slow for the step rule. Its time is the middle of the run.

    Either way the search goes on after the change, with the reference set anew there.
    """
    out = []
    for name, g in tracks[tracks["flags"] == ""].groupby("mode", sort=False):
        if len(g) < reference_windows + m_windows:
            continue
        g = g.sort_values("t_s")
        m = _ModeTrack(x=g["f_norm"].to_numpy(), u=g["f_unc"].to_numpy(), tc=g["t_s"].to_numpy(),
                       start=g["start_s"].to_numpy(), end=(g["start_s"] + g["duration_s"]).to_numpy(),
                       k_sigma=k_sigma, m_windows=m_windows, reference_windows=reference_windows,
                       overlap_factor=overlap_factor)
        window = g["window"].to_numpy()
        out += [{"mode": name, "window": int(window[k]), **change} for k, change in _mode_changes(m)]
    frame = pd.DataFrame(out, columns=list(CHANGE_COLUMNS))
    return frame.sort_values(["time_s", "mode"], kind="stable").reset_index(drop=True)


# ---- the record ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Tracks:
    """The modes of a record followed window by window, and their change points (:func:`track` makes it).

    Parameters
    ----------
    tracks : pandas.DataFrame
        One row per window and mode (:data:`spinsail.core.schemas.TRACK_COLUMNS`): ``t_s`` [s],
        ``spin_rate_hz`` [Hz], ``f_norm`` and ``f_unc`` [1], ``damping`` [1], ``amplitude`` [rad/s],
        ``flags`` (empty where tracked).
    changes : pandas.DataFrame
        One row per change point (:data:`spinsail.core.schemas.CHANGE_COLUMNS`).
    modes : dict of str to float
        The FMM's modes the tracks started from (f/f_spin [1]).
    metadata : dict
        The tracks product's metadata: telemetry, source, parameters, window counts.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import spinsail
    >>> from spinsail.sim import surrogate
    >>> spec = surrogate.LongRecordSpec(duration_s=20_000.0)
    >>> result = spinsail.track(surrogate.write_long_record(pathlib.Path(tempfile.mkdtemp()) / "r.parquet", spec))
    >>> frame = result.to_frame()
    >>> frame[frame["window"] == 0][["mode", "f_norm", "flags"]].round(2)
      mode  f_norm flags
    0   B0    0.89
    1   B1    1.50
    2   B2    1.99
    >>> result.plot().get_xlabel()
    'time since the telemetry epoch [days]'
    """

    tracks: pd.DataFrame
    changes: pd.DataFrame
    modes: dict[str, float]
    metadata: dict[str, Any] = field(repr=False)

    def __post_init__(self) -> None:
        arguments.data_frame("tracks", self.tracks, TRACK_COLUMNS)
        arguments.data_frame("changes", self.changes, CHANGE_COLUMNS)
        arguments.mode_values("modes", self.modes)
        arguments.mapping("metadata", self.metadata, "the tracks product's metadata (a dict)")

    def to_frame(self) -> pd.DataFrame:
        """The tracks table, as the tracks Parquet holds it."""
        return self.tracks.copy()

    def change_records(self) -> list[dict[str, Any]]:
        """The change points as a list of plain dicts (JSON-ready)."""
        return products.json_safe(self.changes.to_dict(orient="records"))

    def to_xarray(self):
        """An :class:`xarray.Dataset` on the dimensions ``t_s`` and ``mode``, each variable with its CF ``units``.

        Needs the extra ``spinsail[xarray]``. ``spin_rate_hz`` is on ``t_s`` alone; the change
        points are left out (they are ``changes``).
        """
        from spinsail.pipeline.analysis.results import _scalar_attrs, _xarray

        xr = _xarray()
        names = list(self.modes)
        cube = self.tracks.set_index(["t_s", "mode"])
        times = np.unique(self.tracks["t_s"].to_numpy())
        index = pd.MultiIndex.from_product([times, names], names=["t_s", "mode"])
        cube = cube.reindex(index)
        shape = (times.size, len(names))
        variables = {}
        for name in ("f_hz", "f_norm", "f_unc", "damping", "damping_unc", "damping_span", "damping_span_unc",
                     "amplitude", "amplitude_unc", "flags"):
            values = cube[name].to_numpy().reshape(shape)
            variables[name] = (("t_s", "mode"), values.astype(str) if name == "flags" else values.astype(float),
                               {"units": TRACK_COLUMNS[name][1] or "1"} if name != "flags" else {})
        spin = self.tracks.drop_duplicates("t_s").set_index("t_s")["spin_rate_hz"].reindex(times).to_numpy()
        variables["spin_rate_hz"] = ("t_s", spin, {"units": "Hz"})
        coords = {"t_s": ("t_s", times, {"units": "s", "long_name": "window centre since the telemetry epoch"}),
                  "mode": ("mode", np.array(names, dtype=str)),
                  "fmm_f_norm": ("mode", np.array([self.modes[n] for n in names]), {"units": "1"})}
        return xr.Dataset(variables, coords=coords, attrs=_scalar_attrs(self.metadata))

    def plot(self, ax=None):
        """f/f_spin of each mode against time [days], over the FMM's lines, change points marked; the Axes."""
        if ax is None:
            from matplotlib.figure import Figure

            ax = Figure(figsize=(9.0, 4.8)).subplots()
        day = 86_400.0
        for k, name in enumerate(self.modes):
            colour = TRACK_COLOURS[k % len(TRACK_COLOURS)]
            g = self.tracks[(self.tracks["mode"] == name) & (self.tracks["flags"] == "")]
            ax.errorbar(g["t_s"] / day, g["f_norm"], yerr=g["f_unc"], fmt=".", ms=2, lw=0.5, color=colour,
                        label=f"{name} tracked")
            ax.axhline(self.modes[name], color=colour, ls="--", lw=0.8, label=f"{name} FMM {self.modes[name]:.3f}")
        flagged = self.tracks[~self.tracks["flags"].isin(["", FLAG_MISSING])].drop_duplicates("window")
        for _, r in flagged.iterrows():
            ax.axvspan(r["start_s"] / day, (r["start_s"] + r["duration_s"]) / day, color="0.85", lw=0, zorder=0)
        for _, c in self.changes.iterrows():
            ax.axvline(c["time_s"] / day, color="k", lw=1.0)
            ax.annotate(f"{c['mode']} {c['kind']} {c['size_f_norm']:+.4f}", (c["time_s"] / day, c["after_f_norm"]),
                        fontsize=7, xytext=(3, 3), textcoords="offset points")
        label = source_label(self.metadata.get("source"))
        ax.set_xlabel("time since the telemetry epoch [days]")
        ax.set_ylabel("f / f_spin [1]")
        ax.set_title(f"Mode tracks ({label}); grey: flagged windows, black: change points", fontsize=9)
        ax.legend(fontsize=6, ncol=2, loc="best")
        return ax

    def figure(self):
        """The tracks (:meth:`plot`) above the dampings (:meth:`plot_damping`) on one matplotlib Figure,
        as ``spinsail track`` writes it."""
        from matplotlib.figure import Figure

        upper, lower = Figure(figsize=(9.0, 7.4), layout="constrained").subplots(2, 1, sharex=True,
                                                                                height_ratios=(3, 2))
        self.plot(ax=upper)
        self.plot_damping(ax=lower)
        upper.set_xlabel("")
        return upper.figure

    def plot_damping(self, ax=None):
        """Each mode's damping ratio against time [days]: the windows' (dots) and the spans' (steps, with
        their 1 sigma shaded); the Axes."""
        if ax is None:
            from matplotlib.figure import Figure

            ax = Figure(figsize=(9.0, 3.2)).subplots()
        day = 86_400.0
        for k, name in enumerate(self.modes):
            colour = TRACK_COLOURS[k % len(TRACK_COLOURS)]
            g = self.tracks[(self.tracks["mode"] == name) & (self.tracks["flags"] == "")]
            ax.plot(g["t_s"] / day, g["damping"], ".", ms=1.5, color=colour, alpha=0.35)
            spans = g[g["damping_span"].notna()]
            for _, s in spans.groupby("damping_span", sort=False):
                lo, hi = s["start_s"].min() / day, (s["start_s"] + s["duration_s"]).max() / day
                z, u = float(s["damping_span"].iloc[0]), float(s["damping_span_unc"].iloc[0])
                ax.hlines(z, lo, hi, color=colour, lw=1.5)
                ax.fill_between([lo, hi], z - u, z + u, color=colour, alpha=0.2, lw=0)
            ax.plot([], [], color=colour, lw=1.5, label=f"{name} span damping (±1 sigma shaded); dots: windows")
        if len(self.tracks) and np.isfinite(self.tracks["damping_span"]).any():
            top = float(np.nanmax(self.tracks["damping_span"] + self.tracks["damping_span_unc"]))
            ax.set_ylim(0.0, 2.0 * top)  # the windows' long tail would squash the spans
        ax.set_xlabel("time since the telemetry epoch [days]")
        ax.set_ylabel("damping ratio [1]")
        ax.legend(fontsize=6, loc="upper right")
        return ax


def window_starts(t_first: float, t_last: float, window_s: float, hop_s: float, period: float) -> list[float]:
    """Starts [s] of the windows of length window_s, a hop apart, that fit in [t_first, t_last + period)."""
    n = int(math.floor((t_last + period - t_first - window_s) / hop_s + 1e-9)) + 1
    return [t_first + k * hop_s for k in range(max(n, 0))]


def _first_spin_hz(path: str, meta: dict[str, Any], t_first: float, t_last: float) -> float:
    """The spin rate [Hz] of the record's first stretch that has one (for the default window length)."""
    probe_s = 4096.0 * float(meta["sample_period_s"])
    for start in np.arange(t_first, t_last, probe_s):
        frame = read_telemetry_span(path, start, start + probe_s, meta=meta)
        if len(frame) > 2:
            spin = windows.estimate_spin(frame["t"].to_numpy(), frame["wz"].to_numpy())
            if spin.present:
                return float(spin.rate_hz)
    raise InputError(f"{path}: no spin in the record (mean wz indistinguishable from zero); give --window-s and "
                     "the record of a spinning craft")


def track(telemetry: str | os.PathLike, *, modes: Mapping[str, float] | None = None,
          config: str | os.PathLike | None = None, params: TrackParams = TrackParams(),
          workers: int | None = 0, scheduler: str | None = None, **keywords: Any) -> Tracks:
    """Track the modes of canonical ``telemetry`` through the whole record.

    Parameters
    ----------
    telemetry : str or os.PathLike
        A canonical telemetry Parquet file (``spinsail ingest``); read a batch of windows at a time.
    modes : mapping of str to float, optional
        The modes to follow (name -> f/f_spin [1]); default the FMM's of ``config``.
    config : str or os.PathLike, optional
        The craft config whose FMM modes start the tracks; default the bundled IKAROS one.
    params : TrackParams
        Window, hop, following and change-detection settings; the keywords of :class:`TrackParams`
        (``window_s=...``, ``k_sigma=...``) may be given directly instead.
    workers : int or None
        0: identify the windows in this process; n: on a dask LocalCluster of n one-thread
        processes (None: one per core).
    scheduler : str, optional
        Address of an existing dask scheduler (tcp://HOST:PORT), instead of a local cluster.

    Returns
    -------
    Tracks
        ``tracks``, ``changes``, ``modes``, ``metadata``; ``to_frame()``, ``to_xarray()``, ``plot()``.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import spinsail
    >>> from spinsail.sim import surrogate
    >>> spec = surrogate.LongRecordSpec(duration_s=40_000.0)
    >>> path = surrogate.write_long_record(pathlib.Path(tempfile.mkdtemp()) / "r.parquet", spec)
    >>> result = spinsail.track(path)
    >>> result.metadata["window_s"], result.metadata["n_windows"]  # [s], 128 periods of B0 at 0.0417 Hz
    (3472.0, 22)
    >>> sorted(result.to_frame()["mode"].unique()), len(result.changes)
    (['B0', 'B1', 'B2'], 0)
    """
    arguments.path("telemetry", telemetry)
    arguments.instance("params", params, TrackParams, "a spinsail.TrackParams")
    if modes is not None:
        modes = arguments.mode_values("modes", modes)
    arguments.optional(arguments.path, "config", config)
    arguments.optional(arguments.integer, "workers", workers, min=0, max=arguments.MAX_WORKERS)
    arguments.optional(arguments.text, "scheduler", scheduler)
    if keywords:
        known = {f.name for f in fields(TrackParams)}
        unknown = sorted(set(keywords) - known)
        if unknown:
            raise arguments.BadType(f"keywords: {', '.join(map(repr, unknown))} not a setting of TrackParams; "
                                    f"give any of {', '.join(sorted(known))}")
        params = TrackParams(**{**asdict(params), **keywords})
    path = str(telemetry)
    meta = read_metadata(path)
    period = float(meta.get("sample_period_s") or math.nan)
    if not math.isfinite(period) or period <= 0:
        raise InputError(f"{path}: no sample period in its metadata; re-run spinsail ingest")
    modes = fmm_modes(config) if modes is None else modes
    t_first, t_last = telemetry_time_span(path)
    window_s = params.window_s or default_window_s(_first_spin_hz(path, meta, t_first, t_last), modes, period)
    hop_s = params.hop_s or HOP_FRACTION * window_s
    if window_s < MIN_WINDOW_SAMPLES * period:
        raise InputError(f"window_s {window_s:g} s: a window needs at least {MIN_WINDOW_SAMPLES} samples "
                         f"({MIN_WINDOW_SAMPLES * period:g} s at {period:g} s); give a longer --window-s")
    if hop_s < period:
        raise InputError(f"hop_s {hop_s:g} s: shorter than the sample period {period:g} s; give a longer --hop-s")
    if (t_last - t_first) / hop_s > MAX_WINDOWS:
        raise InputError(f"hop_s {hop_s:g} s: more than {MAX_WINDOWS} windows over the record's "
                         f"{t_last - t_first:g} s; give a longer --hop-s")
    starts = window_starts(t_first, t_last, window_s, hop_s, period)
    if not starts:
        raise InputError(f"{path}: the record ({t_last - t_first + period:g} s) is shorter than one window "
                         f"({window_s:g} s); give a shorter --window-s")
    size = params.damping_windows
    batches = [starts[i:i + size] for i in range(0, len(starts), size)]
    if workers == 0 and scheduler is None:
        identified = [identify_batch(path, meta, b, window_s, modes, params) for b in batches]
    else:
        from spinsail.pipeline.orchestration.cluster import dask_client

        with dask_client(workers, scheduler) as client:
            futures = client.map(identify_batch, [path] * len(batches), [meta] * len(batches), batches,
                                 window_s=window_s, modes=dict(modes), params=params, pure=False)
            identified = client.gather(futures)
    results = [r for batch in identified for r in batch["windows"]]
    tracks = with_damping_scatter(follow_modes(results, modes, params.tolerance), params.reference_windows)
    tracks = with_span_damping(tracks, [batch["poles"] for batch in identified], size, window_s, hop_s)
    changes = detect_changes(tracks, params.k_sigma, params.m_windows, params.reference_windows,
                             overlap_factor=max(window_s / hop_s, 1.0))
    flagged = {flag: sum(flag in r["flags"] for r in results) for flag in FLAGS if flag != FLAG_MISSING}
    metadata = products.json_safe({
        "product": "tracks",
        "source": meta["source"],
        "spacecraft": meta.get("spacecraft"),
        "notes": source_label(meta["source"]) if meta["source"] == "surrogate" else meta.get("notes"),
        "telemetry": path,
        "epoch_utc": meta.get("epoch_utc"),
        "window_s": window_s,
        "hop_s": hop_s,
        "n_windows": len(results),
        "n_flagged": flagged,
        "fmm_modes": dict(modes),
        "params": {**asdict(params), "window_s": window_s, "hop_s": hop_s},
        "n_changes": len(changes),
        "units": {"window_s": "s", "hop_s": "s", "fmm_modes": "1 (f / spin rate)"},
    })
    return Tracks(tracks=tracks, changes=changes, modes=dict(modes), metadata=metadata)


# ---- products ------------------------------------------------------------------------------------

def changes_header(result: Tracks) -> str:
    """The comment lines above the change-point CSV: what it is, its source, its rule and units."""
    p = result.metadata["params"]
    return (f"Change points of the mode tracks of {result.metadata['telemetry']} ({source_label(result.metadata['source'])}).\n"
            f"Rule: the median of {p['m_windows']} consecutive windows beyond {p['k_sigma']:g} sigma of the windows "
            "just before it (a step) or of the reference since the start or the last change (a drift), confirmed by "
            "the before/after means (docs/tracking.md).\n"
            "Units: " + ", ".join(f"{c} [{u}]" for c, u in CHANGE_COLUMNS.items() if u) + ".")


def write_tracks(result: Tracks, tracks_path: str | os.PathLike, changes_path: str | os.PathLike,
                 figure_path: str | os.PathLike | None = None) -> list[Path]:
    """Write the tracks Parquet, the change-point CSV and (if ``figure_path``) the tracks figure (PNG).

    The files are one unit: all are renamed into place once all were written, or none is
    (:func:`spinsail.core.atomic.atomic_paths`). Returns the paths written, in that order.
    """
    import pyarrow.parquet as pq

    from spinsail.core.atomic import atomic_paths

    dests = [Path(tracks_path), Path(changes_path)] + ([Path(figure_path)] if figure_path is not None else [])
    table = products.to_arrow(result.tracks, result.metadata, TRACK_COLUMNS)
    text = products.csv_text(result.changes, header_comment=changes_header(result))
    figure = result.figure() if figure_path is not None else None
    with atomic_paths(*dests) as temps:
        pq.write_table(table, temps[0], compression="zstd")
        temps[1].write_text(text, encoding="utf-8")
        if figure is not None:
            # Fixed metadata: the same tracks give the same bytes (no creation date).
            figure.savefig(temps[2], format="png", dpi=110, metadata={"Software": None})
    return dests


def product_paths(folder: str | os.PathLike, name: str) -> tuple[Path, Path, Path]:
    """The products of the tracks of NAME in ``folder``: (NAME.tracks.parquet, NAME.changes.csv, NAME.tracks.png)."""
    folder = Path(folder)
    return folder / f"{name}.tracks.parquet", folder / f"{name}.changes.csv", folder / f"{name}.tracks.png"


def read_result(path: str | os.PathLike) -> Tracks:
    """The :class:`Tracks` of a tracks Parquet and the change-point CSV beside it (none if it is absent)."""
    frame, meta = read_tracks(path)
    path = Path(path)
    beside = product_paths(path.parent, path.name.removesuffix(".parquet").removesuffix(".tracks"))[1]
    if beside.is_file():
        changes = products.read_csv(beside, kind="a change-point table", hint="run spinsail track again",
                                    columns=list(CHANGE_COLUMNS), missing="empty")
    else:
        changes = pd.DataFrame({c: [] for c in CHANGE_COLUMNS})
    modes = meta.get("fmm_modes")
    if not isinstance(modes, dict) or not modes:
        raise InputError(f"{path}: no fmm_modes in its metadata; run spinsail track again")
    return Tracks(tracks=frame, changes=changes[list(CHANGE_COLUMNS)], modes=modes, metadata=meta)


def read_tracks(path: str | os.PathLike) -> tuple[pd.DataFrame, dict[str, Any]]:
    """A tracks Parquet (as :func:`write_tracks` writes it): (table, metadata)."""
    frame, meta = products.read_product(path, "tracks", "give a tracks file written by spinsail track")
    missing = [c for c in TRACK_COLUMNS if c not in frame.columns]
    if missing:
        raise InputError(f"{path}: a tracks file without the column(s) {', '.join(missing)} (an earlier spinsail "
                         "wrote it); run spinsail track (or spinsail validate) again")
    return frame, meta
