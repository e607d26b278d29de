"""Run a campaign: every stage for every event, as declared stage records, rerunning only what is stale.

For each telemetry source: ingest -> event detection. For each event: window ->
spectrum -> peaks (+ matrix-pencil modes) of the telemetry; the MPM runs of the event
(if the campaign has them: one stage per ensemble member) -> window -> spectrum ->
peaks, and the ensemble table; the event's comparison table against the craft's FMM
modes and the published values; its verdict; its figures. Then the FMM table and mode
diagram, and the report.

The campaign is checked whole before any stage runs: every MPM scenario with its
overrides (the campaign as written and every preset), every event's time (a detected
one against what detection finds) and window against its telemetry, and no product
written over an input. Telemetry that is not yet ingested is ingested into a scratch
folder for the check, so a refused campaign writes nothing. The stages then run through
:class:`spinsail.pipeline.orchestration.runner.Runner`, which decides from each stage's stamp whether it
is up to date (:func:`plan_campaign` says what it would run, and why, without running), and
runs what needs no MPM member first: an event with an MPM run gets a first table and verdict,
and the campaign a first report, before its members start (:func:`campaign_stages`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from spinsail.core import arguments
from spinsail.core.errors import InputError
from spinsail.core.inputs import output_folder
from spinsail.core.telemetry import read_metadata, read_telemetry
from spinsail.pipeline.analysis import chain, events, windows
from spinsail.pipeline.campaign import ensemble
from spinsail.pipeline.campaign.campaign import (DETECT, Campaign, CampaignEvent, load_campaign,
                                                 load_campaign_variants, scenario_of)
from spinsail.pipeline.campaign import catalog
from spinsail.pipeline.campaign.catalog import event_products, member_files, telemetry_path
from spinsail.pipeline.campaign.event_products import EventProducts
from spinsail.pipeline.orchestration.runner import (Decision, Runner, Stage, plan, refuse_writing_inputs, stamp_path,
                                              why_stale)
from spinsail.pipeline.report.report import campaign_report
from spinsail.pipeline.validation.steps import detect as detect_step
from spinsail.pipeline.validation.steps import ensemble as ensemble_step
from spinsail.pipeline.validation.steps import figures as figures_step
from spinsail.pipeline.validation.steps import fmm as fmm_step
from spinsail.pipeline.validation.steps import ingest as ingest_step
from spinsail.pipeline.validation.steps import match as match_step
from spinsail.pipeline.validation.steps import mpm as mpm_step
from spinsail.pipeline.validation.steps import peaks as peaks_step
from spinsail.pipeline.validation.steps import track as track_step
from spinsail.pipeline.validation.steps import verdict as verdict_step
from spinsail.pipeline.validation.steps import window as window_step
from spinsail.sim import fmm
from spinsail.sim.config import load_config
from spinsail.sim.mpm.stage import check_resources, estimate_resources, sidecar_paths
from spinsail.sim.mpm.thrusters import load_firing

__all__ = ["CampaignPlan", "EventProducts", "EventTime", "ValidationResult", "campaign_inputs", "campaign_stages",
           "collect_products", "plan_campaign", "run_campaign", "stamp_path"]


@dataclass(frozen=True)
class EventTime:
    """An event resolved against its telemetry: the event, its time and its window's start [s since the epoch]."""

    event: events.Event
    t_event_s: float
    start_s: float


@dataclass
class CampaignStages:
    """A campaign's stage records in the order they run, and where its products go."""

    stages: list[Stage]
    events: list[EventProducts]
    fmm_table: Path | None
    report: Path


@dataclass
class ValidationResult:
    campaign: Campaign
    out: Path
    runner: Runner
    events: list[EventProducts]
    fmm_table: Path | None
    report: Path

    @property
    def verdicts(self) -> list[Path]:
        return [e.verdict for e in self.events if e.verdict is not None]

    @property
    def tables(self) -> list[Path]:
        return [e.table for e in self.events if e.table is not None] + ([self.fmm_table] if self.fmm_table else [])


@dataclass
class CampaignPlan:
    """What a run would do: every stage with why it would run (None: up to date)."""

    campaign: Campaign
    out: Path
    decisions: list[Decision]

    @property
    def to_run(self) -> list[Decision]:
        return [d for d in self.decisions if d.reason is not None]


# ---- the campaign's own files -------------------------------------------------------------------

