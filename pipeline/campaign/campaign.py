"""A validation campaign: one TOML file that says what to compare with what, for any spinning sail.

A campaign names the craft config, the telemetry sources, the events (with their
windows and, optionally, an MPM scenario of each), the published reference values,
the rule that assigns peaks to modes, and presets that trade fidelity for time. Its
schema, with every key and unit, is documented in ``docs/campaigns.md``; this module
parses and checks it strictly (an unknown key is refused with the nearest valid one).

Paths in a campaign are relative to the campaign file.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from spinsail.core import arguments
from spinsail.core.errors import InputError
from spinsail.core.inputs import input_file
from spinsail.core.schemas import FIGURE_RATE_UNITS
from spinsail.core.tomlfile import read_toml
from spinsail.core.tomltable import Table, unknown_key
from spinsail.pipeline.analysis import windows
from spinsail.pipeline.analysis.events import (AXES, DEFAULT_WINDOW_DURATION_S, DEFAULT_WINDOW_OFFSET_S, KINDS,
                                               MAX_EVENTS, Event, parse_utc)
from spinsail.pipeline.campaign.ensemble import EnsembleSpec
from spinsail.pipeline.compare import match
from spinsail.pipeline.compare.track import MAX_DAMPING_WINDOWS
from spinsail.pipeline.compare import verdict
from spinsail.sim import fmm
from spinsail.sim.mpm.scenario import (DEFAULT_SCENARIOS, MAX_ASYMMETRY_REL, MAX_TRANSVERSE_RATE_RAD_S, Scenario,
                                       load_scenario, with_overrides)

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
    ensemble: EnsembleSpec = EnsembleSpec()  # members and their perturbations (member 0: at the real stiffness)
    # Where each value was given: key (window_start_s, an override's scenario key, ...) -> its dotted
    # key in the campaign file (``event[0].mpm.window_start_s``, ``preset.ci.mpm.overrides.resolution``).
    origins: dict[str, str] = field(default_factory=dict)

    def origin(self, key: str) -> str:
        """The dotted campaign key that gave ``key`` (a window key, an override or an ensemble key)."""
        return self.origins.get(key, key)


@dataclass(frozen=True)
class CampaignEvent:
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
    references: tuple[match.Reference, ...] = ()
    # Lines the event's spectra are expected to show besides the FMM's modes ([[event.expected_line]]).
    expected_lines: tuple[fmm.Mode, ...] = ()
    where: str = "event"  # its dotted key in the campaign file (``event[2]``), for errors

    def key(self, name: str) -> str:
        """The dotted campaign key of this event's ``name`` (``event[2].window_start_s``)."""
        return f"{self.where}.{name}"

    def line_values(self) -> dict[str, float]:
        """The expected lines as a mode name -> f / f_spin mapping, in the campaign's order."""
        return {line.name: line.f_norm for line in self.expected_lines}

    def as_event(self, t_s: float | None = None, utc: str | None = None) -> Event:
        """The pipeline's event (time in s since the telemetry epoch or UTC)."""
        if t_s is None and utc is None:
            if isinstance(self.time, str):
                utc = self.time
            else:
                t_s = float(self.time)
        return Event(self.name, self.kind, t_s, utc, self.window_start_s, self.window_duration_s, self.axis)


@dataclass(frozen=True)
class Matching:
    strategy: str = match.DEFAULT_STRATEGY
    tolerance: float = match.DEFAULT_TOLERANCE  # relative |f - B| / B [1]
    n_peaks: int = 3  # highest peaks per source in a table
    model_tolerance: float = verdict.DEFAULT_MODEL_TOLERANCE  # relative |f_model - f_telemetry| / f_telemetry [1]

    def __post_init__(self) -> None:
        arguments.choice("strategy", self.strategy, match.STRATEGIES)
        arguments.fraction("tolerance", self.tolerance, open=True)
        arguments.integer("n_peaks", self.n_peaks, min=1, max=arguments.MAX_COUNT)
        arguments.fraction("model_tolerance", self.model_tolerance, open=True)


