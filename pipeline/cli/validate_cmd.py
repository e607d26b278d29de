"""`spinsail validate`: every stage of a campaign, for every event, rerunning only what is stale."""

from __future__ import annotations

import json
import os
from pathlib import Path

import click

from spinsail.pipeline import verdict as vd
from spinsail.pipeline.cli import params as P
from spinsail.pipeline.report import verdict_summary
from spinsail.pipeline.validate import run_campaign


@click.command()
@click.argument("campaign", type=click.Path(path_type=Path))
@click.option("--preset", help="Campaign preset to apply (e.g. full, ci) [default: the campaign as written].")
@click.option("--out", type=click.Path(path_type=Path), default=Path("outputs"), show_default=True,
              help="Output folder: telemetry/, windows/, spectra/, mpm/, tables/, figures/, report.html.")
@click.option("--force", is_flag=True, help="Run every stage, even those that are up to date.")
@click.option("--no-progress", is_flag=True, help="No progress bar for MPM runs (plain lines, for logs).")
@click.option("--workers", type=P.count(1, P.MAX_WORKERS),
              help="Worker processes for MPM ensemble members (one thread each) [default: one per core].")
@click.option("--scheduler", help="Address of an existing dask scheduler (tcp://HOST:PORT) for the MPM ensemble "
                                  "members, instead of workers on this machine.")
@click.option("--note", "notes", multiple=True, help="Extra provenance line for the report.")
@click.option("--json", "as_json", is_flag=True, help="Print what ran and the products as JSON at the end.")
def validate(campaign, preset, out, force, no_progress, workers, scheduler, notes, as_json) -> None:
    """Run CAMPAIGN (a campaign TOML, see docs/campaigns.md): ingest -> events -> window -> spectrum ->
    peaks -> MPM runs -> match -> tables -> verdicts -> figures -> report.

    A stage runs only when its inputs, parameters or code changed since it last ran.
    """
    progress = not no_progress and not as_json and not os.environ.get("CI")
    result = run_campaign(campaign, out, preset=preset, report=(lambda line: None) if as_json else click.echo,
                          progress=progress, force=force, notes=notes, workers=workers, scheduler=scheduler)
    ran = result.runner.ran
    if as_json:
        click.echo(json.dumps({"campaign": result.campaign.name, "preset": result.campaign.preset or None,
                               "ran": ran, "up_to_date": len(result.runner.records) - len(ran),
                               "tables": [str(p) for p in result.tables],
                               "verdicts": [str(p) for p in result.verdicts], "report": str(result.report)},
                              indent=2))
        return
    click.echo(f"{result.campaign.name}: {len(ran)} stage(s) ran, "
               f"{len(result.runner.records) - len(ran)} up to date; tables: "
               + ", ".join(str(p) for p in result.tables) + f"; report: {result.report}")
    for e in result.events:
        v, _ = vd.read_verdict(e.verdict)
        click.echo(f"{e.event.name}: {verdict_summary(v, e.mpm is not None)} ({e.verdict})")
