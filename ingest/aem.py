"""CCSDS Attitude Ephemeris Messages (AEM, CCSDS 504.0-B) to a RawTable of body rates.

An AEM holds one or more segments, each a metadata block (object, the two reference
frames, time system, attitude data type) and a data block of attitude states over
time. Only data types that carry angular velocity give body rates:

==============  ========================  ==========================================
AEM version     data type                 rates (deg/s) and the frame they are in
==============  ========================  ==========================================
1.0             QUATERNION/RATE           X_RATE Y_RATE Z_RATE in RATE_FRAME
1.0             EULER_ANGLE/RATE          X_RATE Y_RATE Z_RATE in RATE_FRAME
2.0             QUATERNION/ANGVEL         ANGVEL_X ANGVEL_Y ANGVEL_Z in ANGVEL_FRAME
2.0             EULER_ANGLE/ANGVEL        ANGVEL_X ANGVEL_Y ANGVEL_Z in ANGVEL_FRAME
==============  ========================  ==========================================

A segment of any other type (attitude only, derivatives of the attitude parameters,
spin and nutation), or whose rates are not in a spacecraft body frame (``SC_BODY_n``),
is refused naming the segment and the reason: spinsail needs gyro-like body rates.

KVN messages are read by the strict reader here (every keyword checked, every data
line counted); XML messages by the ``ccsds-ndm`` package, which checks them against
the standard's schema. Each segment's metadata goes into the canonical file's
metadata under ``aem``. Epochs in any of UTC, TAI, TT, TDB, TCG, TCB or GPS become
elapsed SI seconds since the earliest epoch of the message (``ingest.timescales``).
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from datetime import date, timedelta
from pathlib import Path

import numpy as np
import pandas as pd

from spinsail.core.errors import InputError
from spinsail.core.inputs import read_input
from spinsail.ingest import timescales
from spinsail.ingest.mapping import Mapping
from spinsail.ingest.readers import TEXT_ENCODING, RawTable, scan_text

VERSIONS = ("1.0", "2.0")
HEADER_KEYS = {"COMMENT", "CREATION_DATE", "ORIGINATOR", "MESSAGE_ID", "CLASSIFICATION"}
HEADER_REQUIRED = ("CREATION_DATE", "ORIGINATOR")
_META_COMMON = {"COMMENT", "OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME_A", "REF_FRAME_B", "TIME_SYSTEM",
                "START_TIME", "USEABLE_START_TIME", "USEABLE_STOP_TIME", "STOP_TIME", "ATTITUDE_TYPE",
                "EULER_ROT_SEQ", "INTERPOLATION_METHOD", "INTERPOLATION_DEGREE"}
META_KEYS = {"1.0": _META_COMMON | {"ATTITUDE_DIR", "QUATERNION_TYPE", "RATE_FRAME"},
             "2.0": _META_COMMON | {"ANGVEL_FRAME"}}
_META_REQUIRED_COMMON = ("OBJECT_NAME", "OBJECT_ID", "REF_FRAME_A", "REF_FRAME_B", "TIME_SYSTEM", "START_TIME",
                         "STOP_TIME", "ATTITUDE_TYPE")
META_REQUIRED = {"1.0": _META_REQUIRED_COMMON + ("ATTITUDE_DIR",), "2.0": _META_REQUIRED_COMMON}
# data type -> numbers after the epoch on a data line, per version
DATA_VALUES = {
    "1.0": {"QUATERNION": 4, "QUATERNION/DERIVATIVE": 8, "QUATERNION/RATE": 7, "EULER_ANGLE": 3,
            "EULER_ANGLE/RATE": 6, "SPIN": 4, "SPIN/NUTATION": 7},
    "2.0": {"QUATERNION": 4, "QUATERNION/DERIVATIVE": 8, "QUATERNION/ANGVEL": 7, "EULER_ANGLE": 3,
            "EULER_ANGLE/DERIVATIVE": 6, "EULER_ANGLE/ANGVEL": 6, "SPIN": 4, "SPIN/NUTATION": 7,
            "SPIN/NUTATION_MOM": 7},
}
# data types with angular velocity -> index of its first component among the numbers
RATE_START = {"QUATERNION/RATE": 4, "EULER_ANGLE/RATE": 3, "QUATERNION/ANGVEL": 4, "EULER_ANGLE/ANGVEL": 3}
TIME_SYSTEMS = ("UTC", "TAI", "TT", "TDB", "TCG", "TCB", "GPS")
BODY_FRAME = re.compile(r"^SC_BODY_\d+$")
_DOY = re.compile(r"^(\d{4})-(\d{3})T(.*)$")
_KEY_VALUE = re.compile(r"^([A-Z][A-Z0-9_]*)\s*=\s*(.*?)\s*$")
# A quaternion's norm may differ from 1 by rounding of its printed digits; beyond this the
# state is corrupt (a zero or scaled quaternion) and its row is quarantined with the reason.
QUATERNION_NORM_TOLERANCE = 1e-3


@dataclass
class Segment:
    """One AEM segment as read: metadata, and per attitude state its epoch, rates, row and text."""

    number: int  # 1-based within the message
    where: str  # "segment 2 (line 31)" or "segment 2"
    meta: dict[str, str] = field(default_factory=dict)
    epochs: list[str] = field(default_factory=list)
    rates_deg_s: list[tuple[float, float, float]] = field(default_factory=list)
    rows: list[int] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)
    reasons: list[str | None] = field(default_factory=list)  # why a state is quarantined; None: kept


def read_aem(path: Path, mapping: Mapping) -> RawTable:
    """Every attitude state of every segment of an AEM (KVN or XML), rates in deg/s, t from the epochs."""
    sha256 = scan_text(path, "AEM").sha256
    with path.open("r", encoding=TEXT_ENCODING) as fh:
        head = fh.read(4096)
    if head.lstrip().startswith("<"):
        # parsed whole by ccsds-ndm, so its size is limited (scan_text has checked it is UTF-8)
        version, segments = _read_xml(path, read_input(path, "AEM XML").decode(TEXT_ENCODING))
    else:
        with path.open("r", encoding=TEXT_ENCODING) as fh:  # streamed: memory follows the data lines
            version, segments = _read_kvn(path, fh)
    if not segments:
        raise InputError(f"{path}: the AEM has no segment (no META_START); give a message with attitude data")
    tai_parts = [_epochs_tai_ns(path, seg) for seg in segments]
    _segments_in_order(path, segments, tai_parts)
    tai = np.concatenate(tai_parts)
    if tai.size == 0:
        raise InputError(f"{path}: the AEM's segments hold no attitude states; give a message with data lines")
    first = int(np.argmin(tai))
    epoch_tai = int(tai[first])
    t = (tai - epoch_tai) / 1e9
    rates = np.array([r for seg in segments for r in seg.rates_deg_s], dtype=np.float64).reshape(-1, 3)
    n = t.size
    epoch_utc = _tai_ns_to_utc_text(epoch_tai)
    meta = {
        "aem": {
            "version": version,
            "rates": "angular velocity in the segment's rate frame, deg/s in the message, rad/s here",
            "segments": [
                {"segment": seg.number, "states": len(seg.epochs), **{k.lower(): v for k, v in seg.meta.items()
                                                                      if k != "COMMENT"}}
                for seg in segments
            ],
        }
    }
    return RawTable(
        raw_row=np.array([r for seg in segments for r in seg.rows], dtype=np.int64),
        fields={"t": t, "wx": rates[:, 0], "wy": rates[:, 1], "wz": rates[:, 2]},
        reason=np.array([r for seg in segments for r in seg.reasons], dtype=object),
        raw_text=np.array([x for seg in segments for x in seg.texts], dtype=object),
        sha256=sha256,
        epoch_utc=epoch_utc,
        metadata=meta,
    )


# ---- KVN ---------------------------------------------------------------------------------------


def _read_kvn(path: Path, lines: Iterable[str]) -> tuple[str, list[Segment]]:
    """The strict KVN reader: header, then META_START..META_STOP DATA_START..DATA_STOP per segment."""
    version = None
    header: dict[str, str] = {}
    segments: list[Segment] = []
    seg: Segment | None = None
    state = "version"  # version -> header -> meta -> between -> data -> after
    for number, line in enumerate(lines, start=1):
        stripped = line.strip()
        if not stripped:
            continue
        at = f"{path}: line {number}"
        if stripped.startswith("COMMENT") and (len(stripped) == 7 or stripped[7] in " \t") and state != "data":
            continue
        if state == "version":
            kv = _KEY_VALUE.match(stripped)
            if kv is None or kv.group(1) != "CCSDS_AEM_VERS":
                raise InputError(f"{at}: an AEM starts with CCSDS_AEM_VERS = 1.0 or 2.0, not {stripped[:40]!r}; "
                                 "is this a CCSDS attitude ephemeris message?")
            version = kv.group(2)
            if version not in VERSIONS:
                raise InputError(f"{at}: CCSDS_AEM_VERS {version!r} is not one of {', '.join(VERSIONS)}")
            state = "header"
            continue
        if stripped == "META_START":
            if state not in ("header", "after"):
                raise InputError(f"{at}: META_START inside {seg.where if seg else 'the header'}; "
                                 "close the segment's DATA_STOP first")
            if state == "header":
                missing = [k for k in HEADER_REQUIRED if k not in header]
                if missing:
                    raise InputError(f"{at}: the header lacks {', '.join(missing)}; add it before META_START")
            seg = Segment(number=len(segments) + 1, where=f"segment {len(segments) + 1} (line {number})")
            segments.append(seg)
            state = "meta"
            continue
        if state == "header":
            header.update([_key_value(at, stripped, HEADER_KEYS, "header")])
            continue
        if state == "meta":
            if stripped == "META_STOP":
                missing = [k for k in META_REQUIRED[version] if k not in seg.meta]
                if missing:
                    raise InputError(f"{path}: {seg.where}: metadata lacks {', '.join(missing)}")
                _check_segment(path, version, seg)
                state = "between"
                continue
            key, value = _key_value(at, stripped, META_KEYS[version], f"{seg.where} metadata (AEM {version})")
            if key in seg.meta:
                raise InputError(f"{at}: {key} given twice in {seg.where}")
            seg.meta[key] = value
            continue
        if state == "between":
            if stripped != "DATA_START":
                raise InputError(f"{at}: expected DATA_START after META_STOP of {seg.where}, found {stripped[:40]!r}")
            state = "data"
            continue
        if state == "data":
            if stripped == "DATA_STOP":
                state = "after"
                continue
            if stripped.startswith("COMMENT"):
                if seg.epochs:
                    raise InputError(f"{at}: COMMENT among the data lines of {seg.where}; "
                                     "comments belong before the first data line")
                continue
            _data_line(path, version, seg, number, line)
            continue
        raise InputError(f"{at}: {stripped[:40]!r} after DATA_STOP of {seg.where}; expected META_START or the end")
    if state == "version":
        raise InputError(f"{path}: no CCSDS_AEM_VERS line; is this a CCSDS attitude ephemeris message?")
    if state in ("meta", "between", "data"):
        missing = {"meta": "META_STOP", "between": "DATA_START", "data": "DATA_STOP"}[state]
        raise InputError(f"{path}: {seg.where}: the file ends before its {missing} (truncated?)")
    return version, segments


def _key_value(at: str, stripped: str, allowed: set[str], block: str) -> tuple[str, str]:
    kv = _KEY_VALUE.match(stripped)
    if kv is None:
        raise InputError(f"{at}: {stripped[:40]!r} is not KEYWORD = value in the {block}")
    key, value = kv.group(1), kv.group(2)
    if key not in allowed:
        raise InputError(f"{at}: unknown keyword {key} in the {block}; allowed: {', '.join(sorted(allowed))}")
    if not value:
        raise InputError(f"{at}: {key} has no value")
    return key, value


def _data_line(path: Path, version: str, seg: Segment, number: int, line: str) -> None:
    at = f"{path}: line {number} ({seg.where})"
    kind = seg.meta.get("ATTITUDE_TYPE", "").upper()
    expected = DATA_VALUES[version].get(kind)
    if expected is None:
        raise InputError(f"{path}: {seg.where}: ATTITUDE_TYPE {seg.meta.get('ATTITUDE_TYPE')!r} is not an AEM "
                         f"{version} data type ({', '.join(DATA_VALUES[version])})")
    cells = line.split()
    if len(cells) != expected + 1:
        raise InputError(f"{at}: {len(cells)} fields, a {kind} line has an epoch and {expected} numbers")
    try:
        values = [float(c) for c in cells[1:]]
    except ValueError:
        bad = next(c for c in cells[1:] if not _is_number(c))
        raise InputError(f"{at}: {bad!r} is not a number") from None
    start = RATE_START[kind]  # the segment was checked at its META_STOP: its type has rates
    seg.epochs.append(cells[0])
    seg.rates_deg_s.append(tuple(values[start:start + 3]))
    seg.rows.append(number)
    seg.texts.append(line.rstrip("\r\n"))
    seg.reasons.append(quaternion_reason(values[:4]) if kind.startswith("QUATERNION") else None)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


# ---- XML (ccsds-ndm) -------------------------------------------------------------------------------


# ccsds-ndm is GPL-3.0, so it is the optional extra aem-xml, not a dependency of spinsail's core.
AEM_XML_EXTRA = "pip install 'spinsail[aem-xml]'"


def _ndm_io(path: Path):
    """ccsds-ndm's reader class; without the aem-xml extra, an InputError saying how to install it."""
    try:
        from ccsds_ndm.ndm_io import NdmIo
    except ImportError:
        raise InputError(f"{path}: an AEM in XML needs the optional package ccsds-ndm (GPL-3.0), "
                         f"which is not installed: {AEM_XML_EXTRA} (KVN AEMs need nothing more)") from None
    return NdmIo