@dataclass(frozen=True)
class TrackSpec:
    """The ``[track]`` section: which telemetry sources are tracked through their whole record, and how.

    ``telemetry``: the source names (default every source); the other fields are those of
    :class:`spinsail.pipeline.compare.track.TrackParams` (None: its default).
    """

    telemetry: tuple[str, ...]
    window_s: float | None = None
    hop_s: float | None = None
    k_sigma: float | None = None
    m_windows: int | None = None
    damping_windows: int | None = None

    def params(self) -> dict[str, Any]:
        """The keywords of TrackParams this section sets."""
        return {k: v for k, v in (("window_s", self.window_s), ("hop_s", self.hop_s), ("k_sigma", self.k_sigma),
                                  ("m_windows", self.m_windows), ("damping_windows", self.damping_windows))
                if v is not None}


@dataclass(frozen=True)
class Campaign:
    path: Path
    name: str
    craft: Path
    scenarios: Path
    citation: str
    telemetry: dict[str, TelemetrySource]
    events: tuple[CampaignEvent, ...]
    matching: Matching
    fmm_table: tuple[tuple[str, tuple[str, ...]], ...]  # published (I2/I1, (one value per FMM mode)) as printed
    fmm_table_citation: str
    preset: str
    presets: tuple[str, ...]
    track: TrackSpec | None = None  # [track]: None, no tracking
    figure_rate_unit: str = FIGURE_RATE_UNITS[0]  # the unit of rates and their spectra in the figures

    def event(self, name: str) -> CampaignEvent:
        for e in self.events:
            if e.name == name:
                return e
        raise InputError(f"{self.path}: no event named {name!r}; events: {', '.join(e.name for e in self.events)}")


# ---- strict reading (spinsail.core.tomltable: the one validator of every TOML input) ---------------

CAMPAIGN_KEYS = ("name", "craft", "scenarios", "citation", "figure_rate_unit")
TELEMETRY_KEYS = ("raw", "mapping", "canonical")
EVENT_KEYS = ("name", "kind", "telemetry", "time", "window_start_s", "window_duration_s", "axis", "table", "title",
              "max_gap_s", "max_missing", "modal", "mpm", "reference", "expected_line")
MPM_KEYS = ("scenario", "window_start_s", "window_duration_s", "overrides", "plume", "members",
            "perturbation_rate_rad_s", "perturbation_deflection_rad", "perturbation_asymmetry_rel", "seed",
            "member0_real_stiffness")
REFERENCE_KEYS = ("source", "mode", "f_norm", "f_hz", "rank", "citation")
LINE_KEYS = ("name", "f_norm")
MATCHING_KEYS = ("strategy", "tolerance", "n_peaks", "model_tolerance")
FMM_MODE_KEYS = tuple(name.lower() for name in fmm.MODE_NAMES)  # a row's key of each FMM mode: b0, b1, b2
FMM_ROW_KEYS = ("i2_over_i1", *FMM_MODE_KEYS)
# Most rows of a published FMM table (docs/errors.md, input limits): the paper's Table 2 has a
# dozen; the fit's cost grows with the rows, and beyond this it would run for minutes.
MAX_FMM_ROWS = 1000
# Most published values of one event: three sources times three modes, with room for more ranks.
MAX_REFERENCES = 100
# Most expected lines of one event: a handful in practice, each one more mode to match against.
MAX_LINES = 100
# Range of f / f_spin of an expected line or a published value: the top is well beyond any body or
# sail line of a spinning craft, the bottom below the resolution of the spectrum of any window of a
# few hundred spins.
MAX_LINE_F_NORM = 1000.0
MIN_F_NORM = 1e-3
# Range of a published value's frequency [Hz]: a period of twelve days to a kHz, beyond any gyro's rate.
MIN_F_HZ = 1e-6
MAX_F_HZ = 1e3
# The range of a span or time of a campaign [s]: the API's bounds on any span (spinsail.core.arguments).
MIN_SPAN_S = arguments.SMALLEST_POSITIVE
MAX_SPAN_S = arguments.LARGEST
TOP_KEYS = ("campaign", "matching", "telemetry", "event", "fmm_table", "preset", "track")
TRACK_KEYS = ("telemetry", "window_s", "hop_s", "k_sigma", "m_windows", "damping_windows")
REFERENCE_SOURCES = match.REFERENCE_SOURCES
OVERRIDE_KEYS = tuple(f.name for f in fields(Scenario) if f.name != "name")