def campaign_inputs(c: Campaign) -> list[Path]:
    """Every file of the user's that a run of the campaign reads: the campaign file, its craft and
    scenarios, and each telemetry source's raw file and mapping or canonical file."""
    files = [c.path, c.craft, c.scenarios]
    for src in c.telemetry.values():
        files += [p for p in (src.raw, src.mapping, src.canonical) if p is not None]
    return files


def source_names(c: Campaign) -> dict[str, str]:
    """{telemetry source: the ``source`` its canonical telemetry declares}, which names an event's files."""
    from spinsail.ingest.mapping import load_mapping

    return {name: read_metadata(src.canonical)["source"] if src.canonical is not None
            else load_mapping(src.mapping).source for name, src in c.telemetry.items()}


# The scenario keys an MPM run's memory grows with (spinsail.sim.mpm.stage.estimate_resources).
RESOURCE_KEYS = ("resolution", "split_quadrants", "hub_grading", "duration_s", "sample_rate_hz",
                 "snapshot_interval_s", "diagnostics_interval_s")


def check_scenarios(c: Campaign) -> None:
    """Every event's MPM scenario with its overrides, every member's perturbation of it, and the MPM
    window against the run's span (bad: exit 2, naming the campaign's key)."""
    for e in c.events:
        if e.mpm is not None:
            base = scenario_of(c, e)
            for k in range(e.mpm.ensemble.members):
                try:
                    ensemble.member_scenario(base, e.mpm.ensemble, k)
                except (TypeError, ValueError) as exc:
                    raise InputError(f"{c.path}: {e.mpm.origin('members')}: MPM member {k} of event {e.name!r}: "
                                     f"{exc}") from None
            try:  # the run's memory, as its stage estimates it before it builds the mesh
                check_resources(estimate_resources(base), base, force=False)
            except InputError as exc:
                keys = [e.mpm.origin(k) for k in RESOURCE_KEYS if k in e.mpm.overrides] or [e.mpm.origin("scenario")]
                raise InputError(f"{c.path}: {', '.join(keys)}: MPM run of event {e.name!r}: {exc}") from None
            check_mpm_window(c, e, base)


def window_refused(t: np.ndarray, start_s: float, duration_s: float, period_s: float,
                   max_gap_s: float = windows.DEFAULT_MAX_GAP_S, max_missing: float = windows.DEFAULT_MAX_MISSING
                   ) -> str | None:
    """Why the window stage would refuse the window [start_s, start_s + duration_s) of samples at ``t`` [s]
    (outside them, too few samples, a gap or a share filled beyond the limits), or None: the window's own
    rule (:mod:`spinsail.pipeline.analysis.windows`), without cutting the rates."""
    try:
        windows.select(t, start_s, duration_s, period_s)
        windows.to_uniform_grid(t, {}, start_s, duration_s, period_s, max_gap_s, max_missing)
    except InputError as exc:
        return str(exc)
    return None


def check_mpm_window(c: Campaign, e: CampaignEvent, scenario) -> None:
    """The event's MPM window against the samples its run will record (at 1/rate, 2/rate, ... duration_s),
    by the rule the window stage applies to the run (bad: exit 2, naming the window's keys)."""
    period = 1.0 / scenario.sample_rate_hz
    t = period * np.arange(1, round(scenario.duration_s * scenario.sample_rate_hz) + 1)
    refused = window_refused(t, e.mpm.window_start_s, e.mpm.window_duration_s, period)
    if refused is not None:
        raise InputError(f"{c.path}: {e.mpm.origin('window_start_s')}, {e.mpm.origin('window_duration_s')}: "
                         f"in event {e.name!r}'s MPM run ({scenario.name}, {scenario.duration_s:g} s at "
                         f"{scenario.sample_rate_hz:g} Hz, {e.mpm.origin('scenario')}): {refused}")


# ---- events against their telemetry -------------------------------------------------------------

def resolve_event(c: Campaign, e: CampaignEvent, detected: Sequence[events.Event]) -> events.Event:
    """The event with its time: as written, or the first detected event of its kind (none: exit 2)."""
    if e.time != DETECT:
        return e.as_event()
    same_kind = [d for d in detected if d.kind == e.kind]
    if not same_kind:
        kinds = ", ".join(sorted({d.kind for d in detected})) or "none"
        raise InputError(f"{c.path}: {e.key('time')}: event {e.name!r}: time = \"detect\" but no {e.kind} event "
                         f"was detected in telemetry {e.telemetry!r} (detected kinds: {kinds}); give the event's time "
                         "instead")
    return e.as_event(t_s=same_kind[0].t_s) if same_kind[0].t_s is not None else e.as_event(utc=same_kind[0].utc)