def _read_xml(path: Path, text: str) -> tuple[str, list[Segment]]:
    """An XML AEM through ccsds-ndm (schema-checked), into the same segments as the KVN reader."""
    from xml.etree import ElementTree

    NdmIo = _ndm_io(path)
    # An AEM has no document type: a DOCTYPE could declare entities that expand or read other files.
    doctype = re.search(r"<!(DOCTYPE|ENTITY)", text, re.IGNORECASE)
    if doctype:
        line = text.count("\n", 0, doctype.start()) + 1
        raise InputError(f"{path}: line {line}: <!{doctype.group(1).upper()} declaration; an AEM XML message has "
                         "none and spinsail does not expand entities: remove it")
    try:  # well-formedness first: the schema binding below tolerates some broken XML
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as exc:
        line, column = exc.position
        raise InputError(f"{path}: line {line}, column {column}: not well-formed XML ({str(exc).split(':')[0]}); "
                         "fix the message") from None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # xsdata warns per value it cannot convert: each is checked below
        try:
            message = NdmIo().from_string(text)
        except Exception as exc:  # ccsds-ndm and xsdata raise their own types for a bad message
            detail = " ".join(str(exc).split())[:200]
            raise InputError(f"{path}: not a valid CCSDS AEM XML message ({type(exc).__name__}: {detail}); "
                             "check it against the AEM schema") from None
    if type(message).__name__ != "Aem":
        raise InputError(f"{path}: a CCSDS {type(message).__name__.upper()} message, not an AEM; "
                         "give an attitude ephemeris message")
    version = str(message.version)
    if version not in VERSIONS:
        raise InputError(f"{path}: AEM version {version!r} is not one of {', '.join(VERSIONS)}")
    # The raw text of a state is its element as it stands in the message (white space collapsed).
    raw_states = [" ".join(ElementTree.tostring(e, encoding="unicode").split()) for e in root.iter("attitudeState")]
    segments = []
    for i, xseg in enumerate(message.body.segment, start=1):
        seg = Segment(number=i, where=f"segment {i}")
        for key in META_KEYS[version] - {"COMMENT"}:
            value = getattr(xseg.metadata, key.lower(), None)
            if value is not None:
                seg.meta[key] = str(getattr(value, "value", value))
        _check_segment(path, version, seg)
        kind = seg.meta.get("ATTITUDE_TYPE", "").upper()
        state_no = sum(len(s.epochs) for s in segments)
        for k, state in enumerate(xseg.data.attitude_state, start=1):
            where = f"{path}: {seg.where}, attitude state {k}"
            epoch, rates, quaternion = _xml_state(where, version, kind, state)
            seg.epochs.append(epoch)
            seg.rates_deg_s.append(rates)
            seg.reasons.append(quaternion_reason(quaternion) if quaternion is not None else None)
            seg.rows.append(state_no + k)
            seg.texts.append(raw_states[state_no + k - 1] if state_no + k - 1 < len(raw_states) else None)
        segments.append(seg)
    return version, segments