def _file(t: Table, name: str, folder: Path, kind: str) -> Path:
    """The input file at key ``name`` (relative to the campaign's folder): a regular file within
    the size limit of ``kind`` (:func:`spinsail.core.inputs.input_file`)."""
    path = folder / t.string(name, nonempty=True)
    try:
        return input_file(path, kind)
    except InputError as exc:
        raise t.fail(name, f"{exc} (paths are relative to the campaign file)") from None


def _overrides(t: Table) -> dict[str, Any]:
    """Scenario keys to change: each must be a key of the Scenario and a single value."""
    out = {}
    for name in list(t.data):
        if name not in OVERRIDE_KEYS:
            raise unknown_key(t.source, t.key(name), name, OVERRIDE_KEYS)
        value = t.raw(name)
        if isinstance(value, (dict, list)):
            raise t.fail(name, "must be a single value")
        out[name] = value
    return out


def _ensemble(t: Table, default: EnsembleSpec = EnsembleSpec()) -> EnsembleSpec:
    spec = EnsembleSpec(t.integer("members", default.members, minimum=1, maximum=1000),
                        t.number("perturbation_rate_rad_s", default.rate_rad_s, nonneg=True,
                                 max=MAX_TRANSVERSE_RATE_RAD_S),
                        t.number("perturbation_deflection_rad", default.deflection_rad, nonneg=True, max=0.1),
                        t.integer("seed", default.seed, minimum=0),
                        t.number("perturbation_asymmetry_rel", default.asymmetry_rel, nonneg=True,
                                 max=MAX_ASYMMETRY_REL),
                        t.boolean("member0_real_stiffness", default.real_stiffness))
    if spec.members > 1 and not spec.perturbed:
        raise t.fail("members", f"{spec.members} members but no perturbation; give perturbation_rate_rad_s, "
                                "perturbation_deflection_rad and/or perturbation_asymmetry_rel (1 sigma)")
    return spec


def _f_norm(t: Table, name: str) -> float:
    """A normalised frequency f / f_spin [1] of a published value or an expected line, within its range."""
    return t.number(name, min=MIN_F_NORM, max=MAX_LINE_F_NORM)


def _reference(t: Table, citation: str, modes: tuple[str, ...]) -> match.Reference:
    ref = match.Reference(t.string("source", choices=REFERENCE_SOURCES), t.string("mode", choices=modes),
                       _f_norm(t, "f_norm"), t.number("f_hz", None, min=MIN_F_HZ, max=MAX_F_HZ),
                       t.integer("rank", None, minimum=1, maximum=arguments.MAX_COUNT), t.text("citation", citation))
    t.done(REFERENCE_KEYS)
    return ref


def _expected_lines(t: Table) -> tuple[fmm.Mode, ...]:
    """An event's ``[[event.expected_line]]`` tables: each a name that is not taken and its f / f_spin."""
    lines: list[fmm.Mode] = []
    taken = {*fmm.MODE_NAMES, match.UNMATCHED}
    for lt in t.tables("expected_line", maximum=MAX_LINES):
        name = lt.name("name")
        if name in taken:
            what = "the FMM names its modes so" if name in fmm.MODE_NAMES else "it is taken"
            raise lt.fail("name", f"{name!r}: {what}; give the line a name of its own "
                                  f"(not {', '.join(sorted(taken))}, nor another line's)")
        lines.append(fmm.Mode(name, _f_norm(lt, "f_norm")))
        lt.done(LINE_KEYS)
        taken.add(name)
    return tuple(lines)