def event_time(c: Campaign, e: CampaignEvent, event: events.Event, frame, meta: dict) -> EventTime:
    """The event's time and window start in its telemetry's seconds (``frame`` and ``meta``, read once for
    all its events); a window outside the telemetry, or one the window stage would refuse (a gap, too
    much filled): exit 2, naming the keys."""
    try:
        t_event = event.time_s(meta.get("epoch_utc"))
    except InputError as exc:
        raise InputError(f"{c.path}: {e.key('time')}: {exc} (telemetry {e.telemetry!r})") from None
    start = t_event + e.window_start_s
    t0, t1 = (float(frame["t"].iloc[0]), float(frame["t"].iloc[-1])) if len(frame) else (math.nan, math.nan)
    keys = f"{e.key('window_start_s')}, {e.key('window_duration_s')}"
    if not (t0 <= start and start + e.window_duration_s <= t1 + float(meta["sample_period_s"])):
        raise InputError(f"{c.path}: {keys}: event {e.name!r}: window [{start:g}, {start + e.window_duration_s:g}) "
                         f"s is not inside telemetry {e.telemetry!r} ([{t0:g}, {t1:g}] s); change window_start_s or "
                         "window_duration_s")
    refused = window_refused(frame["t"].to_numpy(), start, e.window_duration_s, float(meta["sample_period_s"]),
                             e.max_gap_s, e.max_missing)
    if refused is not None:
        raise InputError(f"{c.path}: {keys}, {e.key('max_gap_s')}, {e.key('max_missing')}: event {e.name!r} in "
                         f"telemetry {e.telemetry!r}: {refused}")
    return EventTime(event, t_event, start)


def resolve_times(c: Campaign, out: Path, scratch: Path | None) -> dict[str, EventTime]:
    """Every event resolved against its telemetry, with nothing written under ``out``.

    Telemetry whose ingest stage is not up to date is ingested into ``scratch``; with ``scratch``
    None (a dry run) the events of such a source stay unresolved (absent from the result).
    Detection reads an up-to-date catalogue, or detects in memory.
    """
    times: dict[str, EventTime] = {}
    for name in c.telemetry:
        ingest, detect = telemetry_stages(c, out, name)
        telemetry = detect.inputs[0]
        if ingest is not None and why_stale(ingest) is not None:
            if scratch is None:
                continue
            telemetry = scratch / f"{name}.parquet"
            ingest_step.ingest(c.telemetry[name].raw, c.telemetry[name].mapping, telemetry)
        needed = [e for e in c.events if e.telemetry == name]
        catalogue = detect.outputs[0]
        detected: list[events.Event] = []
        detecting = [e for e in needed if e.time == DETECT]
        if detecting:
            fresh = ingest is None or telemetry == detect.inputs[0]
            try:
                detected = (detect_step.read_detected(catalogue) if fresh and why_stale(detect) is None
                            else detect_step.detected_events(telemetry)[0])
            except InputError as exc:  # telemetry detection cannot run on (too short, say)
                e = detecting[0]
                raise InputError(f"{c.path}: {e.key('time')}: event {e.name!r}: time = \"detect\" in telemetry "
                                 f"{name!r}: {exc}; give the event's time instead") from None
        if needed:
            frame, meta = read_telemetry(telemetry)
        for e in needed:
            times[e.name] = event_time(c, e, resolve_event(c, e, detected), frame, meta)
    return times


# ---- the stage records ----------------------------------------------------------------------------
# Every stage is called with the plain values it uses (its stamp records them: runner.call_record),
# never with the whole campaign: a stage then reruns when, and only when, what it reads changed.

def telemetry_stages(c: Campaign, out: Path, name: str) -> tuple[Stage | None, Stage]:
    """(ingest or None for a canonical source, event detection) of telemetry source ``name``."""
    src = c.telemetry[name]
    telemetry = telemetry_path(c, name, out)
    ingest = None
    if src.canonical is None:
        ingest = Stage("ingest", f"ingest {name}", ingest_step.ingest,
                       {"raw": src.raw, "mapping": src.mapping, "dest": telemetry}, (src.raw, src.mapping),
                       (telemetry, catalog.quarantine_path(telemetry)))
    catalogue = catalog.detected_path(out, name)
    detect = Stage("detect", f"events detect {name}", detect_step.detect, {"telemetry": telemetry, "dest": catalogue},
                   (telemetry,), (catalogue,))
    return ingest, detect


