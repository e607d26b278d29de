"""The verdict stage of a campaign: per mode, does each model explain the telemetry's peak.

Called with the plain values it uses, its caption's included (see :mod:`.match`); the ensemble
table is read through :mod:`spinsail.pipeline.campaign.ensemble_table`, which imports nothing of
the MPM, so a change to the MPM's code does not make a verdict stale.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from spinsail.core.errors import InputError
from spinsail.core.telemetry import source_label
from spinsail.pipeline.campaign.ensemble_table import read_ensemble
from spinsail.pipeline.compare import match, tables, verdict
from spinsail.pipeline.validation.steps.match import lines_caption


def verdict_event(campaign_name: str, campaign_file: Path, title: str, strategy: str, model_tolerance: float,
                  references: Sequence[match.Reference], lines: Mapping[str, float], has_mpm: bool, table: Path,
                  modes: dict[str, float], exact_modes: dict[str, float], dest: Path,
                  ensemble_table: Path | None = None, mpm_pending: bool = False) -> tuple[Path, Path]:
    """Write the verdict table of one event (CSV and Markdown) from its comparison table.

    With the event's MPM ensemble table, the MPM column is the members' mean and standard deviation;
    ``mpm_pending``: a first verdict, written while the event's MPM runs are still running.
    """
    frame, _ = tables.read_table(table)
    mpm = None
    if ensemble_table is not None:
        mpm = {str(r["mode"]): verdict.Estimate(float(r["f_norm_mean"]), float(r["f_norm_std"]), int(r["n"]))
               for _, r in read_ensemble(ensemble_table).iterrows()}
    try:
        v = verdict.verdict_table(frame, modes, exact_modes, strategy=strategy, tolerance=model_tolerance,
                                  references=tuple(references), mpm=mpm, lines=dict(lines))
    except InputError as exc:
        raise InputError(f"{table}: {exc}; rerun spinsail validate {campaign_file}") from None
    n = int(v["mpm_n"].max())
    mpm_words = ("MPM runs still running (this table is written again when they finish)" if mpm_pending
                 else f"MPM mean +- standard deviation over {n} run(s)" if has_mpm else "no MPM run")
    telemetry = "; ".join(source_label(s) for s in dict.fromkeys(v["telemetry_source"]))
    caption = (f"{campaign_name}, {title}: verdict per mode. Telemetry: {telemetry}; its peak +- 1 sigma "
               f"(telemetry_*), {mpm_words}, "
               f"FMM (paper form and exact hinged line) [f/f_spin]; consistent "
               f"if |model - telemetry| <= {100 * model_tolerance:g} % or <= {verdict.N_SIGMA:g} sigma "
               "combined (docs/validation.md); paper_flight_f_norm: the paper's published flight value."
               + (" An expected line's value stands in both FMM columns." if lines else "")
               + lines_caption(lines))
    return verdict.write_verdict(v, dest.with_suffix(""), caption)