def _event(t: Table, sources: dict[str, TelemetrySource], scenarios: dict[str, Any], citation: str) -> CampaignEvent:
    name = t.name("name")
    kind = t.string("kind", "other", choices=KINDS)
    telemetry = t.string("telemetry", choices=list(sources))
    if not t.has("time"):
        raise t.fail("time", 'missing: give a UTC time, seconds since the telemetry epoch, or "detect"')
    time = t.raw("time")
    if isinstance(time, str):
        if time != DETECT:
            parse_utc(time, f"{t.source}: {t.key('time')}")
    else:
        time = t.number("time", min=-MAX_SPAN_S, max=MAX_SPAN_S)
    mpm = None
    if t.has("mpm"):
        m = t.table("mpm")
        scenario = m.string("scenario", choices=list(scenarios))
        overrides = _overrides(m.table("overrides", {}))
        origins = {key: m.key(key) for key in MPM_KEYS} | {key: m.key(f"overrides.{key}") for key in overrides}
        mpm = MpmSpec(scenario, m.number("window_start_s", nonneg=True, max=MAX_SPAN_S),
                      m.number("window_duration_s", min=MIN_SPAN_S, max=MAX_SPAN_S), overrides,
                      m.boolean("plume", True), _ensemble(m), origins)
        m.done(MPM_KEYS)
    lines = _expected_lines(t)
    modes = fmm.MODE_NAMES + tuple(line.name for line in lines)
    refs = tuple(_reference(r, citation, modes) for r in t.tables("reference", maximum=MAX_REFERENCES))
    spec = CampaignEvent(
        name=name, kind=kind, telemetry=telemetry, time=time,
        window_start_s=t.number("window_start_s", DEFAULT_WINDOW_OFFSET_S, min=-MAX_SPAN_S, max=MAX_SPAN_S),
        window_duration_s=t.number("window_duration_s", DEFAULT_WINDOW_DURATION_S, min=MIN_SPAN_S, max=MAX_SPAN_S),
        axis=t.string("axis", "wx", choices=AXES), table=t.name("table", name),
        title=t.text("title", name, nonempty=True),
        max_gap_s=t.number("max_gap_s", windows.DEFAULT_MAX_GAP_S, min=MIN_SPAN_S, max=MAX_SPAN_S),
        max_missing=t.number("max_missing", windows.DEFAULT_MAX_MISSING, min=0.0, max=1.0),
        modal=t.boolean("modal", True), mpm=mpm, references=refs, expected_lines=lines, where=t.where)
    t.done(EVENT_KEYS)
    return spec


def _track(t: Table, sources: dict[str, TelemetrySource]) -> TrackSpec:
    names = t.raw("telemetry", list(sources))
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise t.fail("telemetry", f"give a list of telemetry source names, e.g. {list(sources)!r}")
    for n in names:
        if n not in sources:
            raise t.fail("telemetry", f"{n!r} is not a [telemetry.NAME]; sources: {', '.join(sources)}")
    spec = TrackSpec(tuple(dict.fromkeys(names)), t.number("window_s", None, positive=True),
                     t.number("hop_s", None, positive=True), t.number("k_sigma", None, positive=True),
                     t.integer("m_windows", None, minimum=1, maximum=1000),
                     t.integer("damping_windows", None, minimum=1, maximum=MAX_DAMPING_WINDOWS))
    t.done(TRACK_KEYS)
    return spec


def load_campaign(path: str | os.PathLike, preset: str | None = None) -> Campaign:
    """Read and check a campaign file; with ``preset``, apply that preset's overrides.

    Parameters
    ----------
    path : str or os.PathLike
        The campaign TOML (docs/campaigns.md): the craft, the telemetry sources, the events
        with their windows [s], the matching rule, the published values.
    preset : str, optional
        A ``[preset.NAME]`` of the file (IKAROS: ``"full"`` or ``"ci"``).

    Returns
    -------
    Campaign
        The checked campaign: ``name``, ``craft`` (path), ``telemetry`` (name -> source),
        ``events`` (windows in s), ``matching`` (``tolerance`` [1, relative]), ``preset``.

    Raises
    ------
    spinsail.InputError
        An unknown key, a missing file it names, a value of the wrong type or range.

    Examples
    --------
    >>> import spinsail
    >>> campaign = spinsail.load_campaign("data/ikaros/campaign.toml", preset="ci")
    >>> campaign.name, [e.name for e in campaign.events], campaign.preset
    ('IKAROS', ['deployment', 'reorientation'], 'ci')
    >>> campaign.matching.strategy, campaign.matching.tolerance
    ('nearest', 0.08)
    """
    return load_campaign_variants(path, preset)[0]