def spectrum_and_peaks(event: str, what: str, window: Path, spectrum: Path, peaks: Path, modal: bool) -> list[Stage]:
    return [Stage("spectrum", f"spectrum {event} ({what})", chain.take_spectrum,
                  {"window_file": window, "out": spectrum}, (window,), (spectrum,)),
            Stage("peaks", f"peaks {event} ({what})", peaks_step.peaks,
                  {"spectrum": spectrum, "dest": peaks, "modal_window": window if modal else None},
                  (spectrum,) + ((window,) if modal else ()), (peaks, peaks.with_suffix(".csv")))]


def mpm_label(e: CampaignEvent, scenario, k: int) -> str:
    which = {0: "", ensemble.REFERENCE: ", member 0 at the members' stiffness"}.get(k, f", member {k}")
    return (f"MPM run {e.name} ({scenario.name}, resolution {scenario.resolution}, {scenario.duration_s:g} s, "
            f"stiffness {scenario.stiffness_scale:g}{which})")


def mpm_stages(c: Campaign, e: CampaignEvent, out: Path, p: EventProducts, modes: dict[str, float]) -> list[Stage]:
    """An event's MPM members (member 0 as written at the real stiffness, the others perturbed, and
    member 0 at theirs where it differs; heavy stages), their windows, spectra and peaks, and the
    table of each mode's spread across them and its stiffness shift."""
    base = scenario_of(c, e)
    spec = e.mpm.ensemble
    result: list[Stage] = []
    member_peaks = []
    reference = ensemble.needs_reference(base, spec)
    for k in range(spec.members) if not reference else [*range(spec.members), ensemble.REFERENCE]:
        scenario = ensemble.member_scenario(base, spec, k)
        run, window, spectrum, peaks = member_files(out, p, k)
        side = sidecar_paths(run)
        result.append(Stage(
            "mpm", mpm_label(e, scenario, k), mpm_step.mpm_run,
            {"config": c.craft, "scenario": scenario, "scenarios": c.scenarios, "plume": e.mpm.plume, "dest": run},
            (c.craft, c.scenarios), (run, side["snapshots"], side["diag"]), heavy=True))
        what = "MPM" + {0: "", ensemble.REFERENCE: " reference"}.get(k, f" member {k}")
        result.append(Stage("window", f"window {e.name} ({what})", chain.cut_window,
                            {"telemetry": run, "out": window, "start_s": e.mpm.window_start_s,
                             "duration_s": e.mpm.window_duration_s}, (run,), (window,)))
        result += spectrum_and_peaks(e.name, what, window, spectrum, peaks, modal=False)
        member_peaks.append(peaks)
    reference_peaks = member_peaks.pop() if reference else None
    result.append(Stage("ensemble", f"ensemble {e.name} ({spec.members} member(s))", ensemble_step.ensemble_table,
                        {"event": e.name, "member_peaks": member_peaks, "modes": {**modes, **e.line_values()},
                         "tolerance": c.matching.tolerance, "spec": spec, "dest": p.ensemble,
                         "reference_peaks": reference_peaks},
                        tuple(member_peaks) + ((reference_peaks,) if reference_peaks else ()), (p.ensemble,)))
    return result


def mpm_event_time(c: Campaign, e: CampaignEvent) -> float:
    """The event's time in its MPM run [s since the run's start]: the first thruster pulse, else the release (0)."""
    firing = load_firing(scenario_of(c, e).name, c.scenarios)
    return min((train.start_s for train in firing.pulses), default=0.0)


def match_arguments(c: Campaign, e: CampaignEvent) -> dict:
    """What an event's comparison table uses of the campaign: the matching rule, the published values,
    the expected lines and the words of its caption."""
    return {"campaign_name": c.name, "event": e.name, "title": e.title, "axis": e.axis, "craft_name": c.craft.name,
            "strategy": c.matching.strategy, "tolerance": c.matching.tolerance, "n_peaks": c.matching.n_peaks,
            "references": list(e.references), "lines": e.line_values()}


def verdict_arguments(c: Campaign, e: CampaignEvent) -> dict:
    """What an event's verdict uses of the campaign (see :func:`match_arguments`)."""
    return {"campaign_name": c.name, "campaign_file": c.path, "title": e.title, "strategy": c.matching.strategy,
            "model_tolerance": c.matching.model_tolerance, "references": list(e.references),
            "lines": e.line_values(), "has_mpm": e.mpm is not None}


