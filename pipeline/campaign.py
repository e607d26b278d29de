"""A validation campaign: one TOML file that says what to compare with what, for any spinning sail.

A campaign names the craft config, the telemetry sources, the events (with their
windows and, optionally, an MPM scenario of each), the published reference values,
the rule that assigns peaks to modes, and presets that trade fidelity for time. Its
schema, with every key and unit, is documented in ``docs/campaigns.md``; this module
parses and checks it strictly (an unknown key is refused with the nearest valid one).

Paths in a campaign are relative to the campaign file.
"""

from __future__ import annotations

import difflib
import math
import os
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from spinsail.core.errors import InputError
from spinsail.core.tomlfile import read_toml
from spinsail.pipeline import events as ev
from spinsail.pipeline import match as mt
from spinsail.pipeline import verdict as vd
from spinsail.pipeline import windows
from spinsail.sim.mpm.scenario import DEFAULT_SCENARIOS, Scenario, load_scenario, with_overrides

DETECT = "detect"
FIGURE_TITLE_DEFAULT = "{name}"


@dataclass(frozen=True)
class TelemetrySource:
    """Where an event's telemetry comes from: a raw file and its mapping, or a canonical Parquet."""

    name: str
    raw: Path | None = None
    mapping: Path | None = None
    canonical: Path | None = None


@dataclass(frozen=True)
class MpmSpec:
    """The MPM run of an event and the window of it that is analysed [s since the run's start]."""

    scenario: str
    window_start_s: float
    window_duration_s: float
    overrides: dict[str, Any] = field(default_factory=dict)
    plume: bool = True


@dataclass(frozen=True)
class EventSpec:
    """One event of a campaign."""

    name: str
    kind: str
    telemetry: str  # name of a TelemetrySource
    time: str | float  # ISO 8601 UTC, seconds since the telemetry epoch, or "detect"
    window_start_s: float  # after the event [s]
    window_duration_s: float  # [s]
    axis: str = "wx"
    table: str = ""  # file stem of the event's comparison table (default: the event's name)
    title: str = ""  # words for figures and the report (default: the event's name)
    max_gap_s: float = windows.DEFAULT_MAX_GAP_S
    max_missing: float = windows.DEFAULT_MAX_MISSING
    modal: bool = True  # matrix-pencil modes beside the FFT peaks of the telemetry
    mpm: MpmSpec | None = None
    references: tuple[mt.Reference, ...] = ()

    def as_event(self, t_s: float | None = None, utc: str | None = None) -> ev.Event:
        """The pipeline's event (time in s since the telemetry epoch or UTC)."""
        if t_s is None and utc is None:
            if isinstance(self.time, str):
                utc = self.time
            else:
                t_s = float(self.time)
        return ev.Event(self.name, self.kind, t_s, utc, self.window_start_s, self.window_duration_s, self.axis)


@dataclass(frozen=True)
class Matching:
    strategy: str = mt.DEFAULT_STRATEGY
    tolerance: float = mt.DEFAULT_TOLERANCE  # relative |f - B| / B [1]
    n_peaks: int = 3  # highest peaks per source in a table
    model_tolerance: float = vd.DEFAULT_MODEL_TOLERANCE  # relative |f_model - f_telemetry| / f_telemetry [1]


@dataclass(frozen=True)
class Campaign:
    path: Path
    name: str
    craft: Path
    scenarios: Path
    citation: str
    telemetry: dict[str, TelemetrySource]
    events: tuple[EventSpec, ...]
    matching: Matching
    fmm_table: tuple[tuple[str, tuple[str, str, str]], ...]  # published (I2/I1, (B0, B1, B2)) as printed
    fmm_table_citation: str
    preset: str
    presets: tuple[str, ...]

    def event(self, name: str) -> EventSpec:
        for e in self.events:
            if e.name == name:
                return e
        raise InputError(f"{self.path}: no event named {name!r}; events: {', '.join(e.name for e in self.events)}")


# ---- strict reading ------------------------------------------------------------------------------

def _suggest(key: str, allowed: set[str]) -> str:
    near = difflib.get_close_matches(key, sorted(allowed), n=1)
    return f" (did you mean {near[0]!r}?)" if near else f" (valid: {', '.join(sorted(allowed))})"


def _table(value: Any, where: str, allowed: set[str], required: set[str] = frozenset()) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise InputError(f"{where}: must be a table, not {type(value).__name__}")
    for key in value:
        if key not in allowed:
            raise InputError(f"{where}: unknown key {key!r}{_suggest(key, allowed)}")
    for key in sorted(required):
        if key not in value:
            raise InputError(f"{where}: missing key {key!r}")
    return value