def _xml_state(where: str, version: str, kind: str, state
               ) -> tuple[str, tuple[float, float, float], tuple[float, ...] | None]:
    """(epoch, rates [deg/s], quaternion or None) of one XML attitude state of a segment type with rates."""
    if version == "2.0":
        block = state.quaternion_ang_vel if kind == "QUATERNION/ANGVEL" else state.euler_angle_ang_vel
        if block is None:
            raise InputError(f"{where}: no {kind} element in a {kind} segment")
        holder = block.ang_vel if kind == "QUATERNION/ANGVEL" else block
        comps = [holder.angvel_x, holder.angvel_y, holder.angvel_z]
    else:
        block = state.quaternion_euler_rate if kind == "QUATERNION/RATE" else state.euler_angle_rate
        if block is None or getattr(block, "rotation_rates", None) is None:
            raise InputError(f"{where}: no rotation rates in a {kind} segment")
        rr = block.rotation_rates
        by_axis = {str(getattr(c.rate, "value", c.rate)): c for c in (rr.rotation1, rr.rotation2, rr.rotation3)}
        comps = [by_axis.get(f"{axis}_RATE") for axis in "XYZ"]
        if any(c is None for c in comps):
            raise InputError(f"{where}: rotation rates must be X_RATE, Y_RATE and Z_RATE, found {', '.join(by_axis)}")
    rates = []
    for name, comp in zip("XYZ", comps):
        units = getattr(comp.units, "value", comp.units)
        if units not in (None, "deg/s"):
            raise InputError(f"{where}: rate {name} in {units!r}; the standard's unit is deg/s")
        value = comp.value
        if not isinstance(value, (int, float)):
            raise InputError(f"{where}: rate {name} {value!r} is not a number")
        rates.append(float(value))
    q = getattr(block, "quaternion", None) if kind.startswith("QUATERNION") else None
    quaternion = None
    if q is not None:
        parts = [getattr(q, name, None) for name in ("q1", "q2", "q3", "qc")]
        if not all(isinstance(v, (int, float)) for v in parts):
            raise InputError(f"{where}: quaternion {parts!r} is not four numbers")
        quaternion = tuple(float(v) for v in parts)
    return str(block.epoch), tuple(rates), quaternion