def answer_stages(c: Campaign, p: EventProducts, modes: dict[str, float], exact_modes: dict[str, float], *,
                  first: bool = False) -> list[Stage]:
    """An event's comparison table and verdict; ``first``: the provisional ones of an event with an MPM
    run, written from the telemetry and the FMM alone while its MPM members run."""
    e = p.event
    with_mpm = p.mpm_peaks is not None and not first
    suffix = " (first, while the MPM runs)" if first else ""
    table = Stage("match", f"table {e.table}{suffix}", match_step.match_event,
                  {**match_arguments(c, e), "telemetry_peaks": p.peaks, "mpm_peaks": p.mpm_peaks if with_mpm else None,
                   "modes": modes, "dest": p.table},
                  (p.peaks,) + ((p.mpm_peaks,) if with_mpm else ()) + (c.craft,),
                  (p.table, p.table.with_suffix(".md")), provisional=first)
    ensemble_table = p.ensemble if with_mpm else None
    verdict = Stage("verdict", f"verdict {e.name}{suffix}", verdict_step.verdict_event,
                    {**verdict_arguments(c, e), "table": p.table, "modes": modes, "exact_modes": exact_modes,
                     "dest": p.verdict, "ensemble_table": ensemble_table, "mpm_pending": first},
                    (p.table,) + ((ensemble_table,) if ensemble_table else ()),
                    (p.verdict, p.verdict.with_suffix(".md")), provisional=first)
    return [table, verdict]


def telemetry_part(c: Campaign, p: EventProducts, out: Path, timing: EventTime | None) -> list[Stage]:
    """An event's window, spectrum and peaks of its telemetry. ``timing`` None: the event is not
    resolved yet (a dry run before ingest)."""
    e = p.event
    catalogue = (catalog.detected_path(out, e.telemetry),) if e.time == DETECT else ()
    return ([Stage("window", f"window {e.name}", window_step.event_window,
                   {"telemetry": p.telemetry, "dest": p.window, "event": timing.event if timing else None,
                    "max_gap_s": e.max_gap_s, "max_missing": e.max_missing, "catalogue": c.path},
                   (p.telemetry,) + catalogue, (p.window,))]
            + spectrum_and_peaks(e.name, "telemetry", p.window, p.spectrum, p.peaks, modal=e.modal))


def figure_stages(c: Campaign, p: EventProducts, out: Path, timing: EventTime | None,
                  modes: dict[str, float]) -> list[Stage]:
    """An event's figures (body rates, spectra, spectrogram; the MPM sail mesh if it has an MPM run)."""
    e = p.event
    t_event = timing.t_event_s if timing is not None else None
    rates, spectra, spectrograms = p.figures[:3]
    telemetry_files = [p.telemetry] + ([p.mpm] if p.mpm else [])
    spectrum_files = [p.spectrum] + ([p.mpm_spectrum] if p.mpm_spectrum else [])
    peak_files = [p.peaks] + ([p.mpm_peaks] if p.mpm_peaks else [])
    members = ([member_files(out, p, k)[2] for k in range(e.mpm.ensemble.members)] if p.mpm else [])
    event_times = [t_event] + ([mpm_event_time(c, e)] if p.mpm else [])
    result = [Stage("figures", f"figures {e.name}", figures_step.event_figures,
                    {"title": e.title, "telemetry": telemetry_files, "spectrum_files": spectrum_files,
                     "modes": modes, "rates_png": rates, "spectra_png": spectra, "spectrogram_png": spectrograms,
                     "event_t_s": event_times, "peak_files": peak_files, "member_spectra": members,
                     "rate_unit": c.figure_rate_unit},
                    tuple(telemetry_files[:1] + spectrum_files[:1] + telemetry_files[1:] + spectrum_files[1:]
                          + peak_files + members[1:]) + (c.craft,),
                    (rates, spectra, spectrograms))]
    if p.mpm is not None:
        snapshots = sidecar_paths(p.mpm)["snapshots"]
        result.append(Stage("figures", f"figure sail mesh {e.name}", figures_step.mesh_figure,
                            {"snapshots": snapshots, "dest": p.figures[3], "title": f"MPM sail: {e.title}"},
                            (snapshots,), (p.figures[3],)))
    return result


