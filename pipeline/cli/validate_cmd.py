"""`spinsail validate`: every stage of a campaign, for every event, rerunning only what is stale."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from typing import TYPE_CHECKING

import click

from spinsail.core.inputs import input_file
from spinsail.pipeline.cli import params

if TYPE_CHECKING:
    from spinsail.pipeline.validation.validate import CampaignPlan


def plan_lines(plan: CampaignPlan) -> list[str]:
    """The plan in words: one line per stage (what would run and why, or up to date), then a count."""
    lines = [f"{plan.campaign.name}: plan for {plan.out} (nothing runs)"]
    for i, decision in enumerate(plan.decisions, 1):
        lines.append(f"[{i}] {decision.stage.label}: " + (f"would run ({decision.reason})" if decision.reason
                                                          else "up to date"))
    lines.append(f"{plan.campaign.name}: {len(plan.to_run)} stage(s) would run, "
                 f"{len(plan.decisions) - len(plan.to_run)} up to date")
    return lines


def plan_json(plan: CampaignPlan) -> str:
    return params.json_text({"campaign": plan.campaign.name, "preset": plan.campaign.preset or None,
                             "stages": [{"stage": d.stage.label, "kind": d.stage.kind,
                                         "product": str(d.stage.outputs[0]), "runs": d.reason is not None,
                                         "reason": d.reason} for d in plan.decisions]}, indent=2)


@click.command()
@click.argument("campaign", type=click.Path(path_type=Path))
@click.option("--preset", help="Campaign preset to apply (e.g. full, ci) [default: the campaign as written].")
@click.option("--out", type=click.Path(path_type=Path), **params.cwd_default("outputs"),
              help="Output folder: telemetry/, windows/, spectra/, mpm/, tables/, figures/, report.html.")
@click.option("--force", is_flag=True, help="Run every stage, even those that are up to date.")
@click.option("--dry-run", is_flag=True, help="Print the plan (each stage: would it run, and why) and run nothing.")
@click.option("--no-progress", is_flag=True, help="Plain lines of the MPM runs' progress instead of a bar per "
                                                "running member (the default with CI set or no terminal).")
@click.option("--workers", type=params.count(1, params.MAX_WORKERS),
              help="Worker processes for the stages (one thread each); 1 runs them in this process, in order "
                   "[default: one per core].")
@click.option("--scheduler", help="Address of an existing dask scheduler (tcp://HOST:PORT) for the stages, "
                                  "instead of workers on this machine.")
@click.option("--note", "notes", multiple=True, help="Extra provenance line for the report.")
@click.option("--json", "as_json", is_flag=True, help="Print what ran (or the plan) and the products as JSON.")
def validate(campaign, preset, out, force, dry_run, no_progress, workers, scheduler, notes, as_json) -> None:
    """Run CAMPAIGN (a campaign TOML, see docs/campaigns.md): ingest -> events -> window -> spectrum ->
    peaks -> MPM runs -> match -> tables -> verdicts -> figures -> report.

    The whole campaign is checked before any stage runs. A stage runs only when its inputs, parameters
    or code changed since it last ran, or a product of it is missing or damaged.
    """
    # A missing or unreadable campaign file is refused before pandas, numba and dask are imported.
    input_file(campaign, "campaign")
    from spinsail.pipeline.compare import verdict
    from spinsail.pipeline.report.report import verdict_summary
    from spinsail.pipeline.validation.validate import plan_campaign, run_campaign

    if dry_run:
        plan = plan_campaign(campaign, out, preset=preset, force=force, notes=notes)
        click.echo(plan_json(plan) if as_json else "\n".join(plan_lines(plan)))
        return
    # bars for a person at a terminal; plain lines in CI logs, pipes and files
    progress = (not no_progress and not as_json and not os.environ.get("CI") and not params.quiet()
                and sys.stderr.isatty())
    result = run_campaign(campaign, out, preset=preset, report=(lambda line: None) if as_json else params.LOG.info,
                          progress=progress, force=force, notes=notes, workers=workers, scheduler=scheduler)
    ran = result.runner.ran
    if as_json:
        params.echo_json({"campaign": result.campaign.name, "preset": result.campaign.preset or None,
                          "ran": ran, "up_to_date": len(result.runner.records) - len(ran),
                          "tables": [str(p) for p in result.tables],
                          "verdicts": [str(p) for p in result.verdicts], "report": str(result.report)}, indent=2)
        return
    click.echo(f"{result.campaign.name}: {len(ran)} stage(s) ran, "
               f"{len(result.runner.records) - len(ran)} up to date; tables: "
               + ", ".join(str(p) for p in result.tables) + f"; report: {result.report}")
    for e in result.events:
        table, _ = verdict.read_verdict(e.verdict)
        click.echo(f"{e.event.name}: {verdict_summary(table, e.mpm is not None)} ({e.verdict})")
