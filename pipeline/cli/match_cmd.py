"""`spinsail match`: peaks of telemetry and MPM against the FMM modes, in the comparison table of one event."""

from __future__ import annotations

from pathlib import Path

import click

from spinsail.core.errors import InputError
from spinsail.core.telemetry import DEFAULT_SOURCE
from spinsail.pipeline.analysis import chain
from spinsail.pipeline.campaign.campaign import load_campaign
from spinsail.pipeline.cli import params
from spinsail.pipeline.compare import tables
from spinsail.pipeline.compare.match import DEFAULT_STRATEGY, DEFAULT_TOLERANCE, STRATEGIES, PeakSource, event_table
from spinsail.sim import fmm
from spinsail.sim.config import load_config


@click.command()
@click.option("--event", "event_name", type=params.NAME, required=True,
              help="Event name: with --campaign, an event of the campaign (its references and matching rule).")
@click.option("--telemetry", "telemetry_peaks", type=click.Path(path_type=Path), required=True,
              help="Peaks JSON of the telemetry window (flight or surrogate), from spinsail peaks.")
@click.option("--mpm", "mpm_peaks", type=click.Path(path_type=Path),
              help="Peaks JSON of the MPM run of the same event, from spinsail peaks.")
@click.option("--campaign", type=click.Path(path_type=Path),
              help="Campaign TOML: the craft config, the event's published values, the matching rule, the table name.")
@click.option("--config", type=click.Path(path_type=Path),
              help="Spacecraft config whose FMM modes the peaks are matched against [default: the campaign's].")
@click.option("--exact", is_flag=True, help="Use the exact hinged-line FMM (flap inertia I3) instead of the paper's.")
@click.option("--n-peaks", type=params.count(1), help="Highest peaks per source in the table [default 3].")
@click.option("--strategy", type=click.Choice(STRATEGIES), help="Which labelled peak stands for a mode.")
@click.option("--tolerance", type=params.FiniteFloat(0.0, 0.5, min_open=True),
              help=f"Largest relative distance |f - B| / B at which a peak is matched to mode B "
                   f"[default {DEFAULT_TOLERANCE:g}].")
@click.option("--out-dir", type=click.Path(path_type=Path), **params.cwd_default("outputs/tables"))
@click.option("--json", "as_json", is_flag=True, help="Print the table as JSON records.")
def match(event_name, telemetry_peaks, mpm_peaks, campaign, config, exact, n_peaks, strategy, tolerance, out_dir,
          as_json) -> None:
    """Match peaks to the FMM modes B0, B1, B2 and write EVENT's comparison table (CSV and Markdown).

    The table is named after the event (or the campaign event's `table`).
    """
    references, stem, title = (), event_name, event_name
    rule = DEFAULT_STRATEGY, DEFAULT_TOLERANCE, 3
    if campaign is not None:
        c = load_campaign(campaign)
        e = c.event(event_name)
        references, stem, title = e.references, e.table, e.title
        rule = c.matching.strategy, c.matching.tolerance, c.matching.n_peaks
        config = config or c.craft
    if config is None:
        raise InputError("give --config (a spacecraft TOML) or --campaign")
    modes = fmm.mode_dict(fmm.craft_modes(load_config(config), exact=exact), str(config))
    tel, tel_doc = chain.read_peaks(telemetry_peaks)
    sources = [PeakSource(tel_doc.get("source", DEFAULT_SOURCE), tel, float(tel_doc["spin_rate_hz"]))]
    if mpm_peaks is not None:
        mpm, mpm_doc = chain.read_peaks(mpm_peaks)
        sources.append(PeakSource("mpm", mpm, float(mpm_doc["spin_rate_hz"])))
    strategy, tolerance, n_peaks = strategy or rule[0], tolerance or rule[1], n_peaks or rule[2]
    table = event_table(event_name, sources, modes, references, n_peaks=n_peaks, strategy=strategy,
                        tolerance=tolerance)
    caption = (f"{title}: telemetry {sources[0].source}{', MPM' if mpm_peaks else ''}; FMM of {Path(config).name}"
               f"{' (exact hinged-line form)' if exact else ''}; peaks matched to the {strategy} mode within "
               f"{100 * tolerance:g} %." + (" paper_* columns: published values." if references else ""))
    csv_path, md_path = tables.write_table(table, out_dir / stem, caption)
    if as_json:
        params.echo_json(table.to_dict(orient="records"), indent=2)
        return
    shown = table[["source", "rank", "f_hz", "f_norm", "mode", "dev_from_mode_pct", "paper_f_norm",
                   "dev_from_paper_pct"]]
    click.echo(caption)
    click.echo(shown.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    click.echo(f"wrote {csv_path}, {md_path}")