def fmm_stages(c: Campaign, out: Path) -> tuple[list[Stage], Path | None, Path]:
    """(the published FMM table reproduced, if the campaign has one, and the mode diagram; the table's
    path or None; the diagram's path)."""
    result = []
    fmm_table = None
    if c.fmm_table:
        fmm_table = catalog.fmm_table_path(out)
        result.append(Stage("fmm", "FMM table of the published modes", fmm_step.published_table,
                            {"printed": c.fmm_table, "citation": c.fmm_table_citation, "folder": fmm_table.parent},
                            (), (fmm_table, fmm_table.with_suffix(".md"))))
    diagram, sweep = catalog.fmm_diagram_path(out), catalog.fmm_sweep_path(out)
    result.append(Stage("fmm", "FMM mode diagram", fmm_step.mode_diagram,
                        {"craft": c.craft, "printed": c.fmm_table, "png": diagram, "csv_path": sweep},
                        (c.craft,), (diagram, sweep)))
    return result, fmm_table, diagram


def track_products(c: Campaign, out: Path) -> list[tuple[str, Path, Path, Path]]:
    """(source, tracks Parquet, change-point CSV, tracks figure) of each telemetry source the campaign's
    ``[track]`` names."""
    return [(name, *catalog.track_paths(out, name)) for name in (c.track.telemetry if c.track else ())]


def track_stages(c: Campaign, out: Path) -> list[Stage]:
    """One stage per telemetry source of the campaign's ``[track]`` (none without one)."""
    if c.track is None:
        return []
    return [Stage("track", f"track {name}", track_step.track_source,
                  {"telemetry": telemetry_path(c, name, out), "dests": list(catalog.track_paths(out, name)),
                   "config": c.craft, "params": c.track.params()},
                  (telemetry_path(c, name, out), c.craft), catalog.track_paths(out, name))
            for name in c.track.telemetry]


def report_stage(c: Campaign, out: Path, products: Sequence[EventProducts], fmm_table: Path | None, diagram: Path,
                 notes: Sequence[str], pending: dict[str, list[str]] | None = None) -> Stage:
    """The report; ``pending`` not None: the first report, of what is made while the MPM members named
    (event -> its members' labels) run, without those events' figures. The report prints much of the
    campaign (its name, citation, preset, inputs with their SHA-256): it is called with the campaign,
    and reads the campaign file."""
    if pending is not None:
        products = [dataclasses.replace(p, figures=[], ensemble=None) if p.mpm is not None else p for p in products]
    inputs = [path for p in products for path in [p.verdict, p.table, p.ensemble, *p.figures] if path is not None]
    inputs += [diagram] + ([fmm_table] if fmm_table else []) + [c.craft, c.path]
    tracks = track_products(c, out)
    inputs += [path for _, *paths in tracks for path in paths]
    label = "first report (while the MPM runs)" if pending is not None else "report"
    return Stage("report", label, campaign_report,
                 {"c": c, "products": list(products), "fmm_table": fmm_table, "extra_figures": [diagram],
                  "dest": catalog.report_path(out), "notes": list(notes), "pending": pending or {},
                  "tracks": tracks},
                 tuple(inputs), (catalog.report_path(out),), provisional=pending is not None)


def campaign_stages(c: Campaign, out: Path, times: dict[str, EventTime], *, notes: Sequence[str] = ()
                    ) -> CampaignStages:
    """Every stage of the campaign; events absent from ``times`` are planned unresolved.

    Declared in two parts: what needs no MPM run (telemetry, every event's telemetry chain, the
    tables, verdicts and figures of the events without an MPM run, a first table and verdict of
    those with one, the FMM table and diagram, a first report), then the MPM members and what waits
    on them, and the report. A stage reads the products of the last stage before it that writes them.
    """
    craft = load_config(c.craft)
    modes = fmm.mode_dict(fmm.craft_modes(craft), str(c.craft))
    exact_modes = fmm.mode_dict(fmm.craft_modes(craft, exact=True), f"{c.craft} (exact hinged-line form)")
    result: list[Stage] = []
    for name in c.telemetry:
        result += [s for s in telemetry_stages(c, out, name) if s is not None]
    sources = source_names(c)
    products = [event_products(c, e, out, telemetry_path(c, e.telemetry, out), sources[e.telemetry])
                for e in c.events]
    for p in products:
        timing = times.get(p.event.name)
        result += telemetry_part(c, p, out, timing)
        if p.mpm is None:
            result += answer_stages(c, p, modes, exact_modes) + figure_stages(c, p, out, timing, modes)
        else:
            result += answer_stages(c, p, modes, exact_modes, first=True)
    closing, fmm_table, diagram = fmm_stages(c, out)
    result += closing + track_stages(c, out)
    runs = {p.event.name: mpm_stages(c, p.event, out, p, modes) for p in products if p.mpm is not None}
    if runs:
        members = {event: [s.label for s in stages if s.heavy] for event, stages in runs.items()}
        result.append(report_stage(c, out, products, fmm_table, diagram, notes, pending=members))
    for p in products:
        if p.mpm is not None:
            result += (runs[p.event.name] + answer_stages(c, p, modes, exact_modes)
                       + figure_stages(c, p, out, times.get(p.event.name), modes))
    result.append(report_stage(c, out, products, fmm_table, diagram, notes))
    return CampaignStages(result, products, fmm_table, catalog.report_path(out))