def load_campaign_variants(path: str | os.PathLike, preset: str | None = None) -> tuple[Campaign, list[Campaign]]:
    """(the campaign with ``preset`` applied, [the campaign as written, then with each of its presets]),
    from one reading of the file: what a run checks whole (every preset, chosen or not)."""
    path = arguments.path("path", path)
    arguments.optional(arguments.text, "preset", preset)
    folder = path.parent
    top = Table(read_toml(path, "campaign"), "", str(path))
    head = top.table("campaign")
    name = head.text("name", nonempty=True)
    craft = _file(head, "craft", folder, "config")
    scenarios = _file(head, "scenarios", folder, "scenarios") if head.has("scenarios") else DEFAULT_SCENARIOS
    citation = head.text("citation", "")
    rate_unit = head.string("figure_rate_unit", FIGURE_RATE_UNITS[0], choices=FIGURE_RATE_UNITS)
    head.done(CAMPAIGN_KEYS)

    m = top.table("matching", {})
    matching = Matching(m.string("strategy", match.DEFAULT_STRATEGY, choices=match.STRATEGIES),
                        m.number("tolerance", match.DEFAULT_TOLERANCE, positive=True, max=0.5),
                        m.integer("n_peaks", 3, minimum=1, maximum=100),
                        m.number("model_tolerance", verdict.DEFAULT_MODEL_TOLERANCE, positive=True, max=0.5))
    m.done(MATCHING_KEYS)

    tel = top.table("telemetry")
    sources: dict[str, TelemetrySource] = {}
    for sname in tel.names(checked=True):
        s = Table(tel.data[sname], tel.key(sname), tel.source)
        if s.has("canonical"):
            if s.has("raw") or s.has("mapping"):
                raise s.fail("canonical", "give either canonical or raw + mapping, not both")
            sources[sname] = TelemetrySource(sname, canonical=_file(s, "canonical", folder, "product"))
        elif s.has("raw") and s.has("mapping"):
            sources[sname] = TelemetrySource(sname, raw=_file(s, "raw", folder, "telemetry"),
                                             mapping=_file(s, "mapping", folder, "mapping"))
        else:
            raise s.fail("raw", "give raw and mapping (a raw file and its ingest mapping), or canonical")
        s.done(TELEMETRY_KEYS)
    if not sources:
        raise top.fail("telemetry", "names no source; add [telemetry.NAME] with raw + mapping")

    scenario_doc = (read_toml(scenarios, "scenarios").get("scenario") or {})
    entries = top.tables("event", maximum=MAX_EVENTS)
    if not entries:
        raise top.fail("event", "no [[event]] tables; a campaign needs at least one event")
    events: list[CampaignEvent] = []
    names: set[str] = set()
    table_names: set[str] = set()
    for t in entries:
        e = _event(t, sources, scenario_doc, citation)
        if e.name in names:
            raise t.fail("name", f"{e.name!r} appears twice; event names must be unique")
        if e.table in table_names:
            raise t.fail("table", f"{e.table!r}: another event writes that table; give each a distinct 'table'")
        names.add(e.name)
        table_names.add(e.table)
        events.append(e)

    fmm_rows: tuple = ()
    fmm_citation = citation
    if top.has("fmm_table"):
        ft = top.table("fmm_table")
        fmm_citation = ft.text("citation", citation or "published", nonempty=True)
        rows = ft.tables("rows", maximum=MAX_FMM_ROWS)
        if len(rows) < 2:
            raise ft.fail("rows", f"give at least two rows {{{', '.join(FMM_ROW_KEYS)}}}")
        parsed = []
        for r in rows:
            values = {k: r.string(k, nonempty=True) for k in FMM_ROW_KEYS}  # strings keep the printed digits
            for k, text in values.items():
                try:
                    value = float(text)
                except ValueError:
                    raise r.fail(k, f"{text!r} is not a number written as a string") from None
                low, high = (0.0, 1.0) if k == "i2_over_i1" else (MIN_F_NORM, MAX_LINE_F_NORM)  # I2/I1 <= 1
                if not low < value <= high:  # NaN fails it too
                    raise r.fail(k, f"{text!r} is outside {low:g} < x <= {high:g}; give the published value "
                                    "as printed")
            r.done(FMM_ROW_KEYS)
            parsed.append((values["i2_over_i1"], tuple(values[k] for k in FMM_MODE_KEYS)))
        ft.done(("citation", "rows"))
        fmm_rows = tuple(parsed)

    track = _track(top.table("track"), sources) if top.has("track") else None
    presets = top.table("preset", {})
    preset_names = tuple(presets.names(checked=True))
    top.done(TOP_KEYS)
    campaign = Campaign(path, name, craft, scenarios, citation, sources, tuple(events), matching, fmm_rows,
                        fmm_citation, preset or "", preset_names, track, rate_unit)
    # Every preset is checked, chosen or not: a broken one must not wait for the day it is chosen.
    applied = {name: _apply_preset(campaign, presets.table(name)) for name in preset_names}
    if preset is not None and preset not in preset_names:
        raise top.fail("preset", f"no preset {preset!r}; presets: {', '.join(preset_names) or 'none'}")
    return (campaign if preset is None else applied[preset]), [campaign, *applied.values()]


