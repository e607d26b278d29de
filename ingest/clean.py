"""From a RawTable to canonical rows and quarantined rows, losing nothing.

Every record read ends in exactly one of three places: kept, quarantined (with
its raw row number and a reason) or dropped as an exact duplicate of a kept
row. Samples that pass are kept exactly: no resampling, no filtering.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from spinsail.core.errors import InputError
from spinsail.ingest import timescales
from spinsail.ingest.mapping import RATE_COLUMNS, Mapping
from spinsail.ingest.readers import RawTable

QUARANTINE_COLUMNS = ("raw_row", "reason", "raw_text")


@dataclass
class Cleaned:
    frame: pd.DataFrame  # canonical columns, sorted by t
    quarantine: pd.DataFrame  # raw_row, reason, raw_text and the canonical values where known
    duplicates_dropped: int
    epoch_utc: str | None

    @property
    def rows_read(self) -> int:
        return len(self.frame) + len(self.quarantine) + self.duplicates_dropped


def format_utc(ns: int) -> str:
    """ISO 8601 UTC of POSIX nanoseconds, nanoseconds trimmed of trailing zeros (whole seconds kept)."""
    return timescales.format_posix_utc(ns)


def parse_epoch(text: str, where: str) -> tuple[int, str]:
    """(tai_ns, normalised ISO text) of an epoch; naive strings are UTC, 23:59:60 is valid on leap days."""
    try:
        return timescales.parse_utc_epoch(str(text))
    except ValueError:
        raise InputError(f"{where}: epoch {text!r} is not an ISO 8601 UTC time (e.g. 2010-06-09T00:00:00Z)") from None


def _times(raw: RawTable, mapping: Mapping, reason: np.ndarray, where: str) -> tuple[np.ndarray, str | None]:
    """Seconds since the epoch for every record (NaN where the time did not parse), and the epoch.

    ISO 8601 UTC tags count leap seconds: t is elapsed SI seconds (see ``ingest.timescales``).
    """
    epoch_where = f"{mapping.origin}: [time] epoch_utc"
    if mapping.time_format == "index":
        # Every data record is one sample slot, rejected or not: t = start + k * period.
        t = mapping.start_s + np.arange(len(raw), dtype=np.float64) * mapping.sample_period_s
        epoch = parse_epoch(mapping.epoch_utc, epoch_where)[1] if mapping.epoch_utc is not None else None
        return t, epoch
    col = raw.fields["t"]
    if mapping.time_format == "iso8601":
        if col.dtype == object:
            tai, valid, label = timescales.utc_texts_to_tai_ns(col)
            bad = ~valid & (reason == None)  # noqa: E711
            beyond = [i for i in np.nonzero(bad)[0] if timescales.iso_outside_range(col[i])]
            if beyond:
                raise InputError(f"{where}: row {int(raw.raw_row[beyond[0]])}, column t: time tag {col[beyond[0]]!r} "
                                 f"is outside {timescales.RANGE_TEXT}, the instants a UTC timestamp holds "
                                 f"({len(beyond)} row(s) in all); check the time column")
            for i in np.nonzero(bad)[0]:
                reason[i] = f"time tag {col[i]!r} is not ISO 8601 UTC" if col[i] is not None else "field t is empty"
        else:
            posix = col.astype("datetime64[ns]").astype(np.int64)
            tai = timescales.posix_to_tai_ns(posix)
            valid = np.ones(len(raw), dtype=bool)
            label = None
        valid &= reason == None  # noqa: E711
        if mapping.epoch_utc is not None:
            epoch_tai, epoch = parse_epoch(mapping.epoch_utc, epoch_where)
        elif valid.any():
            first = int(np.flatnonzero(valid)[np.argmin(tai[valid])])
            epoch_tai = int(tai[first])
            epoch = label[first] if label is not None else format_utc(int(posix[first]))
        else:
            return np.full(len(raw), np.nan), None
        t = np.where(valid, (tai - epoch_tai) / 1e9, np.nan)
        return t, epoch
    values = col * mapping.scale.get("t", 1.0) + mapping.offset.get("t", 0.0)
    if mapping.time_format == "counts":
        values = (values - mapping.counts_offset) * mapping.counts_scale_s
    epoch = None
    if mapping.epoch_utc is not None:
        epoch = parse_epoch(mapping.epoch_utc, epoch_where)[1]
    return np.asarray(values, dtype=np.float64), epoch


def _check_utc_range(raw: RawTable, t: np.ndarray, epoch: str, reason: np.ndarray, where: str) -> None:
    """Refuse the first row whose UTC instant (``t`` s after ``epoch``) a timestamp cannot hold.

    Such a row would wrap around int64 nanoseconds in the ``utc`` column (to 1677, say) and is
    no telemetry: a wrong epoch_utc, time format or scale is the likely cause.
    """
    epoch_tai = parse_epoch(epoch, where)[0]
    bad = (reason == None) & np.isfinite(t) & timescales.elapsed_outside_range(epoch_tai, t)  # noqa: E711
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{where}: row {int(raw.raw_row[i])}, column t: {t[i]:.9g} s after the epoch {epoch} is "
                         f"outside {timescales.RANGE_TEXT}, the instants a UTC timestamp holds, or more than 292 years from it "
                         f"({int(bad.sum())} row(s) in all); check the time column, [time] format and epoch_utc")


def clean(raw: RawTable, mapping: Mapping, where: str) -> Cleaned:
    """Convert units, judge every record, sort by time and resolve duplicates."""
    n = len(raw)
    reason = raw.reason.copy()
    t, epoch = _times(raw, mapping, reason, where)
    if epoch is not None:
        _check_utc_range(raw, t, epoch, reason, where)
    columns: dict[str, np.ndarray] = {"t": t}
    for name in RATE_COLUMNS:
        v = raw.fields[name] * mapping.scale.get(name, 1.0) + mapping.offset.get(name, 0.0)
        columns[name] = v * mapping.rate_factor(name)
    for name in mapping.extra:
        columns[name] = raw.fields[name] * mapping.scale.get(name, 1.0) + mapping.offset.get(name, 0.0)

    ok = reason == None  # noqa: E711
    for name, v in columns.items():
        bad = ok & ~np.isfinite(v)
        for i in np.nonzero(bad)[0]:
            reason[i] = f"non-finite {name} ({v[i]})"
        ok &= ~bad
    limit = mapping.max_rate_rad_s
    for name in RATE_COLUMNS:
        v = columns[name]
        bad = ok & (np.abs(v) > limit)
        for i in np.nonzero(bad)[0]:
            reason[i] = f"|{name}| = {abs(v[i]):.6g} rad/s is beyond the physical limit {limit:g} rad/s (max_rate_rad_s)"
        ok &= ~bad

    # Sort the good rows by time (stable: file order breaks ties) and resolve duplicates.
    good = np.nonzero(ok)[0]
    order = good[np.argsort(t[good], kind="stable")]
    ts = t[order]
    new_group = np.ones(order.size, dtype=bool)
    new_group[1:] = ts[1:] != ts[:-1]
    dropped = 0
    keep = order
    if not new_group.all():
        gid = np.cumsum(new_group) - 1
        first = np.nonzero(new_group)[0][gid]
        differs = np.zeros(order.size, dtype=bool)
        for v in columns.values():
            vs = v[order]
            differs |= vs != vs[first]
        conflict = np.bincount(gid, weights=differs.astype(np.float64)) > 0
        conflict_row = conflict[gid]
        sizes = np.bincount(gid)
        for pos in np.nonzero(conflict_row)[0]:
            reason[order[pos]] = (
                f"conflicting duplicate: {sizes[gid[pos]]} rows at t = {ts[pos]:.9g} s with different values"
            )
        keep = order[new_group & ~conflict_row]
        dropped = int(np.count_nonzero(~new_group & ~conflict_row))

    frame = pd.DataFrame({name: v[keep] for name, v in columns.items()})
    rejected = np.nonzero(reason != None)[0]  # noqa: E711
    quarantine = pd.DataFrame(
        {
            "raw_row": raw.raw_row[rejected],
            "reason": pd.array(reason[rejected].tolist(), dtype="string"),
            "raw_text": pd.array(raw.texts(rejected), dtype="string"),
            **{name: v[rejected] for name, v in columns.items()},
        }
    )
    assert len(frame) + len(quarantine) + dropped == n, "row accounting does not balance"
    return Cleaned(frame=frame, quarantine=quarantine, duplicates_dropped=dropped, epoch_utc=epoch)