def with_pending(stages: Sequence[Stage], decisions: Sequence[Decision]) -> list[Stage]:
    """The stages with the first report naming only the MPM members that run (the others are up to date)."""
    runs = {d.stage.label for d in decisions if d.reason is not None and d.stage.heavy}
    result = []
    for stage in stages:
        if stage.kind == "report" and stage.provisional:
            pending = {event: [label for label in labels if label in runs]
                       for event, labels in stage.arguments["pending"].items()}
            pending = {event: labels for event, labels in pending.items() if labels}
            stage = dataclasses.replace(stage, arguments={**stage.arguments, "pending": pending})
        result.append(stage)
    return result


# ---- checking, planning, running ----------------------------------------------------------------

def check_out_folder(out: Path) -> None:
    """Refuse an output folder (``--out``) that is a file or lies under one, naming it as given."""
    output_folder(out, "the campaign's output folder")


def _checked(campaign: Campaign | str | os.PathLike, out: str | os.PathLike, preset: str | None,
             notes: Sequence[str]) -> tuple[Campaign, Path]:
    """The campaign read once and checked whole: every scenario of every variant (as written, each preset)."""
    if not isinstance(campaign, Campaign):
        campaign = arguments.path("campaign", campaign)
    arguments.optional(arguments.text, "preset", preset)
    out = arguments.path("out", out)
    check_out_folder(out)
    for i, note in enumerate(arguments.instance("notes", notes, (list, tuple), "a list of strings")):
        arguments.text(f"notes[{i}]", note, nonempty=False)
    c, variants = (campaign, [campaign]) if isinstance(campaign, Campaign) else load_campaign_variants(campaign, preset)
    for variant in variants:
        check_scenarios(variant)
    if c.fmm_table:  # the rows the FMM table stage fits (the same in every preset)
        try:
            fmm.fit_table2(c.fmm_table)
        except InputError as exc:
            raise InputError(f"{c.path}: fmm_table.rows: {exc}") from None
    return c, out


def _graph(c: Campaign, out: Path, times: dict[str, EventTime], notes: Sequence[str]) -> CampaignStages:
    """The campaign's stages, built once per run, with no product over an input (refused: exit 2)."""
    made = campaign_stages(c, out, times, notes=notes)
    outputs = [p for s in made.stages for p in s.outputs]
    # an MPM run may also leave a checkpoint or a diverged run's diagnostics beside it
    outputs += [p for s in outputs if s.parent.name == "mpm" and s.suffix == ".parquet"
                for p in sidecar_paths(s).values()]
    refuse_writing_inputs(outputs, campaign_inputs(c))
    return made


def plan_campaign(campaign: Campaign | str | os.PathLike, out: str | os.PathLike, *, preset: str | None = None,
                  force: bool = False, notes: Sequence[str] = ()) -> CampaignPlan:
    """What :func:`run_campaign` would run and why, with nothing run and nothing written.

    Events of telemetry not yet ingested are planned unresolved: their stages run because their
    telemetry is made (they are checked against it when the campaign runs).
    """
    arguments.instance("force", force, bool, "True or False")
    c, out = _checked(campaign, out, preset, notes)
    times = resolve_times(c, out, scratch=None)
    return CampaignPlan(c, out, plan(_graph(c, out, times, notes).stages, force))