def quaternion_reason(q) -> str | None:
    """Why an attitude quaternion (four components, any order) is not one, or None if it is."""
    if not all(math.isfinite(v) for v in q):
        return f"non-finite quaternion ({', '.join(repr(float(v)) for v in q)})"
    norm = math.sqrt(sum(v * v for v in q))
    if norm == 0.0:
        return "zero quaternion (no attitude)"
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        return f"quaternion norm {norm:.6g}, not 1 within {QUATERNION_NORM_TOLERANCE:g}"
    return None


# ---- checks and time --------------------------------------------------------------------------------


def _check_segment(path: Path, version: str, seg: Segment) -> None:
    """Refuse a segment without body rates, naming it and why."""
    where = f"{path}: {seg.where}"
    kind = seg.meta.get("ATTITUDE_TYPE", "").upper()
    if kind not in DATA_VALUES[version]:
        raise InputError(f"{where}: ATTITUDE_TYPE {seg.meta.get('ATTITUDE_TYPE')!r} is not an AEM {version} data "
                         f"type ({', '.join(DATA_VALUES[version])})")
    if kind not in RATE_START:
        with_rates = [k for k in DATA_VALUES[version] if k in RATE_START]
        raise InputError(f"{where}: ATTITUDE_TYPE {kind} carries no angular velocity; spinsail needs body rates "
                         f"(AEM {version}: {' or '.join(with_rates)})")
    if version == "2.0":
        frame = seg.meta.get("ANGVEL_FRAME")
        if frame is None:
            raise InputError(f"{where}: no ANGVEL_FRAME, so the frame of the rates is unknown; add ANGVEL_FRAME")
    else:
        rate_frame = seg.meta.get("RATE_FRAME")
        if rate_frame not in ("REF_FRAME_A", "REF_FRAME_B"):
            raise InputError(f"{where}: RATE_FRAME {rate_frame!r}; give REF_FRAME_A or REF_FRAME_B, "
                             "the frame the rates are in")
        frame = seg.meta.get(rate_frame)
    if not BODY_FRAME.match(frame or ""):
        raise InputError(f"{where}: rates are in frame {frame!r}, not a spacecraft body frame (SC_BODY_n); "
                         "spinsail needs body rates")
    system = seg.meta.get("TIME_SYSTEM", "").upper()
    if system not in TIME_SYSTEMS:
        raise InputError(f"{where}: TIME_SYSTEM {seg.meta.get('TIME_SYSTEM')!r} is not read (no absolute epoch "
                         f"or no conversion); use one of {', '.join(TIME_SYSTEMS)}")