def _apply_preset(c: Campaign, p: Table) -> Campaign:
    p.text("description", "")
    pmpm = p.table("mpm", {})
    common = _overrides(pmpm.table("overrides", {}))
    common_origins = {key: pmpm.key(f"overrides.{key}") for key in common}
    if pmpm.has("members"):
        common_origins["members"] = pmpm.key("members")
    common_members = pmpm.integer("members", None, minimum=1, maximum=1000)
    pmpm.done(("overrides", "members"))
    per_event = p.table("event", {})
    event_names = {e.name for e in c.events}
    for name in per_event.data:
        if name not in event_names:
            raise unknown_key(per_event.source, per_event.key(name), name, [e.name for e in c.events])
    events = []
    for e in c.events:
        if not per_event.has(e.name):
            pe = None
        else:
            pe = per_event.table(e.name)
        if e.mpm is None:
            if pe is not None:
                raise pe.fail("mpm", f"the event {e.name!r} has no MPM run to override")
            events.append(e)
            continue
        pm = pe.table("mpm", {}) if pe is not None else Table({}, p.key(f"event.{e.name}.mpm"), p.source)
        members = pm.integer("members", common_members, minimum=1, maximum=1000)
        ensemble = e.mpm.ensemble if members is None else replace(e.mpm.ensemble, members=members)
        if ensemble.members > 1 and not ensemble.perturbed:
            raise (pm if pm.has("members") else pmpm).fail(
                "members", f"{ensemble.members} members but the event's MPM run ({e.mpm.origin('scenario')}) "
                           "states no perturbation; give it perturbation_rate_rad_s, perturbation_deflection_rad "
                           "and/or perturbation_asymmetry_rel, or fewer members")
        own = _overrides(pm.table("overrides", {}))
        origins = {**e.mpm.origins, **common_origins, **{key: pm.key(f"overrides.{key}") for key in own}}
        origins |= {key: pm.key(key) for key in ("window_start_s", "window_duration_s", "members") if pm.has(key)}
        mpm = replace(e.mpm, ensemble=ensemble,
                      window_start_s=pm.number("window_start_s", e.mpm.window_start_s, nonneg=True, max=MAX_SPAN_S),
                      window_duration_s=pm.number("window_duration_s", e.mpm.window_duration_s, min=MIN_SPAN_S,
                                                  max=MAX_SPAN_S),
                      overrides={**e.mpm.overrides, **common, **own}, origins=origins)
        pm.done(("window_start_s", "window_duration_s", "overrides", "members"))
        if pe is not None:
            pe.done(("mpm",))
        events.append(replace(e, mpm=mpm))
    per_event.done([e.name for e in c.events])
    p.done(("description", "mpm", "event"))
    return replace(c, events=tuple(events))


def scenario_of(c: Campaign, e: CampaignEvent):
    """The MPM scenario of an event with the campaign's overrides applied (bad overrides: exit 2, naming
    the campaign key of the override at fault, or the scenario file's key that the overrides make bad)."""
    base = load_scenario(e.mpm.scenario, c.scenarios)
    if not e.mpm.overrides:
        return base
    origins = {key: f"{c.path}: {e.mpm.origin(key)}" for key in e.mpm.overrides}
    try:
        return with_overrides(base, f"{c.scenarios}: scenario.{base.name}", origins, **e.mpm.overrides)
    except InputError as exc:
        if str(exc).startswith(f"{c.path}: "):
            raise
        # a key of the scenario file that the overrides make bad (a span too short at their sample rate)
        raise InputError(f"{c.path}: {e.mpm.origin('overrides')}: with these overrides, {exc}") from None