def run_campaign(campaign: Campaign | str | os.PathLike, out: str | os.PathLike, *, preset: str | None = None,
                 report: Callable[[str], None] = lambda line: None, progress: bool = False,
                 force: bool = False, notes: Sequence[str] = (), workers: int | None = None,
                 scheduler: str | None = None) -> ValidationResult:
    r"""Run every stage of a campaign into ``out``; returns what was made and what ran.

    Parameters
    ----------
    campaign : a loaded campaign, or the path of a campaign TOML (then ``preset`` applies).
    out : output folder (telemetry/, windows/, spectra/, mpm/, tables/, figures/, report.html).
    report : called with one line per stage (what runs, what is up to date).
    progress : a bar per running MPM member (a terminal); else plain lines of their progress through ``report``.
    force : run every stage even when its stamp says it is up to date.
    workers, scheduler : where the stages run: one worker runs them in this process in order; more,
        a LocalCluster of that many one-thread processes (None: one per core); ``scheduler``, an
        existing dask scheduler (tcp://HOST:PORT).

    Returns
    -------
    ValidationResult
        ``campaign``, ``out``, ``runner`` (``runner.ran``: the labels of the stages that ran),
        ``events`` (each event's products: ``table``, ``verdict``, ...), ``fmm_table`` and ``report``.

    Examples
    --------
    A campaign of one event on canonical telemetry (no MPM run), made in a temporary folder:
    three tones at the FMM modes of IKAROS [f / f_spin] at a spin of 0.04 Hz.

    >>> import tempfile
    >>> from pathlib import Path
    >>> import numpy as np, pandas as pd
    >>> import spinsail
    >>> from spinsail.core.telemetry import make_metadata, write_telemetry
    >>> folder = Path(tempfile.mkdtemp())
    >>> t = np.arange(0.0, 2500.0)  # [s]
    >>> wx = sum(np.cos(2 * np.pi * b * 0.04 * t) for b in (0.8843, 1.4971, 1.9917))  # [rad/s] scaled
    >>> frame = pd.DataFrame({"t": t, "wx": 1e-3 * wx, "wy": 0.0, "wz": 2 * np.pi * 0.04})
    >>> _ = write_telemetry(frame, make_metadata(frame, source="surrogate", spacecraft="IKAROS",
    ...                     epoch_utc=None, notes="SURROGATE: three tones"), folder / "tones.parquet")
    >>> craft = Path("sim/configs/ikaros.toml").resolve().as_posix()
    >>> _ = (folder / "campaign.toml").write_text("\n".join([
    ...     '[campaign]', 'name = "TONES"', f'craft = "{craft}"',
    ...     '[telemetry.tones]', 'canonical = "tones.parquet"',
    ...     '[[event]]', 'name = "tones"', 'telemetry = "tones"', 'time = 0.0',
    ...     'window_start_s = 0.0', 'window_duration_s = 2000.0', 'modal = false']))
    >>> result = spinsail.run_campaign(folder / "campaign.toml", folder / "out", workers=1)
    >>> result.runner.ran[:3]
    ['events detect tones', 'window tones', 'spectrum tones (telemetry)']
    >>> verdict = pd.read_csv(result.events[0].verdict, comment="#")
    >>> verdict[["mode", "telemetry_f_norm", "fmm_verdict"]].round(3)
      mode  telemetry_f_norm fmm_verdict
    0   B0             0.884  consistent
    1   B1             1.497  consistent
    2   B2             1.992  consistent
    """
    arguments.function("report", report)
    arguments.instance("progress", progress, bool, "True or False")
    arguments.instance("force", force, bool, "True or False")
    arguments.optional(arguments.integer, "workers", workers, min=1, max=arguments.MAX_WORKERS)
    arguments.optional(arguments.text, "scheduler", scheduler)
    c, out = _checked(campaign, out, preset, notes)
    runner = Runner(report, force, protected=campaign_inputs(c), preset=c.preset, bars=progress)
    with tempfile.TemporaryDirectory(prefix="spinsail-check-") as scratch:
        times = resolve_times(c, out, Path(scratch))  # before any stage runs: a bad event writes nothing
    made = _graph(c, out, times, notes)
    decisions = plan(made.stages, force)
    runner.run(with_pending(made.stages, decisions), workers=workers, scheduler=scheduler, decisions=decisions)
    return ValidationResult(c, out, runner, made.events, made.fmm_table, made.report)


def collect_products(campaign: str | os.PathLike, out: str | os.PathLike, preset: str | None = None):
    """(campaign, event products, FMM table or None, other figures) of a campaign already run into ``out``."""
    c = load_campaign(campaign, preset)
    out = Path(out)
    check_out_folder(out)
    telemetry = {e.telemetry: telemetry_path(c, e.telemetry, out) for e in c.events}
    sources = {name: read_metadata(path)["source"] for name, path in telemetry.items()}  # once per source
    products = [event_products(c, e, out, telemetry[e.telemetry], sources[e.telemetry]) for e in c.events]
    for p in products:
        for path in [p.table, p.verdict, *p.figures]:
            if not path.is_file():
                raise InputError(f"{path}: missing; run spinsail validate {c.path} --out {out} first")
    fmm_table, diagram = catalog.fmm_table_path(out), catalog.fmm_diagram_path(out)
    return c, products, fmm_table if c.fmm_table else None, [diagram] if diagram.is_file() else []