def _calendar(epoch: str) -> str:
    """A CCSDS epoch in calendar form: day-of-year YYYY-DDDThh:mm:ss becomes YYYY-MM-DDThh:mm:ss."""
    match = _DOY.match(epoch.strip())
    if match is None:
        return epoch.strip()
    year, doy, rest = int(match.group(1)), int(match.group(2)), match.group(3)
    day = date(year, 1, 1) + timedelta(days=doy - 1)
    if not 1 <= doy <= 366 or day.year != year:
        raise ValueError(epoch)
    return f"{day.isoformat()}T{rest}"


def _not_a_time(text: str, system: str) -> str:
    """Why the epoch ``text`` cannot be placed: beyond what a timestamp holds, or not a time at all."""
    try:
        calendar = _calendar(text).removesuffix("Z")
    except ValueError:
        calendar = text
    if timescales.iso_outside_range(calendar):
        return f"is outside {timescales.RANGE_TEXT}, the instants a UTC timestamp holds"
    return f"is not a valid {system} time (YYYY-MM-DDThh:mm:ss or YYYY-DDDThh:mm:ss)"


def _epochs_tai_ns(path: Path, seg: Segment) -> np.ndarray:
    """Each state's epoch on the TAI-like nanosecond count of ``ingest.timescales``.

    Every epoch must lie within the segment's START_TIME..STOP_TIME, as the standard
    requires; USEABLE_START_TIME/USEABLE_STOP_TIME are recorded, and states outside
    them are kept.
    """
    system = seg.meta["TIME_SYSTEM"].upper()
    bounds = []
    for key in ("START_TIME", "STOP_TIME"):
        tai, valid = _to_tai([seg.meta[key]], system)
        if not valid[0]:
            raise InputError(f"{path}: {seg.where}: {key} {seg.meta[key]!r} {_not_a_time(seg.meta[key], system)}")
        bounds.append(int(tai[0]))
    tai, valid = _to_tai(seg.epochs, system)
    if not valid.all():
        k = int(np.argmin(valid))
        raise InputError(f"{path}: {seg.where}, row {seg.rows[k]}: epoch {seg.epochs[k]!r} "
                         f"{_not_a_time(seg.epochs[k], system)}")
    back = np.flatnonzero(np.diff(tai) < 0)
    if back.size:
        k = int(back[0]) + 1
        raise InputError(f"{path}: {seg.where}, row {seg.rows[k]}: epoch {seg.epochs[k]!r} is before the previous "
                         f"state's {seg.epochs[k - 1]!r}; an AEM's epochs increase, and spinsail does not re-sort "
                         "them: fix the message's order")
    outside = np.flatnonzero((tai < bounds[0]) | (tai > bounds[1]))
    if outside.size:
        k = int(outside[0])
        raise InputError(f"{path}: {seg.where}, row {seg.rows[k]}: epoch {seg.epochs[k]!r} lies outside the "
                         f"segment's START_TIME..STOP_TIME ({seg.meta['START_TIME']} .. {seg.meta['STOP_TIME']})")
    return tai


