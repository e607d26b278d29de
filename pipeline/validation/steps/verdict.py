"""The verdict stage of a campaign: per mode, does each model explain the telemetry's peak."""

from __future__ import annotations

from pathlib import Path

from spinsail.core.errors import InputError
from spinsail.ingest.canonical import source_label
from spinsail.pipeline.campaign import ensemble
from spinsail.pipeline.campaign.campaign import Campaign, CampaignEvent
from spinsail.pipeline.compare import tables, verdict
from spinsail.pipeline.validation.steps.match import lines_caption


def verdict_event(c: Campaign, e: CampaignEvent, table: Path, modes: dict[str, float], exact_modes: dict[str, float],
                  dest: Path, ensemble_table: Path | None = None) -> tuple[Path, Path]:
    """Write the verdict table of one event (CSV and Markdown) from its comparison table.

    With the event's MPM ensemble table, the MPM column is the members' mean and standard deviation.
    """
    frame, _ = tables.read_table(table)
    mpm = None
    if ensemble_table is not None:
        mpm = {str(r["mode"]): verdict.Estimate(float(r["f_norm_mean"]), float(r["f_norm_std"]), int(r["n"]))
               for _, r in ensemble.read_ensemble(ensemble_table).iterrows()}
    try:
        v = verdict.verdict_table(frame, modes, exact_modes, strategy=c.matching.strategy,
                                  tolerance=c.matching.model_tolerance, references=e.references, mpm=mpm,
                                  lines=e.line_values())
    except InputError as exc:
        raise InputError(f"{table}: {exc}; rerun spinsail validate {c.path}") from None
    n = int(v["mpm_n"].max())
    mpm = f"MPM mean +- standard deviation over {n} run(s)" if e.mpm is not None else "no MPM run"
    telemetry = "; ".join(source_label(s) for s in dict.fromkeys(v["telemetry_source"]))
    caption = (f"{c.name}, {e.title}: verdict per mode. Telemetry: {telemetry}; its peak +- 1 sigma "
               f"(telemetry_*), {mpm}, "
               f"FMM (paper form and exact hinged line) [f/f_spin]; consistent "
               f"if |model - telemetry| <= {100 * c.matching.model_tolerance:g} % or <= {verdict.N_SIGMA:g} sigma "
               "combined (docs/validation.md); paper_flight_f_norm: the paper's published flight value."
               + (" An expected line's value stands in both FMM columns." if e.expected_lines else "")
               + lines_caption(e))
    return verdict.write_verdict(v, dest.with_suffix(""), caption)
