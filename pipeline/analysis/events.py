"""Events: the catalogue (data/ikaros/events.toml) and detection from telemetry alone.

Catalogue entries (``[[event]]`` tables): ``name``, ``kind`` (deployment,
reorientation or other), the time as ``utc`` (ISO 8601) or ``t`` (s since the
telemetry epoch), ``window_start_s`` (offset of the analysis window from the event
[s]), ``window_duration_s`` [s], ``axis`` (wx or wy) and ``telemetry`` (the raw
file, relative to the catalogue).

Detection (pure functions of arrays; rates in rad/s, times in s):

- spin steps: the difference of the mean spin rate over ``half_window_s`` after and
  before each instant; a step is a maximum of its size above both ``SPIN_STEP_SIGMAS``
  noise levels and ``MIN_SPIN_STEP_FRACTION`` of the spin rate. Its time is where the
  spin is halfway between the old and new levels.
- transverse-rate energy onsets: the log ratio of the mean of wx^2 + wy^2 after and
  before each instant; an onset is a maximum above ``log(ENERGY_RATIO)``, timed at the
  first instant the short-term energy exceeds ``ENERGY_RATIO`` times the level before.
- thruster bursts: runs of a nonzero thruster flag; pulses closer than
  ``BURST_GAP_S`` form one burst, timed at its first pulse.

Detections within ``CLUSTER_S`` of each other are one event, timed by the thruster
flag if present, else by the energy onset, else by the spin step.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import scipy.signal

from spinsail.core import arguments
from spinsail.core import products
from spinsail.core.errors import InputError
from spinsail.core.tomlfile import parse_toml, read_toml
from spinsail.core.tomltable import Table, check_keys

KINDS = ("deployment", "reorientation", "other")
AXES = ("wx", "wy")
DEFAULT_HALF_WINDOW_S = 300.0  # long against the mode periods (12-46 s), short against the records
SPIN_STEP_SIGMAS = 8.0
MIN_SPIN_STEP_FRACTION = 0.01  # a spin change below 1 % of the spin rate is not an event
ENERGY_RATIO = 10.0  # a tenfold rise of transverse-rate energy
ENERGY_SMOOTH_S = 10.0
BURST_GAP_S = 300.0
CLUSTER_S = 120.0
DEFAULT_WINDOW_OFFSET_S = 120.0  # after the event (or after the last thruster pulse, + 60 s)
DEFAULT_WINDOW_DURATION_S = 10_000.0
# Thruster flag bit masks (bit k-1 = thruster k), paper section 3.2.
REORIENTATION_MASKS = (0b0011, 0b1100)
# Most events one catalogue or campaign may hold (docs/errors.md, input limits): a mission's
# deployments and manoeuvres number in the hundreds; the limit keeps a mistaken file from
# taking minutes before it is refused.
MAX_EVENTS = 100_000


@dataclass(frozen=True)
class Event:
    name: str
    kind: str
    t_s: float | None  # s since the telemetry epoch (None when only utc is known)
    utc: str | None
    window_start_s: float  # offset from the event
    window_duration_s: float
    axis: str = "wx"
    telemetry: str | None = None

    def __post_init__(self) -> None:
        arguments.identifier("name", self.name)
        arguments.text("kind", self.kind)
        arguments.optional(arguments.finite_number, "t_s", self.t_s, unit="s")
        arguments.optional(arguments.text, "utc", self.utc)
        if self.t_s is None and self.utc is None:
            raise arguments.BadValue(f"event {self.name!r}: t_s = None and utc = None; give its time as t_s [s] or utc")
        arguments.finite_number("window_start_s", self.window_start_s, unit="s")
        arguments.positive("window_duration_s", self.window_duration_s, unit="s")
        arguments.choice("axis", self.axis, AXES)
        arguments.optional(arguments.text, "telemetry", self.telemetry)

    def time_s(self, epoch_utc: str | None) -> float:
        """Event time in s since ``epoch_utc`` (the telemetry's epoch)."""
        if self.t_s is not None:
            return self.t_s
        if epoch_utc is None:
            raise InputError(f"event {self.name!r}: given in UTC but the telemetry has no epoch_utc; give t instead")
        return elapsed_s(self.utc, epoch_utc, f"event {self.name!r}")


@dataclass(frozen=True)
class Candidate:
    t_s: float
    kind: str
    evidence: list[str] = field(default_factory=list)
    spin_step_hz: float = math.nan
    energy_ratio: float = math.nan
    thruster_mask: int = 0
    n_pulses: int = 0
    burst_end_s: float = math.nan


def parse_utc(text: str, where: str) -> datetime:
    try:
        stamp = datetime.fromisoformat(str(text).replace("z", "Z"))
    except ValueError:
        raise InputError(f"{where}: {text!r} is not an ISO 8601 UTC time (e.g. 2010-06-09T07:40:00Z)") from None
    if stamp.tzinfo is None:
        stamp = stamp.replace(tzinfo=timezone.utc)
    return stamp


def elapsed_s(utc: str, epoch_utc: str, where: str) -> float:
    """Seconds from ``epoch_utc`` to the UTC instant ``utc`` as the data's ``t`` counts them (elapsed
    SI seconds: a leap second between the two counts; a ``23:59:60`` tag is the leap second itself)."""
    from spinsail.ingest.timescales import parse_utc_epoch

    instants = []
    for text, name in ((utc, where), (epoch_utc, "telemetry epoch_utc")):
        try:
            instants.append(parse_utc_epoch(str(text))[0])
        except ValueError:
            raise InputError(f"{name}: {text!r} is not an ISO 8601 UTC time (e.g. 2010-06-09T07:40:00Z)") from None
    return (instants[0] - instants[1]) / 1e9


def utc_after(epoch_utc: str, t_s: float) -> str:
    """The UTC instant ``t_s`` [elapsed SI s, as the data's ``t``] after ``epoch_utc``, ISO 8601 to the millisecond."""
    from spinsail.ingest.timescales import utc_stamps

    stamp = utc_stamps(np.array([float(t_s)]), epoch_utc).iloc[0]
    return stamp.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def parse_catalogue(text: str, where: str) -> list[Event]:
    """Events of a catalogue TOML text; ``where`` names the file in errors."""
    return catalogue_events(parse_toml(text, where, "event catalogue"), where)


def catalogue_events(doc: dict, where: str) -> list[Event]:
    """Events of a parsed catalogue document; ``where`` names the file in errors."""
    entries = Table(doc, "", where).tables("event", maximum=MAX_EVENTS)
    if not entries:
        raise InputError(f"{where}: no [[event]] tables; see data/ikaros/events.toml for the format")
    check_keys(doc, ("event",), "", where)
    events, seen = [], set()
    for e in entries:
        name = e.name("name")
        at = f"{where}: event {name!r}"
        if name in seen:
            raise InputError(f"{at}: the name appears twice; names must be unique")
        seen.add(name)
        kind = e.string("kind", "other", choices=KINDS)
        if e.has("t") == e.has("utc"):
            raise InputError(f"{at}: give the time as exactly one of t (s since the telemetry epoch) or utc")
        utc = e.string("utc", None)
        if utc is not None:
            parse_utc(utc, at)
        t = e.number("t", None)
        axis = e.string("axis", "wx", choices=AXES)
        start = e.number("window_start_s", DEFAULT_WINDOW_OFFSET_S)
        duration = e.number("window_duration_s", DEFAULT_WINDOW_DURATION_S, positive=True)
        telemetry = e.string("telemetry", None, nonempty=True)
        e.done()
        events.append(Event(name, kind, t, utc, start, duration, axis, telemetry))
    return events


def bundled_catalogue() -> Path:
    """The installed IKAROS event catalogue (package data; the repository's data/ikaros/events.toml)."""
    from importlib import resources

    return Path(str(resources.files("spinsail.data.ikaros") / "events.toml"))


def load_catalogue(path: str | os.PathLike) -> list[Event]:
    """Events of a catalogue TOML file (a regular file within its size limit, spinsail.core.inputs)."""
    return catalogue_events(read_toml(path, "event catalogue"), str(path))


def find_event(events: list[Event], name: str, where: str) -> Event:
    for e in events:
        if e.name == name:
            return e
    raise InputError(f"{where}: no event named {name!r}; known: {', '.join(e.name for e in events)}")


def catalogue_document(events: list[Event]) -> dict[str, Any]:
    """``events`` as the TOML document of a catalogue (``[[event]]`` tables), as :func:`load_catalogue` reads it."""
    tables = []
    for e in events:
        table: dict[str, Any] = {"name": e.name, "kind": e.kind}
        table.update({"utc": e.utc} if e.t_s is None else {"t": e.t_s})
        table.update({"window_start_s": e.window_start_s, "window_duration_s": e.window_duration_s, "axis": e.axis})
        if e.telemetry:
            table["telemetry"] = e.telemetry
        tables.append(table)
    return {"event": tables} if tables else {}


def render_catalogue(events: list[Event], header: str) -> str:
    """The text of a catalogue of ``events`` below ``header`` (``#`` lines)."""
    return products.toml_text(catalogue_document(events), header_comment=header)


def write_catalogue(path: str | os.PathLike, events: list[Event], header: str) -> Path:
    """Atomically write a catalogue of ``events`` below ``header`` (``#`` lines); returns the path."""
    return products.write_toml(path, catalogue_document(events), header_comment=header)


# ---- detection --------------------------------------------------------------------------------


def _uniform(t: np.ndarray, period_s: float, *columns: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Columns on a uniform grid over t, with a mask of grid points that had a sample."""
    grid = t[0] + period_s * np.arange(int(math.floor((t[-1] - t[0]) / period_s + 1e-6)) + 1)
    pos = np.clip(np.searchsorted(t, grid), 1, t.size - 1)
    near = np.minimum(np.abs(t[pos] - grid), np.abs(t[pos - 1] - grid)) <= 0.5 * period_s
    return grid, near, [np.interp(grid, t, c) for c in columns]


def _side_means(x: np.ndarray, valid: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Means of valid x over the n samples before and the n samples from each index (nan where too few)."""
    cs = np.concatenate([[0.0], np.cumsum(np.where(valid, x, 0.0))])
    cn = np.concatenate([[0], np.cumsum(valid)])
    i = np.arange(x.size)
    lo, hi = np.clip(i - n, 0, x.size), np.clip(i + n, 0, x.size)
    n_before, n_after = cn[i] - cn[lo], cn[hi] - cn[i]
    full = (i - n >= 0) & (i + n <= x.size)
    with np.errstate(invalid="ignore", divide="ignore"):
        before = np.where(full & (n_before > n // 2), (cs[i] - cs[lo]) / n_before, np.nan)
        after = np.where(full & (n_after > n // 2), (cs[hi] - cs[i]) / n_after, np.nan)
    return before, after


def spin_steps(t: np.ndarray, valid: np.ndarray, wz: np.ndarray, period_s: float,
               half_window_s: float = DEFAULT_HALF_WINDOW_S) -> list[tuple[float, float]]:
    """(time [s], step [Hz]) of each step of the spin rate wz/2pi on the uniform grid t."""
    n = max(2, int(round(half_window_s / period_s)))
    spin = wz / (2.0 * math.pi)
    before, after = _side_means(spin, valid, n)
    d = after - before
    finite = np.isfinite(d)
    if not finite.any():
        return []
    # Noise of d from the spread of the spin rate about its local mean (robust: median absolute deviation).
    smooth = np.where(np.isfinite(before), before, np.nanmedian(spin))
    resid = (spin - smooth)[valid & np.isfinite(before)]
    sigma = 1.4826 * float(np.median(np.abs(resid - np.median(resid)))) if resid.size else 0.0
    sigma_d = sigma * math.sqrt(2.0 / n)
    threshold = max(SPIN_STEP_SIGMAS * sigma_d, MIN_SPIN_STEP_FRACTION * float(np.median(np.abs(spin))))
    mag = np.where(finite, np.abs(d), 0.0)
    idx, _ = scipy.signal.find_peaks(mag, height=threshold, distance=n)
    return [(float(t[i]), float(d[i])) for i in idx]


def energy_onsets(t: np.ndarray, valid: np.ndarray, wx: np.ndarray, wy: np.ndarray, period_s: float,
                  half_window_s: float = DEFAULT_HALF_WINDOW_S) -> list[tuple[float, float]]:
    """(onset time [s], energy ratio after/before) of each rise of wx^2 + wy^2 on the uniform grid t."""
    n = max(2, int(round(half_window_s / period_s)))
    e = wx**2 + wy**2
    before, after = _side_means(e, valid, n)
    with np.errstate(invalid="ignore", divide="ignore"):
        log_ratio = np.log(after / before)
    score = np.where(np.isfinite(log_ratio), log_ratio, 0.0)
    idx, _ = scipy.signal.find_peaks(score, height=math.log(ENERGY_RATIO), distance=n)
    m = max(1, int(round(ENERGY_SMOOTH_S / period_s)))
    kernel = np.ones(m) / m
    e_short = np.convolve(np.where(valid, e, 0.0), kernel, mode="same") / np.maximum(
        np.convolve(valid.astype(float), kernel, mode="same"), 1e-12)
    out = []
    for i in idx:
        level = ENERGY_RATIO * before[i]
        lo = max(0, i - n)
        above = np.nonzero((e_short[lo : i + n] > level) & valid[lo : i + n])[0]
        onset = lo + int(above[0]) if above.size else int(i)
        out.append((float(t[onset]), float(math.exp(score[i]))))
    return out


def thruster_bursts(t: np.ndarray, flag: np.ndarray, gap_s: float = BURST_GAP_S) -> list[tuple[float, float, int, int]]:
    """(first pulse start [s], last pulse end [s], number of pulses, OR of the flag masks) per burst."""
    on = np.asarray(flag) > 0
    if not on.any():
        return []
    rises = np.nonzero(on & ~np.concatenate([[False], on[:-1]]))[0]
    falls = np.nonzero(on & ~np.concatenate([on[1:], [False]]))[0]
    bursts: list[list] = []
    for r, f in zip(rises, falls, strict=True):
        mask = int(np.bitwise_or.reduce(np.asarray(flag[r : f + 1], dtype=np.int64)))
        if bursts and t[r] - bursts[-1][1] <= gap_s:
            bursts[-1][1], bursts[-1][2], bursts[-1][3] = float(t[f]), bursts[-1][2] + 1, bursts[-1][3] | mask
        else:
            bursts.append([float(t[r]), float(t[f]), 1, mask])
    return [tuple(b) for b in bursts]


def detect_events(t: np.ndarray, wx: np.ndarray, wy: np.ndarray, wz: np.ndarray, period_s: float,
                  flag: np.ndarray | None = None, half_window_s: float = DEFAULT_HALF_WINDOW_S) -> list[Candidate]:
    """Candidate events in canonical telemetry (t [s], rates [rad/s]); see the module text."""
    t = np.asarray(t, dtype=np.float64)
    if t.size < 4 * half_window_s / period_s:
        raise InputError(f"telemetry of {t[-1] - t[0]:g} s: detection needs at least {4 * half_window_s:g} s")
    grid, valid, cols = _uniform(t, period_s, wx, wy, wz)
    found: list[tuple[float, str, dict]] = []
    for ts, step in spin_steps(grid, valid, cols[2], period_s, half_window_s):
        found.append((ts, "spin", {"spin_step_hz": step}))
    for ts, ratio in energy_onsets(grid, valid, cols[0], cols[1], period_s, half_window_s):
        found.append((ts, "energy", {"energy_ratio": ratio}))
    if flag is not None:
        # The flag is a bit mask: take the raw samples, not an interpolation.
        for start, end, n_pulses, mask in thruster_bursts(t, np.asarray(flag)):
            found.append((start, "thruster", {"thruster_mask": mask, "n_pulses": n_pulses, "burst_end_s": end}))
    found.sort(key=lambda item: item[0])
    clusters: list[list] = []
    for item in found:
        if clusters and item[0] - clusters[-1][0][0] <= CLUSTER_S:
            clusters[-1].append(item)
        else:
            clusters.append([item])
    return [_candidate(c) for c in clusters]


def _candidate(cluster: list) -> Candidate:
    by = {}
    for ts, what, info in cluster:
        by.setdefault(what, (ts, info))
    fields: dict = {}
    evidence = []
    if "spin" in by:
        fields["spin_step_hz"] = by["spin"][1]["spin_step_hz"]
        evidence.append(f"spin step {fields['spin_step_hz']:+.4g} Hz at {by['spin'][0]:.0f} s")
    if "energy" in by:
        fields["energy_ratio"] = by["energy"][1]["energy_ratio"]
        evidence.append(f"transverse energy x{fields['energy_ratio']:.3g} from {by['energy'][0]:.0f} s")
    if "thruster" in by:
        info = by["thruster"][1]
        fields.update(thruster_mask=info["thruster_mask"], n_pulses=info["n_pulses"], burst_end_s=info["burst_end_s"])
        thrusters = "+".join(str(k + 1) for k in range(8) if info["thruster_mask"] >> k & 1)
        evidence.append(f"thrusters {thrusters}: {info['n_pulses']} pulse(s) from {by['thruster'][0]:.0f} s")
    t_event = next(by[w][0] for w in ("thruster", "energy", "spin") if w in by)
    if "thruster" in by:
        kind = "reorientation" if fields["thruster_mask"] in REORIENTATION_MASKS else "other"
    elif "spin" in by and "energy" in by and fields["spin_step_hz"] < 0:
        kind = "deployment"  # the spin drops as the sail's inertia grows, and the sail starts to oscillate
    else:
        kind = "other"
    return Candidate(t_s=t_event, kind=kind, evidence=evidence, **fields)


def candidates_to_events(candidates: list[Candidate], t_end_s: float, telemetry: str | None,
                         epoch_utc: str | None) -> list[Event]:
    """Catalogue entries for detected candidates, with a default window that fits in the data."""
    events, counts = [], {}
    for c in candidates:
        counts[c.kind] = counts.get(c.kind, 0) + 1
        name = f"detected_{c.kind}_{counts[c.kind]}"
        offset = DEFAULT_WINDOW_OFFSET_S
        if math.isfinite(c.burst_end_s):
            offset = max(offset, c.burst_end_s - c.t_s + 60.0)
        duration = float(min(DEFAULT_WINDOW_DURATION_S, math.floor(t_end_s - c.t_s - offset)))
        if duration <= 0:
            continue
        utc = utc_after(epoch_utc, c.t_s) if epoch_utc else None
        events.append(Event(name, c.kind, None if utc else c.t_s, utc, float(offset), duration, "wx", telemetry))
    return events