def _segments_in_order(path: Path, segments: list[Segment], tai_parts: list[np.ndarray]) -> None:
    """Refuse a segment whose first state lies before the last state of the segment before it."""
    last = None  # (segment, tai) of the latest state so far
    for seg, tai in zip(segments, tai_parts):
        if not tai.size:
            continue
        if last is not None and tai[0] < last[1]:
            prev = last[0]
            raise InputError(f"{path}: {seg.where}, row {seg.rows[0]}: epoch {seg.epochs[0]!r} is before the last "
                             f"state of {prev.where} ({prev.epochs[-1]!r}); the states of an AEM go forward in time "
                             "and spinsail does not re-sort them: put the segments in order")
        last = (seg, tai[-1])


def _to_tai(epochs: list[str], system: str) -> tuple[np.ndarray, np.ndarray]:
    """CCSDS epochs (calendar or day-of-year) in ``system`` to (tai_ns, valid)."""
    texts = []
    for epoch in epochs:
        try:
            texts.append(_calendar(epoch).removesuffix("Z"))
        except ValueError:
            texts.append(None)
    if system == "UTC":
        tai, valid, _ = timescales.utc_texts_to_tai_ns(texts)
        return tai, valid
    return _scale_texts_to_tai_ns(texts, system)


def _scale_texts_to_tai_ns(texts: list[str], system: str) -> tuple[np.ndarray, np.ndarray]:
    """Calendar epochs in a uniform time scale to the TAI-like count (TAI calendar reading in ns)."""
    stamps = pd.to_datetime(pd.Series(texts, dtype=object), format="ISO8601", errors="coerce")
    if stamps.dt.tz is not None:
        stamps = stamps.dt.tz_convert("UTC").dt.tz_localize(None)
    stamps = timescales.stamps_ns(stamps)
    valid = ~stamps.isna().to_numpy()
    ns = np.where(valid, stamps.array.asi8, 0).astype(np.int64)
    if system == "TAI" or not valid.any():
        return ns, valid
    if system == "GPS":
        # GPS time runs a fixed 19 s behind TAI (GPS epoch 1980-01-06 UTC = TAI - 19 s), by definition.
        return ns + 19 * timescales.NS_PER_S, valid
    from astropy.time import Time

    good = np.flatnonzero(valid)
    with timescales.offline_astropy():
        times = Time(pd.Series(texts, dtype=object).iloc[good].tolist(), format="isot", scale=system.lower())
        tai = times.tai
        # The TAI reading relative to the input reading, to the nanosecond (two-part Julian dates).
        shift_s = ((tai.jd1 - times.jd1) + (tai.jd2 - times.jd2)) * 86_400.0
    ns[good] = ns[good] + np.round(shift_s * timescales.NS_PER_S).astype(np.int64)
    return ns, valid


def _tai_ns_to_utc_text(tai_ns: int) -> str:
    """ISO 8601 UTC text of an instant on the TAI-like count (POSIX time of the UTC reading)."""
    posix = tai_ns
    # TAI - UTC at the instant: one refinement step settles it (the offset changes by whole seconds).
    for _ in range(2):
        posix = tai_ns - int(timescales.tai_minus_utc_ns(np.array([posix]))[0])
    return timescales.format_posix_utc(posix)
