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
:class:`spinsail.pipeline.campaign.runner.Runner`, which decides from each stage's stamp whether it
is up to date (:func:`plan_campaign` says what it would run, and why, without running).
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from spinsail.core import arguments
from spinsail.core.errors import InputError
from spinsail.ingest.canonical import read_metadata, read_telemetry
from spinsail.pipeline.analysis import chain, events
from spinsail.pipeline.campaign import ensemble
from spinsail.pipeline.campaign.campaign import DETECT, Campaign, CampaignEvent, load_campaign, scenario_of
from spinsail.pipeline.campaign.event_products import EventProducts, event_products, member_files, telemetry_path
from spinsail.pipeline.campaign.runner import (Decision, Runner, Stage, plan, refuse_writing_inputs, stamp_path,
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
from spinsail.pipeline.validation.steps import verdict as verdict_step
from spinsail.sim import fmm
from spinsail.sim.config import load_config
from spinsail.sim.mpm.stage import sidecar_paths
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


def check_scenarios(c: Campaign) -> None:
    """Every event's MPM scenario with its overrides, and every member's perturbation of it (bad: exit 2)."""
    for e in c.events:
        if e.mpm is not None:
            base = scenario_of(c, e)
            for k in range(e.mpm.ensemble.members):
                try:
                    ensemble.member_scenario(base, e.mpm.ensemble, k)
                except (TypeError, ValueError) as exc:
                    raise InputError(f"{c.path}: event {e.name!r}: MPM member {k}: {exc}") from None


def campaign_variants(campaign: Campaign | Path, chosen: Campaign) -> list[Campaign]:
    """The campaign as written and with each of its presets (all are checked, chosen or not);
    only ``chosen`` for a campaign given as an object."""
    if isinstance(campaign, Campaign):
        return [chosen]
    return [load_campaign(campaign)] + [load_campaign(campaign, name) for name in chosen.presets]


# ---- events against their telemetry -------------------------------------------------------------

def resolve_event(c: Campaign, e: CampaignEvent, detected: Sequence[events.Event]) -> events.Event:
    """The event with its time: as written, or the first detected event of its kind (none: exit 2)."""
    if e.time != DETECT:
        return e.as_event()
    same_kind = [d for d in detected if d.kind == e.kind]
    if not same_kind:
        kinds = ", ".join(sorted({d.kind for d in detected})) or "none"
        raise InputError(f"{c.path}: event {e.name!r}: time = \"detect\" but no {e.kind} event was detected in "
                         f"telemetry {e.telemetry!r} (detected kinds: {kinds}); give the event's time instead")
    return e.as_event(t_s=same_kind[0].t_s) if same_kind[0].t_s is not None else e.as_event(utc=same_kind[0].utc)


def event_time(c: Campaign, e: CampaignEvent, event: events.Event, telemetry: Path) -> EventTime:
    """The event's time and window start in its telemetry's seconds; a window outside the telemetry: exit 2."""
    frame, meta = read_telemetry(telemetry)
    t_event = event.time_s(meta.get("epoch_utc"))
    start = t_event + e.window_start_s
    t0, t1 = (float(frame["t"].iloc[0]), float(frame["t"].iloc[-1])) if len(frame) else (math.nan, math.nan)
    if not (t0 <= start and start + e.window_duration_s <= t1 + float(meta["sample_period_s"])):
        raise InputError(f"{c.path}: event {e.name!r}: window [{start:g}, {start + e.window_duration_s:g}) s is "
                         f"not inside telemetry {e.telemetry!r} ([{t0:g}, {t1:g}] s); change window_start_s or "
                         "window_duration_s")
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
        if any(e.time == DETECT for e in needed):
            fresh = ingest is None or telemetry == detect.inputs[0]
            detected = (detect_step.read_detected(catalogue) if fresh and why_stale(detect) is None
                        else detect_step.detected_events(telemetry)[0])
        for e in needed:
            times[e.name] = event_time(c, e, resolve_event(c, e, detected), telemetry)
    return times


# ---- the stage records ----------------------------------------------------------------------------

def telemetry_stages(c: Campaign, out: Path, name: str) -> tuple[Stage | None, Stage]:
    """(ingest or None for a canonical source, event detection) of telemetry source ``name``."""
    src = c.telemetry[name]
    telemetry = telemetry_path(c, name, out)
    ingest = None
    if src.canonical is None:
        ingest = Stage("ingest", f"ingest {name}", ingest_step.ingest,
                       {"raw": src.raw, "mapping": src.mapping, "dest": telemetry}, (src.raw, src.mapping),
                       (telemetry, telemetry.with_name(f"{name}.quarantine.parquet")))
    catalogue = out / "tables" / f"events_detected_{name}.toml"
    detect = Stage("detect", f"events detect {name}", detect_step.detect, {"telemetry": telemetry, "dest": catalogue},
                   (telemetry,), (catalogue,))
    return ingest, detect


def spectrum_and_peaks(event: str, what: str, window: Path, spectrum: Path, peaks: Path, modal: bool) -> list[Stage]:
    return [Stage("spectrum", f"spectrum {event} ({what})", chain.take_spectrum,
                  {"window_file": window, "out": spectrum}, (window,), (spectrum,)),
            Stage("peaks", f"peaks {event} ({what})", peaks_step.peaks,
                  {"spectrum": spectrum, "dest": peaks, "modal_window": window if modal else None},
                  (spectrum,) + ((window,) if modal else ()), (peaks, peaks.with_suffix(".csv")), {"modal": modal})]


def mpm_stages(c: Campaign, e: CampaignEvent, out: Path, p: EventProducts, modes: dict[str, float],
               progress: bool) -> list[Stage]:
    """An event's MPM members (member 0 as written, the others perturbed), their windows, spectra and
    peaks, and the table of each mode's spread across them."""
    base = scenario_of(c, e)
    spec = e.mpm.ensemble
    result: list[Stage] = []
    member_peaks = []
    reference = ensemble.needs_reference(base, spec)
    for k in range(spec.members) if not reference else [*range(spec.members), ensemble.REFERENCE]:
        scenario = ensemble.member_scenario(base, spec, k)
        run, window, spectrum, peaks = member_files(out, p, k)
        side = sidecar_paths(run)
        which = {0: "", ensemble.REFERENCE: ", member 0 at the members' stiffness"}.get(k, f", member {k}")
        label = (f"MPM run {e.name} ({scenario.name}, resolution {scenario.resolution}, {scenario.duration_s:g} s, "
                 f"stiffness {scenario.stiffness_scale:g}{which})")
        result.append(Stage(
            "mpm", label, mpm_step.mpm_run,
            {"config": c.craft, "scenario": scenario, "scenarios": c.scenarios, "plume": e.mpm.plume, "dest": run,
             "progress": progress}, (c.craft, c.scenarios), (run, side["snapshots"], side["diag"]),
            {"scenario": scenario.name, "overrides": e.mpm.overrides, "plume": e.mpm.plume,
             "stiffness": [scenario.stiffness_scale, scenario.tether_stiffness_scale],
             "perturbation": [scenario.perturbation_seed, scenario.perturbation_rate_rad_s,
                              scenario.perturbation_deflection_rad, scenario.perturbation_asymmetry_rel]}))
        what = "MPM" + {0: "", ensemble.REFERENCE: " reference"}.get(k, f" member {k}")
        result.append(Stage("window", f"window {e.name} ({what})", chain.cut_window,
                            {"telemetry": run, "out": window, "start_s": e.mpm.window_start_s,
                             "duration_s": e.mpm.window_duration_s}, (run,), (window,),
                            {"start_s": e.mpm.window_start_s, "duration_s": e.mpm.window_duration_s}))
        result += spectrum_and_peaks(e.name, what, window, spectrum, peaks, modal=False)
        member_peaks.append(peaks)
    reference_peaks = member_peaks.pop() if reference else None
    result.append(Stage("ensemble", f"ensemble {e.name} ({spec.members} member(s))", ensemble_step.ensemble_table,
                        {"event": e.name, "member_peaks": member_peaks, "modes": {**modes, **e.line_values()},
                         "tolerance": c.matching.tolerance, "spec": spec, "dest": p.ensemble,
                         "reference_peaks": reference_peaks},
                        tuple(member_peaks) + ((reference_peaks,) if reference_peaks else ()), (p.ensemble,),
                        {"tolerance": c.matching.tolerance, "expected_lines": e.line_values(),
                         "spec": [spec.members, spec.rate_rad_s, spec.deflection_rad, spec.seed,
                                  spec.asymmetry_rel, spec.real_stiffness]}))  # the table's header states them all
    return result


def mpm_event_time(c: Campaign, e: CampaignEvent) -> float:
    """The event's time in its MPM run [s since the run's start]: the first thruster pulse, else the release (0)."""
    firing = load_firing(scenario_of(c, e).name, c.scenarios)
    return min((train.start_s for train in firing.pulses), default=0.0)


def event_stages(c: Campaign, p: EventProducts, out: Path, timing: EventTime | None, modes: dict[str, float],
                 exact_modes: dict[str, float], progress: bool) -> list[Stage]:
    """Every stage of one event. ``timing`` None: the event is not resolved yet (a dry run before ingest)."""
    e = p.event
    catalogue = (out / "tables" / f"events_detected_{e.telemetry}.toml",) if e.time == DETECT else ()
    t_event = timing.t_event_s if timing is not None else None
    window_params = ({"start_s": timing.start_s, "duration_s": e.window_duration_s, "max_gap_s": e.max_gap_s,
                      "max_missing": e.max_missing, "axis": e.axis, "event": [e.name, e.kind, t_event]}
                     if timing is not None else {"event": "not resolved yet"})
    result = [Stage("window", f"window {e.name}", chain.cut_window,
                    {"telemetry": p.telemetry, "out": p.window, "event": timing.event if timing else None,
                     "max_gap_s": e.max_gap_s, "max_missing": e.max_missing, "catalogue": str(c.path)},
                    (p.telemetry,) + catalogue, (p.window,), window_params)]
    result += spectrum_and_peaks(e.name, "telemetry", p.window, p.spectrum, p.peaks, modal=e.modal)
    if e.mpm is not None:
        result += mpm_stages(c, e, out, p, modes, progress)
    references = [ref.__dict__ for ref in e.references]
    result.append(Stage("match", f"table {e.table}", match_step.match_event,
                        {"c": c, "e": e, "telemetry_peaks": p.peaks, "mpm_peaks": p.mpm_peaks, "modes": modes,
                         "dest": p.table},
                        (p.peaks,) + ((p.mpm_peaks,) if p.mpm_peaks else ()) + (c.craft,),
                        (p.table, p.table.with_suffix(".md")),
                        {"matching": [c.matching.strategy, c.matching.tolerance, c.matching.n_peaks],
                         "references": references, "event": e.name, "expected_lines": e.line_values()}))
    result.append(Stage("verdict", f"verdict {e.name}", verdict_step.verdict_event,
                        {"c": c, "e": e, "table": p.table, "modes": modes, "exact_modes": exact_modes,
                         "dest": p.verdict, "ensemble_table": p.ensemble},
                        (p.table,) + ((p.ensemble,) if p.ensemble else ()), (p.verdict, p.verdict.with_suffix(".md")),
                        {"modes": modes, "exact_modes": exact_modes, "strategy": c.matching.strategy,
                         "model_tolerance": c.matching.model_tolerance, "references": references,
                         "expected_lines": e.line_values()}))
    rates, spectra, spectrograms = p.figures[:3]
    telemetry_files = [p.telemetry] + ([p.mpm] if p.mpm else [])
    spectrum_files = [p.spectrum] + ([p.mpm_spectrum] if p.mpm_spectrum else [])
    peak_files = [p.peaks] + ([p.mpm_peaks] if p.mpm_peaks else [])
    members = ([member_files(out, p, k)[2] for k in range(e.mpm.ensemble.members)] if p.mpm else [])
    event_times = [t_event] + ([mpm_event_time(c, e)] if p.mpm else [])
    result.append(Stage("figures", f"figures {e.name}", figures_step.event_figures,
                        {"title": e.title, "telemetry": telemetry_files, "spectrum_files": spectrum_files,
                         "modes": modes, "rates_png": rates, "spectra_png": spectra, "spectrogram_png": spectrograms,
                         "event_t_s": event_times, "peak_files": peak_files, "member_spectra": members},
                        tuple(telemetry_files[:1] + spectrum_files[:1] + telemetry_files[1:] + spectrum_files[1:]
                              + peak_files + members[1:]) + (c.craft,),
                        (rates, spectra, spectrograms), {"title": e.title, "t_event": event_times}))
    if p.mpm is not None:
        snapshots = sidecar_paths(p.mpm)["snapshots"]
        result.append(Stage("figures", f"figure sail mesh {e.name}", figures_step.mesh_figure,
                            {"snapshots": snapshots, "dest": p.figures[3], "title": f"MPM sail: {e.title}"},
                            (snapshots,), (p.figures[3],), {"title": e.title}))
    return result


def closing_stages(c: Campaign, out: Path, products: Sequence[EventProducts], notes: Sequence[str]
                   ) -> tuple[list[Stage], Path | None, Path]:
    """(the FMM table and diagram and the report, the FMM table's path or None, the report's path)."""
    result = []
    fmm_table = None
    if c.fmm_table:
        fmm_table = out / "tables" / "table2_fmm.csv"
        result.append(Stage("fmm", "FMM table of the published modes", fmm_step.published_table,
                            {"printed": c.fmm_table, "citation": c.fmm_table_citation, "folder": fmm_table.parent},
                            (), (fmm_table, fmm_table.with_suffix(".md")),
                            {"printed": c.fmm_table, "citation": c.fmm_table_citation}))
    diagram = out / "figures" / "fmm_mode_diagram.png"
    sweep = out / "tables" / "fmm_sweep.csv"
    result.append(Stage("fmm", "FMM mode diagram", fmm_step.mode_diagram,
                        {"craft": c.craft, "printed": c.fmm_table, "png": diagram, "csv_path": sweep},
                        (c.craft,), (diagram, sweep), {"printed": c.fmm_table}))
    report_path = out / "report.html"
    inputs = [path for p in products for path in [p.verdict, p.table, p.ensemble, *p.figures] if path is not None]
    inputs += [diagram] + ([fmm_table] if fmm_table else []) + [c.craft]
    result.append(Stage("report", "report", campaign_report,
                        {"c": c, "products": list(products), "fmm_table": fmm_table, "extra_figures": [diagram],
                         "dest": report_path, "notes": list(notes)},
                        tuple(inputs), (report_path,), {"notes": list(notes), "preset": c.preset}))
    return result, fmm_table, report_path


def campaign_stages(c: Campaign, out: Path, times: dict[str, EventTime], *, progress: bool = False,
                    notes: Sequence[str] = ()) -> CampaignStages:
    """Every stage of the campaign, in order; events absent from ``times`` are planned unresolved."""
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
        result += event_stages(c, p, out, times.get(p.event.name), modes, exact_modes, progress)
    closing, fmm_table, report_path = closing_stages(c, out, products, notes)
    return CampaignStages(result + closing, products, fmm_table, report_path)


# ---- checking, planning, running ----------------------------------------------------------------

def _checked(campaign: Campaign | str | os.PathLike, out: str | os.PathLike, preset: str | None,
             notes: Sequence[str]) -> tuple[Campaign, Path]:
    """The campaign loaded and checked whole: every scenario of every variant, no product over an input."""
    if not isinstance(campaign, Campaign):
        campaign = arguments.path("campaign", campaign)
    arguments.optional(arguments.text, "preset", preset)
    out = arguments.path("out", out)
    for i, note in enumerate(arguments.instance("notes", notes, (list, tuple), "a list of strings")):
        arguments.text(f"notes[{i}]", note, nonempty=False)
    c = campaign if isinstance(campaign, Campaign) else load_campaign(campaign, preset)
    for variant in campaign_variants(campaign, c):
        check_scenarios(variant)
    outputs = [p for s in campaign_stages(c, out, {}, notes=notes).stages for p in s.outputs]
    # an MPM run may also leave a checkpoint or a diverged run's diagnostics beside it
    outputs += [p for s in outputs if s.parent.name == "mpm" and s.suffix == ".parquet"
                for p in sidecar_paths(s).values()]
    refuse_writing_inputs(outputs, campaign_inputs(c))
    return c, out


def plan_campaign(campaign: Campaign | str | os.PathLike, out: str | os.PathLike, *, preset: str | None = None,
                  force: bool = False, notes: Sequence[str] = ()) -> CampaignPlan:
    """What :func:`run_campaign` would run and why, with nothing run and nothing written.

    Events of telemetry not yet ingested are planned unresolved: their stages run because their
    telemetry is made (they are checked against it when the campaign runs).
    """
    arguments.instance("force", force, bool, "True or False")
    c, out = _checked(campaign, out, preset, notes)
    times = resolve_times(c, out, scratch=None)
    return CampaignPlan(c, out, plan(campaign_stages(c, out, times, notes=notes).stages, force))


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
    progress : show a progress bar for MPM runs (those that run in this process).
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
    runner = Runner(report, force, protected=campaign_inputs(c), preset=c.preset)
    with tempfile.TemporaryDirectory(prefix="spinsail-check-") as scratch:
        times = resolve_times(c, out, Path(scratch))  # before any stage runs: a bad event writes nothing
    in_process = scheduler is None and (workers or os.cpu_count() or 1) == 1
    made = campaign_stages(c, out, times, progress=progress and in_process, notes=notes)
    runner.run(made.stages, workers=workers, scheduler=scheduler)
    return ValidationResult(c, out, runner, made.events, made.fmm_table, made.report)


def collect_products(campaign: str | os.PathLike, out: str | os.PathLike, preset: str | None = None):
    """(campaign, event products, FMM table or None, other figures) of a campaign already run into ``out``."""
    c = load_campaign(campaign, preset)
    out = Path(out)
    products = [event_products(c, e, out, telemetry_path(c, e.telemetry, out)) for e in c.events]
    for p in products:
        for path in [p.table, p.verdict, *p.figures]:
            if not path.is_file():
                raise InputError(f"{path}: missing; run spinsail validate {c.path} --out {out} first")
    fmm_table = out / "tables" / "table2_fmm.csv"
    diagram = out / "figures" / "fmm_mode_diagram.png"
    return c, products, fmm_table if c.fmm_table else None, [diagram] if diagram.is_file() else []
