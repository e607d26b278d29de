"""`spinsail figures` and `spinsail report`: the pictures of an event and a campaign's HTML report."""

from __future__ import annotations

from pathlib import Path

import click

from spinsail.pipeline.cli import params
from spinsail.pipeline.report.bands import BAND_OVER_HIGHEST_MODE
from spinsail.pipeline.report.figures import DEFAULT_RATE_UNIT, RATE_UNITS, event_figures, mesh_figure
from spinsail.pipeline.report.report import campaign_report
from spinsail.pipeline.validation.validate import collect_products, track_products
from spinsail.sim import fmm
from spinsail.sim.config import load_config


@click.group(name="figures")
def figures() -> None:
    """Figures: body rates and wx spectra of an event (like the paper's Figs. 7, 8, 14, 15), the sail mesh."""


@figures.command("event")
@click.option("--name", type=params.NAME, required=True,
              help="Event name: the figures are rates_NAME.png and spectra_NAME.png.")
@click.option("--title", help="Words for the figure titles [default: the event name].")
@click.option("--telemetry", "telemetry", type=click.Path(path_type=Path), multiple=True, required=True,
              help="Canonical telemetry files (t [s], rates [rad/s]) to plot; repeat for telemetry and MPM.")
@click.option("--spectrum", "spectra", type=click.Path(path_type=Path), multiple=True, required=True,
              help="Spectrum files of the same event (from spinsail spectrum); repeat per source.")
@click.option("--config", type=click.Path(path_type=Path), required=True,
              help="Spacecraft config whose FMM modes are marked on the spectra.")
@click.option("--event-time-s", type=params.ANY, help="Event time [s since the telemetry epoch], drawn as a line.")
@click.option("--f-max-hz", type=params.POSITIVE, default=None,
              help=f"Upper end of the spectra [Hz] [default: {BAND_OVER_HIGHEST_MODE:g} times the highest FMM mode].")
@click.option("--rate-unit", type=click.Choice(sorted(RATE_UNITS)), default=DEFAULT_RATE_UNIT, show_default=True,
              help="The unit of the rates and of their spectra' amplitudes, one for both figures.")
@click.option("--out-dir", type=click.Path(path_type=Path), **params.cwd_default("outputs/figures"))
@click.option("--json", "as_json", is_flag=True, help="Print the figures written as JSON.")
def event_cmd(name, title, telemetry, spectra, config, event_time_s, f_max_hz, rate_unit, out_dir, as_json) -> None:
    """Body rates through an event and the wx spectra with B0, B1, B2 marked."""
    modes = fmm.mode_dict(fmm.craft_modes(load_config(config)), str(config))
    rates, specs = event_figures(title or name, telemetry, spectra, modes, out_dir / f"rates_{name}.png",
                                 out_dir / f"spectra_{name}.png", event_time_s, f_max_hz, rate_unit=rate_unit)
    _written({"event": name, "rates": str(rates), "spectra": str(specs)}, as_json)


def _written(doc: dict, as_json: bool) -> None:
    """What a command wrote: a JSON object of name -> path, or a line ``wrote PATH, ...`` (informational)."""
    if as_json:
        params.echo_json(doc, indent=2, sort_keys=True)
    else:
        params.LOG.info("wrote " + ", ".join(v for k, v in doc.items() if k not in ("event", "campaign")))


@figures.command("mesh")
@click.argument("snapshots", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), required=True, help="PNG to write.")
@click.option("--title", default="MPM sail", show_default=True, help="Figure title.")
@click.option("--count", type=click.IntRange(1, 12), default=4, show_default=True,
              help="How many snapshots to draw, evenly spread.")
@click.option("--json", "as_json", is_flag=True, help="Print the figure written as JSON.")
def mesh_cmd(snapshots, out, title, count, as_json) -> None:
    """The sail mesh at a few instants of an MPM run (snapshots .npz from spinsail mpm run)."""
    _written({"mesh": str(mesh_figure(snapshots, out, title, count))}, as_json)


@click.command()
@click.argument("campaign", type=click.Path(path_type=Path))
@click.option("--preset", help="The campaign preset the products were made with.")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), **params.cwd_default("outputs"),
              help="The folder spinsail validate wrote; the report goes to OUT/report.html.")
@click.option("--note", "notes", multiple=True, help="Extra provenance lines.")
@click.option("--json", "as_json", is_flag=True, help="Print the report written as JSON.")
def report(campaign, preset, out_dir, notes, as_json) -> None:
    """One self-contained HTML report of a campaign's products: tables, figures, configuration, provenance."""
    c, products, fmm_table, extra = collect_products(campaign, out_dir, preset)
    from spinsail.pipeline.campaign.catalog import report_path

    tracks = [t for t in track_products(c, out_dir) if all(p.is_file() for p in t[1:])]
    dest = campaign_report(c, products, fmm_table, extra, report_path(out_dir), notes, tracks=tracks)
    _written({"campaign": c.name, "report": str(dest)}, as_json)
