"""Run a campaign: every stage for every event, rerunning only what is stale.

For each telemetry source: ingest -> event detection. For each event: window ->
spectrum -> peaks (+ matrix-pencil modes) of the telemetry; the MPM run of the event
(if the campaign has one) -> window -> spectrum -> peaks; the event's comparison table
against the craft's FMM modes and the published values; its figures. Then the FMM
table and mode diagram, and the report.

A stage runs again only when its inputs (file contents), its parameters or the code
it depends on changed: each product has a stamp beside it (``.NAME.stamp.json``)
holding the SHA-256 of all three, written after the product; a product whose stamp
is missing or differs is made again.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spinsail.core import arguments as arg
from spinsail.core.atomic import refuse_overwrite_of_inputs, sha256_of, write_text
from spinsail.core.errors import InputError
from spinsail.ingest.canonical import read_metadata, read_telemetry, source_label
from spinsail.pipeline import ensemble as ens
from spinsail.pipeline import events as ev
from spinsail.pipeline import figures as fig
from spinsail.pipeline import fmmtables
from spinsail.pipeline import match as mt
from spinsail.pipeline import report as rep
from spinsail.pipeline import stages, tables
from spinsail.pipeline import verdict as vd
from spinsail.pipeline.campaign import DETECT, Campaign, EventSpec, load_campaign, scenario_of
from spinsail.sim import fmm
from spinsail.sim.config import load_config
from spinsail.sim.mpm.stage import sidecar_paths

STAMP_VERSION = 1

# The code each kind of stage depends on (a package stands for all its modules).
CODE = {
    "ingest": ("spinsail.ingest", "spinsail.core"),
    "detect": ("spinsail.pipeline.events", "spinsail.ingest.canonical", "spinsail.core"),
    "window": ("spinsail.pipeline.windows", "spinsail.pipeline.stages", "spinsail.pipeline.events",
               "spinsail.ingest.canonical", "spinsail.core"),
    "spectrum": ("spinsail.pipeline.spectrum", "spinsail.pipeline.stages", "spinsail.core"),
    "peaks": ("spinsail.pipeline.peaks", "spinsail.pipeline.spectrum", "spinsail.pipeline.modal",
              "spinsail.pipeline.stages", "spinsail.core"),
    "mpm": ("spinsail.sim", "spinsail.pipeline.ensemble", "spinsail.ingest.canonical", "spinsail.core"),
    "match": ("spinsail.pipeline.match", "spinsail.pipeline.tables", "spinsail.pipeline.stages",
              "spinsail.pipeline.ensemble", "spinsail.sim.fmm", "spinsail.sim.mass", "spinsail.sim.config",
              "spinsail.core"),
    "verdict": ("spinsail.pipeline.verdict", "spinsail.pipeline.match", "spinsail.pipeline.tables", "spinsail.sim.fmm",
                "spinsail.sim.mass", "spinsail.sim.config", "spinsail.core"),
    "fmm": ("spinsail.sim.fmm", "spinsail.pipeline.fmmtables", "spinsail.pipeline.figures", "spinsail.core"),
    "figures": ("spinsail.pipeline.figures", "spinsail.pipeline.stages", "spinsail.ingest.canonical",
                "spinsail.sim.fmm", "spinsail.core"),
    "report": ("spinsail.pipeline.report", "spinsail.pipeline.validate", "spinsail.pipeline.tables",
               "spinsail.pipeline.verdict", "spinsail.core"),
}


def _module_files(name: str) -> list[Path]:
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        raise RuntimeError(f"module {name} not found")
    origin = Path(spec.origin)
    if spec.submodule_search_locations:
        return sorted(p for p in origin.parent.rglob("*.py") if "__pycache__" not in p.parts)
    return [origin]


_CODE_HASH: dict[str, str] = {}


def code_hash(kind: str) -> str:
    """SHA-256 over the source of the modules a stage of ``kind`` depends on."""
    if kind not in _CODE_HASH:
        h = hashlib.sha256()
        for path in sorted({p for name in CODE[kind] for p in _module_files(name)}):
            h.update(path.name.encode())
            h.update(path.read_bytes())
        _CODE_HASH[kind] = h.hexdigest()
    return _CODE_HASH[kind]


def stamp_path(product: Path) -> Path:
    return product.with_name(f".{product.name}.stamp.json")


@dataclass
class StageRecord:
    kind: str
    label: str  # e.g. "window deployment"
    product: Path
    ran: bool
    wall_s: float = 0.0


@dataclass
class Runner:
    """Runs stages whose stamp is missing or stale; records what ran and what was up to date."""

    report: Callable[[str], None] = lambda line: None
    force: bool = False
    records: list[StageRecord] = field(default_factory=list)
    protected: Sequence[Path] = ()  # files no stage may write (the campaign's inputs)

    def key(self, kind: str, inputs: Sequence[Path], params: dict[str, Any]) -> dict[str, Any]:
        missing = [str(p) for p in inputs if not Path(p).is_file()]
        if missing:
            raise InputError(f"{missing[0]}: input of the {kind} stage is missing")
        return {"version": STAMP_VERSION, "kind": kind, "code": code_hash(kind),
                "params": json.loads(json.dumps(params, sort_keys=True, default=str)),
                "inputs": [[Path(p).name, sha256_of(p)] for p in inputs]}  # in order: names may repeat

    def _fresh(self, key: dict[str, Any], products: Sequence[Path]) -> bool:
        """Whether ``products`` exist and their stamp holds ``key`` (always False with ``force``)."""
        stamp = stamp_path(Path(products[0]))
        try:
            current = json.loads(stamp.read_text(encoding="utf-8")) if stamp.is_file() else None
        except (json.JSONDecodeError, UnicodeDecodeError):
            current = None
        return not self.force and current == key and all(Path(p).exists() for p in products)

    def step(self, kind: str, label: str, products: Sequence[Path], inputs: Sequence[Path],
             params: dict[str, Any], make: Callable[[], None]) -> bool:
        """Make ``products`` with ``make`` unless their stamp matches; returns True if it ran."""
        return bool(self.batch(kind, [(label, products, inputs, params)], lambda stale, finished: make()))

    def batch(self, kind: str, items: Sequence[tuple[str, Sequence[Path], Sequence[Path], dict[str, Any]]],
              make: Callable[[list[int], Callable[[int], None]], None]) -> list[int]:
        """Make several products together: ``make`` gets the indices of the stale ones; returns them.

        ``items`` are (label, products, inputs, params). A product made again is stale (its stamp
        removed) until it is complete; the stamp is written after it. ``make`` also gets a callable
        ``finished(i)`` that stamps item ``i`` at once, for products that are complete before the
        others (ensemble members): an interrupted batch then keeps them. Every stale item is stamped
        when ``make`` returns.
        """
        keys = [self.key(kind, inputs, params) for _, _, inputs, params in items]
        stale = [i for i, (key, item) in enumerate(zip(keys, items, strict=True)) if not self._fresh(key, item[1])]
        for i, (label, products, _, _) in enumerate(items):
            if i not in stale:
                self.records.append(StageRecord(kind, label, Path(products[0]), False))
                self.report(f"[{len(self.records)}] {label}: up to date")
        if not stale:
            return []
        # The plan was checked before the run (run_campaign); this catches a product it did not list.
        refuse_writing_inputs([p for i in stale for p in items[i][1]], self.protected)
        for i in stale:
            stamp_path(Path(items[i][1][0])).unlink(missing_ok=True)
        first = len(self.records) + 1
        span = f"[{first}]" if len(stale) == 1 else f"[{first}..{first + len(stale) - 1}]"
        self.report(f"{span} " + ", ".join(items[i][0] for i in stale) + " ...")
        stamped: set[int] = set()

        def finished(i: int) -> None:
            if i not in stamped:
                write_text(stamp_path(Path(items[i][1][0])), json.dumps(keys[i], indent=1, sort_keys=True) + "\n")
                stamped.add(i)

        start = time.perf_counter()
        make(stale, finished)
        wall = time.perf_counter() - start
        for i in stale:
            label, products, _, _ = items[i]
            finished(i)
            self.records.append(StageRecord(kind, label, Path(products[0]), True, wall))
            self.report(f"[{len(self.records)}] {label}: done in {wall:.1f} s -> {products[0]}")
        return stale

    @property
    def ran(self) -> list[str]:
        return [r.label for r in self.records if r.ran]


@dataclass
class EventProducts:
    event: EventSpec
    telemetry: Path
    window: Path
    spectrum: Path
    peaks: Path
    mpm: Path | None = None
    mpm_window: Path | None = None
    mpm_spectrum: Path | None = None
    mpm_peaks: Path | None = None
    ensemble: Path | None = None  # each mode's spread across the MPM ensemble
    table: Path | None = None
    verdict: Path | None = None
    figures: list[Path] = field(default_factory=list)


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


def _mpm_progress(total_s: float, enabled: bool):
    """(on_sample callback, close) for an MPM run: a tqdm bar, or plain lines every tenth of the span."""
    if enabled:
        from tqdm import tqdm

        bar = tqdm(total=total_s, unit="sim s", dynamic_ncols=True,
                   bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s sim [{elapsed}<{remaining}, {rate_fmt}]")
        last = [0.0]

        def on_sample(t: float) -> None:
            bar.update(t - last[0])
            last[0] = t

        return on_sample, bar.close
    return None, lambda: None


def run_campaign(campaign: Campaign | str | os.PathLike, out: str | os.PathLike, *, preset: str | None = None,
                 report: Callable[[str], None] = lambda line: None, progress: bool = False,
                 force: bool = False, notes: Sequence[str] = (), workers: int | None = None,
                 scheduler: str | None = None) -> ValidationResult:
    """Run every stage of a campaign into ``out``; returns what was made and what ran.

    Parameters
    ----------
    campaign : a loaded campaign, or the path of a campaign TOML (then ``preset`` applies).
    out : output folder (telemetry/, windows/, spectra/, mpm/, tables/, figures/, report.html).
    report : called with one line per stage (what runs, what is up to date).
    progress : show a progress bar for MPM runs.
    force : run every stage even when its stamp says it is up to date.
    workers, scheduler : where MPM ensemble members run (see :func:`spinsail.pipeline.ensemble.run_members`).
    """
    if not isinstance(campaign, Campaign):
        arg.path("campaign", campaign)
    arg.optional(arg.text, "preset", preset)
    out = arg.path("out", out)
    arg.function("report", report)
    arg.instance("progress", progress, bool, "True or False")
    arg.instance("force", force, bool, "True or False")
    for i, note in enumerate(arg.instance("notes", notes, (list, tuple), "a list of strings")):
        arg.text(f"notes[{i}]", note, nonempty=False)
    arg.optional(arg.integer, "workers", workers, min=1, max=arg.MAX_WORKERS)
    arg.optional(arg.text, "scheduler", scheduler)
    c = campaign if isinstance(campaign, Campaign) else load_campaign(campaign, preset)
    protected = campaign_inputs(c)
    refuse_writing_inputs(campaign_products(c, out), protected)  # before anything runs
    r = Runner(report, force, protected=protected)
    craft_path = c.craft
    craft = load_config(craft_path)
    modes = fmm.mode_dict(fmm.craft_modes(craft), str(craft_path))
    exact_modes = fmm.mode_dict(fmm.craft_modes(craft, exact=True), f"{craft_path} (exact hinged-line form)")

    # Telemetry: ingest each source once, detect events in it.
    telemetry: dict[str, Path] = {}
    detected: dict[str, list[ev.Event]] = {}
    for name, src in c.telemetry.items():
        if src.canonical is not None:
            telemetry[name] = src.canonical
            read_metadata(src.canonical)
        else:
            dest = out / "telemetry" / f"{name}.parquet"
            r.step("ingest", f"ingest {name}", [dest, dest.with_name(f"{name}.quarantine.parquet")],
                   [src.raw, src.mapping], {}, lambda src=src, dest=dest: _ingest(src, dest))
            telemetry[name] = dest
        det = out / "tables" / f"events_detected_{name}.toml"
        r.step("detect", f"events detect {name}", [det], [telemetry[name]], {},
               lambda name=name, det=det: _detect(telemetry[name], det))
        detected[name] = ev.load_catalogue(det) if _has_events(det) else []

    products: list[EventProducts] = []
    for e in c.events:
        products.append(_event(c, e, out, r, telemetry[e.telemetry], detected[e.telemetry], modes, exact_modes,
                               progress, workers, scheduler))

    fmm_table = None
    fmm_printed = c.fmm_table
    if fmm_printed:
        fmm_table = out / "tables" / "table2_fmm.csv"
        r.step("fmm", "FMM table of the published modes", [fmm_table, fmm_table.with_suffix(".md")], [],
               {"printed": fmm_printed, "citation": c.fmm_table_citation},
               lambda: fmmtables.write_table2(fmm.fit_table2(fmm_printed), fmm_table.parent, c.fmm_table_citation))
    diagram = out / "figures" / "fmm_mode_diagram.png"
    r.step("fmm", "FMM mode diagram", [diagram, out / "tables" / "fmm_sweep.csv"], [craft_path],
           {"printed": fmm_printed}, lambda: _mode_diagram(c, craft, diagram, out / "tables" / "fmm_sweep.csv"))

    report_path = out / "report.html"
    inputs = [p for e in products for p in [e.verdict, e.table, *e.figures] if p is not None]
    inputs += [diagram] + ([fmm_table] if fmm_table else []) + [craft_path]
    r.step("report", "report", [report_path], inputs, {"notes": list(notes), "preset": c.preset},
           lambda: rep.campaign_report(c, products, fmm_table, [diagram], report_path, notes))
    return ValidationResult(c, out, r, products, fmm_table, report_path)


def _ingest(src, dest: Path) -> None:
    from spinsail.ingest import ingest_file, load_mapping

    ingest_file(src.raw, load_mapping(src.mapping), dest)


def _detect(telemetry: Path, dest: Path) -> None:
    frame, meta = read_telemetry(telemetry)
    flags = [c for c in frame.columns if "thruster" in c]
    t = frame["t"].to_numpy()
    found = ev.detect_events(t, frame["wx"].to_numpy(), frame["wy"].to_numpy(), frame["wz"].to_numpy(),
                             float(meta["sample_period_s"]), frame[flags[0]].to_numpy() if flags else None,
                             ev.DEFAULT_HALF_WINDOW_S)
    catalogue = ev.candidates_to_events(found, float(t[-1]), meta.get("raw_file"), meta.get("epoch_utc"))
    header = (f"Events detected in {telemetry.name} (source {meta['source']}).\n"
              "Window: start offset from the event [s] and duration [s].")
    write_text(dest, ev.render_catalogue(catalogue, header))


def _has_events(path: Path) -> bool:
    return "[[event]]" in path.read_text(encoding="utf-8")


def _event_time(c: Campaign, e: EventSpec, detected: list[ev.Event]) -> ev.Event:
    if e.time != DETECT:
        return e.as_event()
    same_kind = [d for d in detected if d.kind == e.kind]
    if not same_kind:
        kinds = ", ".join(sorted({d.kind for d in detected})) or "none"
        raise InputError(f"{c.path}: event {e.name!r}: time = \"detect\" but no {e.kind} event was detected in "
                         f"telemetry {e.telemetry!r} (detected kinds: {kinds}); give the event's time instead")
    return e.as_event(t_s=same_kind[0].t_s) if same_kind[0].t_s is not None else e.as_event(utc=same_kind[0].utc)


def _event(c: Campaign, e: EventSpec, out: Path, r: Runner, telemetry: Path, detected: list[ev.Event],
           modes: dict[str, float], exact_modes: dict[str, float], progress: bool, workers: int | None,
           scheduler: str | None) -> EventProducts:
    frame, meta = read_telemetry(telemetry)
    p = event_products(c, e, out, telemetry)
    event = _event_time(c, e, detected)
    t_event = event.time_s(meta.get("epoch_utc"))
    start = t_event + e.window_start_s
    t0, t1 = (float(frame["t"].iloc[0]), float(frame["t"].iloc[-1])) if len(frame) else (math.nan, math.nan)
    if not (t0 <= start and start + e.window_duration_s <= t1 + float(meta["sample_period_s"])):
        raise InputError(f"{c.path}: event {e.name!r}: window [{start:g}, {start + e.window_duration_s:g}) s is "
                         f"not inside telemetry {e.telemetry!r} ([{t0:g}, {t1:g}] s); change window_start_s or "
                         "window_duration_s")
    wparams = {"start_s": start, "duration_s": e.window_duration_s, "max_gap_s": e.max_gap_s,
               "max_missing": e.max_missing, "axis": e.axis, "event": [e.name, e.kind, t_event]}
    r.step("window", f"window {e.name}", [p.window], [telemetry], wparams,
           lambda: stages.cut_window(telemetry, p.window, event=event, max_gap_s=e.max_gap_s,
                                     max_missing=e.max_missing, catalogue=str(c.path)))
    _spectrum_and_peaks(r, e.name, "telemetry", p.window, p.spectrum, p.peaks, modal=e.modal)

    if e.mpm is not None:
        p.ensemble = _mpm_ensemble(c, e, out, r, p, modes, progress, workers, scheduler)

    match_inputs = [p.peaks] + ([p.mpm_peaks] if p.mpm_peaks else []) + [c.craft]
    r.step("match", f"table {e.table}", [p.table, p.table.with_suffix(".md")], match_inputs,
           {"matching": [c.matching.strategy, c.matching.tolerance, c.matching.n_peaks],
            "references": [ref.__dict__ for ref in e.references], "event": e.name},
           lambda: match_event(c, e, p.peaks, p.mpm_peaks, modes, p.table))
    r.step("verdict", f"verdict {e.name}", [p.verdict, p.verdict.with_suffix(".md")],
           [p.table] + ([p.ensemble] if p.ensemble else []),
           {"modes": modes, "exact_modes": exact_modes, "strategy": c.matching.strategy,
            "model_tolerance": c.matching.model_tolerance, "references": [ref.__dict__ for ref in e.references]},
           lambda: verdict_event(c, e, p.table, modes, exact_modes, p.verdict, p.ensemble))

    rates, spectra = p.figures[:2]
    fig_inputs = [telemetry, p.spectrum] + ([p.mpm, p.mpm_spectrum] if p.mpm else []) + [c.craft]
    r.step("figures", f"figures {e.name}", [rates, spectra], fig_inputs, {"title": e.title, "t_event": t_event},
           lambda: fig.event_figures(e.title, [telemetry] + ([p.mpm] if p.mpm else []),
                                 [p.spectrum] + ([p.mpm_spectrum] if p.mpm_spectrum else []), modes, rates, spectra,
                                 t_event))
    if p.mpm is not None:
        mesh = p.figures[2]
        snapshots = sidecar_paths(p.mpm)["snapshots"]
        r.step("figures", f"figure sail mesh {e.name}", [mesh], [snapshots], {"title": e.title},
               lambda: fig.mesh_figure(snapshots, mesh, f"MPM sail: {e.title}"))
    return p


def _mpm_ensemble(c: Campaign, e: EventSpec, out: Path, r: Runner, p: EventProducts, modes: dict[str, float],
                  progress: bool, workers: int | None, scheduler: str | None) -> Path:
    """The event's MPM runs (member 0 as written, the others perturbed), their windows, spectra, peaks,
    and the table of each mode's spread across them; returns that table's path."""
    base = scenario_of(c, e)
    spec = e.mpm.ensemble
    scenarios = [ens.member_scenario(base, spec, k) for k in range(spec.members)]
    runs = [ens.member_path(p.mpm, k) for k in range(spec.members)]
    items = []
    for k, (sc, run) in enumerate(zip(scenarios, runs, strict=True)):
        side = sidecar_paths(run)
        label = (f"MPM run {e.name} ({sc.name}, resolution {sc.resolution}, {sc.duration_s:g} s"
                 + (f", member {k})" if k else ")"))
        items.append((label, [run, side["snapshots"], side["diag"]], [c.craft, c.scenarios],
                      {"scenario": sc.name, "overrides": e.mpm.overrides, "plume": e.mpm.plume,
                       "perturbation": [sc.perturbation_seed, sc.perturbation_rate_rad_s,
                                        sc.perturbation_deflection_rad, sc.perturbation_asymmetry_rel]}))

    def make(stale: list[int], finished: Callable[[int], None]) -> None:
        if stale == [0] and spec.members == 1:
            on_sample, close = _mpm_progress(scenarios[0].duration_s, progress)
            try:
                ens.run_member(str(c.craft), scenarios[0], str(c.scenarios), e.mpm.plume, str(runs[0]),
                               on_sample=on_sample, report=lambda line: r.report(f"    {line}"))
            finally:
                close()
            return
        jobs = [(str(c.craft), scenarios[i], str(c.scenarios), e.mpm.plume, str(runs[i])) for i in stale]
        ens.run_members(jobs, workers=workers, scheduler=scheduler, report=r.report,
                        on_done=lambda index: finished(stale[index]))

    r.batch("mpm", items, make)
    member_peaks = []
    for k, run in enumerate(runs):
        window, spectrum, peaks = member_files(out, p, k)
        what = "MPM" + (f" member {k}" if k else "")
        mw = {"start_s": e.mpm.window_start_s, "duration_s": e.mpm.window_duration_s}
        r.step("window", f"window {e.name} ({what})", [window], [run], mw,
               lambda run=run, window=window: stages.cut_window(run, window, start_s=e.mpm.window_start_s,
                                                                duration_s=e.mpm.window_duration_s))
        _spectrum_and_peaks(r, e.name, what, window, spectrum, peaks, modal=False)
        member_peaks.append(peaks)
    table = out / "tables" / f"ensemble_{e.name}.csv"

    def stats() -> None:
        read = [stages.read_peaks(path) for path in member_peaks]
        frame = ens.ensemble_stats(e.name, [f for f, _ in read], [float(d["spin_rate_hz"]) for _, d in read],
                                   modes, c.matching.tolerance)
        ens.write_ensemble(frame, table, spec)

    r.step("match", f"ensemble {e.name} ({spec.members} member(s))", [table], member_peaks,
           {"tolerance": c.matching.tolerance, "spec": [spec.members, spec.rate_rad_s, spec.deflection_rad,
                                                         spec.seed]}, stats)
    return table


def member_files(out: Path, p: EventProducts, k: int) -> tuple[Path, Path, Path]:
    """(window, spectrum, peaks JSON) of MPM ensemble member ``k`` of an event (member 0: the event's own)."""
    if k == 0:
        return p.mpm_window, p.mpm_spectrum, p.mpm_peaks
    stem = f"mpm_{p.event.name}.member{k:02d}"
    return out / "windows" / f"{stem}.parquet", out / "spectra" / f"{stem}.parquet", out / "tables" / f"peaks_{stem}.json"


def _spectrum_and_peaks(r: Runner, event: str, what: str, window: Path, spectrum: Path, peaks: Path,
                        modal: bool) -> None:
    r.step("spectrum", f"spectrum {event} ({what})", [spectrum], [window], {},
           lambda: stages.take_spectrum(window, spectrum))
    csv_path = peaks.with_suffix(".csv")

    def make() -> None:
        table, doc = stages.pick_peaks(spectrum, peaks, modal_window=window if modal else None)
        stages.write_peaks(table, doc, csv_path)

    r.step("peaks", f"peaks {event} ({what})", [peaks, csv_path], [spectrum] + ([window] if modal else []),
           {"modal": modal}, make)


def match_event(c: Campaign, e: EventSpec, telemetry_peaks: Path, mpm_peaks: Path | None,
                modes: dict[str, float], dest: Path) -> tuple[Path, Path]:
    """Write the comparison table of one event (CSV and Markdown) from its peaks files."""
    tel, tel_doc = stages.read_peaks(telemetry_peaks)
    sources = [mt.PeakSource(tel_doc.get("source", "flight"), tel, float(tel_doc["spin_rate_hz"]))]
    if mpm_peaks is not None:
        mpm, mpm_doc = stages.read_peaks(mpm_peaks)
        sources.append(mt.PeakSource("mpm", mpm, float(mpm_doc["spin_rate_hz"])))
    table = mt.event_table(e.name, sources, modes, e.references, n_peaks=c.matching.n_peaks,
                           strategy=c.matching.strategy, tolerance=c.matching.tolerance)
    return tables.write_table(table, dest.with_suffix(""), table_caption(c, e, sources[0].source,
                                                                         mpm_peaks is not None))


def verdict_event(c: Campaign, e: EventSpec, table: Path, modes: dict[str, float], exact_modes: dict[str, float],
                  dest: Path, ensemble: Path | None = None) -> tuple[Path, Path]:
    """Write the verdict table of one event (CSV and Markdown) from its comparison table.

    With the event's MPM ensemble table, the MPM column is the members' mean and standard deviation.
    """
    frame, _ = tables.read_table(table)
    mpm = None
    if ensemble is not None:
        mpm = {str(r["mode"]): vd.Estimate(float(r["f_norm_mean"]), float(r["f_norm_std"]), int(r["n"]))
               for _, r in ens.read_ensemble(ensemble).iterrows()}
    try:
        v = vd.verdict_table(frame, modes, exact_modes, strategy=c.matching.strategy,
                             tolerance=c.matching.model_tolerance, references=e.references, mpm=mpm)
    except InputError as exc:
        raise InputError(f"{table}: {exc}; rerun spinsail validate {c.path}") from None
    n = int(v["mpm_n"].max())
    mpm = f"MPM mean +- standard deviation over {n} run(s)" if e.mpm is not None else "no MPM run"
    telemetry = "; ".join(source_label(s) for s in dict.fromkeys(v["telemetry_source"]))
    caption = (f"{c.name}, {e.title}: verdict per mode. Telemetry: {telemetry}; its peak +- 1 sigma "
               f"(telemetry_*), {mpm}, "
               f"FMM (paper form and exact hinged line) [f/f_spin]; consistent "
               f"if |model - telemetry| <= {100 * c.matching.model_tolerance:g} % or <= {vd.N_SIGMA:g} sigma "
               "combined (docs/validation.md); paper_flight_f_norm: the paper's published flight value.")
    return vd.write_verdict(v, dest.with_suffix(""), caption)


def table_caption(c: Campaign, e: EventSpec, telemetry_source: str, with_mpm: bool) -> str:
    label = source_label(telemetry_source)
    cited = sorted({r.citation for r in e.references if r.citation})
    refs = (f"paper_* columns: the published value of the same mode from the same source, for the telemetry "
            f"the paper's flight value ({'; '.join(cited)})."
            if e.references else "No published values for this event.")
    return (f"{c.name}, {e.title}: peaks of {e.axis}. Telemetry: {label}; "
            f"{'MPM run of the same event; ' if with_mpm else 'no MPM run; '}"
            f"FMM of {c.craft.name}. Peaks ranked by height; matched to the {c.matching.strategy} mode within "
            f"{100 * c.matching.tolerance:g} %. {refs}")


def _mode_diagram(c: Campaign, craft, png: Path, csv_path: Path) -> None:
    if c.fmm_table:
        fit = fmm.fit_table2(c.fmm_table)
        nsc, a, source = fit.nsc, fit.i1_over_ix, "fit to the published table"
    else:
        p = fmm.craft_modes(craft).params
        nsc, a, source = p.nsc, p.i1_over_ix, c.craft.name
    rows = fmmtables.mode_sweep(nsc, a, 197)
    fmmtables.write_mode_sweep(rows, csv_path)
    fig.save(fig.mode_diagram(rows, nsc, a, source, c.fmm_table), png, dpi=120)


def event_products(c: Campaign, e: EventSpec, out: Path, telemetry: Path, source: str | None = None
                   ) -> EventProducts:
    """Where the products of one event go (the telemetry's source names its files; default: from its metadata)."""
    source = source if source is not None else read_metadata(telemetry)["source"]
    stem = f"{source}_{e.name}"
    p = EventProducts(e, telemetry, out / "windows" / f"{stem}.parquet", out / "spectra" / f"{stem}.parquet",
                      out / "tables" / f"peaks_{stem}.json", table=out / "tables" / f"{e.table}.csv",
                      verdict=out / "tables" / f"verdict_{e.name}.csv")
    p.figures = [out / "figures" / f"rates_{e.name}.png", out / "figures" / f"spectra_{e.name}.png"]
    if e.mpm is not None:
        p.mpm = out / "mpm" / f"{e.name}.parquet"
        p.mpm_window = out / "windows" / f"mpm_{e.name}.parquet"
        p.mpm_spectrum = out / "spectra" / f"mpm_{e.name}.parquet"
        p.mpm_peaks = out / "tables" / f"peaks_mpm_{e.name}.json"
        p.ensemble = out / "tables" / f"ensemble_{e.name}.csv"
        p.figures.append(out / "figures" / f"sail_mesh_{e.name}.png")
    return p


def campaign_inputs(c: Campaign) -> list[Path]:
    """Every file of the user's that a run of the campaign reads: the campaign file, its craft and
    scenarios, and each telemetry source's raw file and mapping or canonical file."""
    files = [c.path, c.craft, c.scenarios]
    for src in c.telemetry.values():
        files += [p for p in (src.raw, src.mapping, src.canonical) if p is not None]
    return files


def campaign_products(c: Campaign, out: Path) -> list[Path]:
    """Every file a run of the campaign into ``out`` may write, companions and sidecars included
    (not the stamps: :func:`stamp_path` of each product)."""
    from spinsail.ingest.mapping import load_mapping

    files: list[Path] = []
    sources = {}
    for name, src in c.telemetry.items():
        if src.canonical is not None:
            sources[name] = read_metadata(src.canonical)["source"]
        else:
            sources[name] = load_mapping(src.mapping).source
            dest = out / "telemetry" / f"{name}.parquet"
            files += [dest, dest.with_name(f"{name}.quarantine.parquet")]
        files.append(out / "tables" / f"events_detected_{name}.toml")
    for e in c.events:
        p = event_products(c, e, out, telemetry_path(c, e.telemetry, out), sources[e.telemetry])
        files += [p.window, p.spectrum, p.peaks, p.peaks.with_suffix(".csv"), p.table, p.table.with_suffix(".md"),
                  p.verdict, p.verdict.with_suffix(".md"), *p.figures]
        if p.mpm is not None:
            files.append(p.ensemble)
            for k in range(e.mpm.ensemble.members):
                window, spectrum, peaks = member_files(out, p, k)
                run = ens.member_path(p.mpm, k)
                files += [run, *sidecar_paths(run).values(), window, spectrum, peaks, peaks.with_suffix(".csv")]
    files += [out / "tables" / "table2_fmm.csv", out / "tables" / "table2_fmm.md",
              out / "figures" / "fmm_mode_diagram.png", out / "tables" / "fmm_sweep.csv", out / "report.html"]
    return files


def refuse_writing_inputs(products: Sequence[Path], inputs: Sequence[Path]) -> None:
    """Refuse (InputError naming both) a product, or its stamp, that is one of ``inputs`` on disk."""
    for product in products:
        refuse_overwrite_of_inputs([product, stamp_path(Path(product))], *inputs)


def telemetry_path(c: Campaign, name: str, out: Path) -> Path:
    src = c.telemetry[name]
    return src.canonical if src.canonical is not None else out / "telemetry" / f"{name}.parquet"


def collect_products(campaign: str | os.PathLike, out: str | os.PathLike, preset: str | None = None):
    """(campaign, event products, FMM table or None, other figures) of a campaign already run into ``out``."""
    c = load_campaign(campaign, preset)
    out = Path(out)
    products = [event_products(c, e, out, telemetry_path(c, e.telemetry, out)) for e in c.events]
    for p in products:
        for path in [p.table, p.verdict, *p.figures]:
            if not path.is_file():
                raise InputError(f"{path}: missing; run spinsail validate {c.path} --out {out} first")
    fmm_table = out / "tables" / "table2_fmm.csv" if c.fmm_table else None
    diagram = out / "figures" / "fmm_mode_diagram.png"
    return c, products, fmm_table, [diagram] if diagram.is_file() else []