def _text(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise InputError(f"{where}: must be a non-empty string")
    return value


def _number(value: Any, where: str, *, positive: bool = False, minimum: float | None = None,
            maximum: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where}: must be a finite number, not {value!r}")
    if positive and not value > 0:
        raise InputError(f"{where}: must be > 0, not {value!r}")
    if minimum is not None and value < minimum:
        raise InputError(f"{where}: must be >= {minimum:g}, not {value!r}")
    if maximum is not None and value > maximum:
        raise InputError(f"{where}: must be <= {maximum:g}, not {value!r}")
    return float(value)


def _integer(value: Any, where: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise InputError(f"{where}: must be a whole number >= {minimum}, not {value!r}")
    return value


def _flag(value: Any, where: str) -> bool:
    if not isinstance(value, bool):
        raise InputError(f"{where}: must be true or false, not {value!r}")
    return value


def _file(folder: Path, value: Any, where: str) -> Path:
    path = folder / _text(value, where)
    if not path.is_file():
        raise InputError(f"{where}: {path} is not a file; give a path relative to the campaign file")
    return path


CAMPAIGN_KEYS = {"name", "craft", "scenarios", "citation"}
TELEMETRY_KEYS = {"raw", "mapping", "canonical"}
EVENT_KEYS = {"name", "kind", "telemetry", "time", "window_start_s", "window_duration_s", "axis", "table", "title",
              "max_gap_s", "max_missing", "modal", "mpm", "reference"}
MPM_KEYS = {"scenario", "window_start_s", "window_duration_s", "overrides", "plume"}
REFERENCE_KEYS = {"source", "mode", "f_norm", "f_hz", "rank", "citation"}
MATCHING_KEYS = {"strategy", "tolerance", "n_peaks", "model_tolerance"}
FMM_TABLE_KEYS = {"citation", "rows"}
FMM_ROW_KEYS = {"i2_over_i1", "b0", "b1", "b2"}
PRESET_KEYS = {"description", "mpm", "event"}
PRESET_MPM_KEYS = {"overrides"}
PRESET_EVENT_KEYS = {"mpm"}
PRESET_EVENT_MPM_KEYS = {"window_start_s", "window_duration_s", "overrides"}
TOP_KEYS = {"campaign", "matching", "telemetry", "event", "fmm_table", "preset"}
REFERENCE_SOURCES = ("flight", "mpm", "fmm")
MODE_NAMES = ("B0", "B1", "B2")


def _scenario_keys(scenarios: Path) -> tuple[dict[str, Any], set[str]]:
    """The scenarios file's scenarios and the keys an override may set (the Scenario's fields)."""
    return read_toml(scenarios, "scenarios"), {f.name for f in fields(Scenario)} - {"name"}


def _overrides(value: Any, where: str, allowed: set[str]) -> dict[str, Any]:
    table = _table(value, where, allowed)
    for k, v in table.items():
        if isinstance(v, (dict, list)):
            raise InputError(f"{where}.{k}: must be a single value")
    return dict(table)


def _reference(value: Any, where: str, citation: str) -> mt.Reference:
    r = _table(value, where, REFERENCE_KEYS, {"source", "mode", "f_norm"})
    source = r["source"]
    if source not in REFERENCE_SOURCES:
        raise InputError(f"{where}.source: {source!r} is not one of {', '.join(REFERENCE_SOURCES)}")
    mode = r["mode"]
    if mode not in MODE_NAMES:
        raise InputError(f"{where}.mode: {mode!r} is not one of {', '.join(MODE_NAMES)}")
    f_hz = _number(r["f_hz"], f"{where}.f_hz", positive=True) if "f_hz" in r else None
    rank = _integer(r["rank"], f"{where}.rank") if "rank" in r else None
    return mt.Reference(source, mode, _number(r["f_norm"], f"{where}.f_norm", positive=True), f_hz, rank,
                        _text(r.get("citation", citation), f"{where}.citation") if r.get("citation", citation)
                        else "")


def load_campaign(path: str | os.PathLike, preset: str | None = None) -> Campaign:
    """Read and check a campaign file; with ``preset``, apply that preset's overrides."""
    path = Path(path)
    doc = read_toml(path, "campaign")
    where = str(path)
    folder = path.parent
    _table(doc, where, TOP_KEYS, {"campaign", "telemetry", "event"})
    head = _table(doc["campaign"], f"{where}: [campaign]", CAMPAIGN_KEYS, {"name", "craft"})
    name = _text(head["name"], f"{where}: campaign.name")
    craft = _file(folder, head["craft"], f"{where}: campaign.craft")
    scenarios = _file(folder, head["scenarios"], f"{where}: campaign.scenarios") if "scenarios" in head \
        else DEFAULT_SCENARIOS
    citation = _text(head["citation"], f"{where}: campaign.citation") if "citation" in head else ""

    m = _table(doc.get("matching", {}), f"{where}: [matching]", MATCHING_KEYS)
    strategy = m.get("strategy", mt.DEFAULT_STRATEGY)
    if strategy not in mt.STRATEGIES:
        raise InputError(f"{where}: matching.strategy {strategy!r} is not one of {', '.join(mt.STRATEGIES)}")
    matching = Matching(strategy,
                        _number(m.get("tolerance", mt.DEFAULT_TOLERANCE), f"{where}: matching.tolerance",
                                positive=True, maximum=0.5),
                        _integer(m.get("n_peaks", 3), f"{where}: matching.n_peaks"),
                        _number(m.get("model_tolerance", vd.DEFAULT_MODEL_TOLERANCE),
                                f"{where}: matching.model_tolerance", positive=True, maximum=0.5))

    sources: dict[str, TelemetrySource] = {}
    tel = _table(doc["telemetry"], f"{where}: [telemetry]", set(doc["telemetry"]) if isinstance(
        doc["telemetry"], dict) else set())
    if not tel:
        raise InputError(f"{where}: [telemetry] names no source; add [telemetry.NAME] with raw + mapping")
    for sname, spec in tel.items():
        at = f"{where}: telemetry.{sname}"
        s = _table(spec, at, TELEMETRY_KEYS)
        if "canonical" in s:
            if "raw" in s or "mapping" in s:
                raise InputError(f"{at}: give either canonical or raw + mapping, not both")
            sources[sname] = TelemetrySource(sname, canonical=_file(folder, s["canonical"], f"{at}.canonical"))
        elif "raw" in s and "mapping" in s:
            sources[sname] = TelemetrySource(sname, raw=_file(folder, s["raw"], f"{at}.raw"),
                                             mapping=_file(folder, s["mapping"], f"{at}.mapping"))
        else:
            raise InputError(f"{at}: give raw and mapping (a raw file and its ingest mapping), or canonical")

    scenario_doc, override_keys = _scenario_keys(scenarios)
    entries = doc["event"]
    if not isinstance(entries, list) or not entries:
        raise InputError(f"{where}: no [[event]] tables; a campaign needs at least one event")
    events: list[EventSpec] = []
    for i, e in enumerate(entries, start=1):
        at = f"{where}: event {i}"
        e = _table(e, at, EVENT_KEYS, {"name", "telemetry"})
        ename = _text(e["name"], f"{at}.name")
        at = f"{where}: event {ename!r}"
        if any(x.name == ename for x in events):
            raise InputError(f"{at}: the name appears twice; event names must be unique")
        kind = e.get("kind", "other")
        if kind not in ev.KINDS:
            raise InputError(f"{at}.kind: {kind!r} is not one of {', '.join(ev.KINDS)}")
        if e["telemetry"] not in sources:
            raise InputError(f"{at}.telemetry: no telemetry source {e['telemetry']!r}; "
                             f"sources: {', '.join(sources)}")
        if "time" not in e:
            raise InputError(f'{at}: missing key \'time\': give a UTC time, seconds since the telemetry epoch, '
                             f'or "detect"')
        time = e["time"]
        if isinstance(time, str):
            if time != DETECT:
                ev.parse_utc(time, f"{at}.time")
        else:
            time = _number(time, f"{at}.time")
        axis = e.get("axis", "wx")
        if axis not in ev.AXES:
            raise InputError(f"{at}.axis: {axis!r} is not one of {', '.join(ev.AXES)}")
        mpm = None
        if "mpm" in e:
            mp = _table(e["mpm"], f"{at}.mpm", MPM_KEYS, {"scenario", "window_start_s", "window_duration_s"})
            scen = _text(mp["scenario"], f"{at}.mpm.scenario")
            if scen not in (scenario_doc.get("scenario") or {}):
                known = ", ".join(scenario_doc.get("scenario") or {}) or "none"
                raise InputError(f"{at}.mpm.scenario: {scen!r} is not a scenario of {scenarios} (known: {known})")
            mpm = MpmSpec(scen, _number(mp["window_start_s"], f"{at}.mpm.window_start_s", minimum=0.0),
                          _number(mp["window_duration_s"], f"{at}.mpm.window_duration_s", positive=True),
                          _overrides(mp.get("overrides", {}), f"{at}.mpm.overrides", override_keys),
                          _flag(mp.get("plume", True), f"{at}.mpm.plume"))
        refs = e.get("reference", [])
        if not isinstance(refs, list):
            raise InputError(f"{at}.reference: must be an array of tables ([[event.reference]])")
        references = tuple(_reference(r, f"{at}.reference[{k}]", citation) for k, r in enumerate(refs, start=1))
        events.append(EventSpec(
            name=ename, kind=kind, telemetry=e["telemetry"], time=time,
            window_start_s=_number(e.get("window_start_s", ev.DEFAULT_WINDOW_OFFSET_S), f"{at}.window_start_s"),
            window_duration_s=_number(e.get("window_duration_s", ev.DEFAULT_WINDOW_DURATION_S),
                                      f"{at}.window_duration_s", positive=True),
            axis=axis, table=_text(e.get("table", ename), f"{at}.table"),
            title=_text(e.get("title", ename), f"{at}.title"),
            max_gap_s=_number(e.get("max_gap_s", windows.DEFAULT_MAX_GAP_S), f"{at}.max_gap_s", positive=True),
            max_missing=_number(e.get("max_missing", windows.DEFAULT_MAX_MISSING), f"{at}.max_missing",
                                minimum=0.0, maximum=1.0),
            modal=_flag(e.get("modal", True), f"{at}.modal"), mpm=mpm, references=references))
    tables = [x.table for x in events]
    if len(set(tables)) != len(tables):
        raise InputError(f"{where}: two events write the same table; give each a distinct 'table'")

    fmm_rows: tuple = ()
    fmm_citation = citation
    if "fmm_table" in doc:
        ft = _table(doc["fmm_table"], f"{where}: [fmm_table]", FMM_TABLE_KEYS, {"rows"})
        fmm_citation = _text(ft.get("citation", citation or "published"), f"{where}: fmm_table.citation")
        rows = ft["rows"]
        if not isinstance(rows, list) or len(rows) < 2:
            raise InputError(f"{where}: fmm_table.rows: give at least two rows {{i2_over_i1, b0, b1, b2}}")
        parsed = []
        for k, r in enumerate(rows, start=1):
            at = f"{where}: fmm_table.rows[{k}]"
            r = _table(r, at, FMM_ROW_KEYS, FMM_ROW_KEYS)
            for key in FMM_ROW_KEYS:  # strings, so that the printed digits are kept
                text = _text(r[key], f"{at}.{key}")
                try:
                    float(text)
                except ValueError:
                    raise InputError(f"{at}.{key}: {text!r} is not a number written as a string") from None
            parsed.append((r["i2_over_i1"], (r["b0"], r["b1"], r["b2"])))
        fmm_rows = tuple(parsed)

    presets_doc = _table(doc.get("preset", {}), f"{where}: [preset]", set(doc.get("preset", {}) or {}))
    campaign = Campaign(path, name, craft, scenarios, citation, sources, tuple(events), matching, fmm_rows,
                        fmm_citation, preset or "", tuple(presets_doc))
    if preset is None:
        return campaign
    if preset not in presets_doc:
        raise InputError(f"{where}: no preset {preset!r}; presets: {', '.join(presets_doc) or 'none'}")
    return _apply_preset(campaign, presets_doc[preset], f"{where}: preset.{preset}", override_keys)


def _apply_preset(c: Campaign, p: Any, where: str, override_keys: set[str]) -> Campaign:
    p = _table(p, where, PRESET_KEYS)
    common = _overrides(_table(p.get("mpm", {}), f"{where}.mpm", PRESET_MPM_KEYS).get("overrides", {}),
                        f"{where}.mpm.overrides", override_keys)
    per_event = _table(p.get("event", {}), f"{where}.event", {e.name for e in c.events})
    events = []
    for e in c.events:
        if e.mpm is None:
            if e.name in per_event:
                raise InputError(f"{where}.event.{e.name}: the event has no MPM run to override")
            events.append(e)
            continue
        at = f"{where}.event.{e.name}"
        pe = _table(per_event.get(e.name, {}), at, PRESET_EVENT_KEYS)
        pm = _table(pe.get("mpm", {}), f"{at}.mpm", PRESET_EVENT_MPM_KEYS)
        mpm = replace(
            e.mpm,
            window_start_s=_number(pm.get("window_start_s", e.mpm.window_start_s), f"{at}.mpm.window_start_s",
                                   minimum=0.0),
            window_duration_s=_number(pm.get("window_duration_s", e.mpm.window_duration_s),
                                      f"{at}.mpm.window_duration_s", positive=True),
            overrides={**e.mpm.overrides, **common,
                       **_overrides(pm.get("overrides", {}), f"{at}.mpm.overrides", override_keys)})
        events.append(replace(e, mpm=mpm))
    return replace(c, events=tuple(events))


def scenario_of(c: Campaign, e: EventSpec):
    """The MPM scenario of an event with the campaign's overrides applied (bad overrides: exit 2)."""
    base = load_scenario(e.mpm.scenario, c.scenarios)
    try:
        return with_overrides(base, **e.mpm.overrides)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{c.path}: event {e.name!r}: MPM overrides {e.mpm.overrides}: {exc}") from None
