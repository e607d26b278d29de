"""`spinsail sweep`: parameter sweeps of MPM runs on dask.distributed (see :mod:`pipeline.campaign.sweep`).

``spinsail sweep SWEEP.toml`` is ``spinsail sweep run SWEEP.toml``.
"""

from __future__ import annotations

import time
from pathlib import Path

import click

from spinsail.core.errors import InputError
from spinsail.core.inputs import output_folder
from spinsail.pipeline.orchestration.cluster import dask_client
from spinsail.pipeline.campaign.sweep import (MODE_KEYS, Sweep, check_sweep, folder_lock, load_sweep, pending_runs,
                                              plan_runs, read_results, run_pending, write_summary)
from spinsail.pipeline.cli import CheckFailed
from spinsail.pipeline.cli import params
from spinsail.pipeline.report import figures

class _SweepGroup(click.Group):
    """A group whose first argument, if it is not a subcommand, is a sweep file for `run`."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and not args[0].startswith("-"):
            args = ["run", *args]
        return super().parse_args(ctx, args)


@click.group(cls=_SweepGroup)
def sweep() -> None:
    """Parameter sweeps of MPM runs: `spinsail sweep SWEEP.toml`, `sweep status`, `sweep plot`."""


def _load(sweep_file: Path, out: Path | None) -> tuple[Sweep, Path]:
    s = load_sweep(sweep_file)
    return s, (out if out is not None else s.out)


@sweep.command("run")
@click.argument("sweep_file", metavar="SWEEP.toml", type=click.Path(path_type=Path))
@click.option("--scheduler", help="Address of an existing dask scheduler (tcp://HOST:PORT) "
                                  "[default: a LocalCluster on this machine].")
@click.option("--workers", type=params.count(1, params.MAX_WORKERS), help="LocalCluster worker processes (1 thread each) [default: one per core].")
@click.option("--out", type=click.Path(path_type=Path), help="Output folder [default: the sweep file's sweep.out].")
@click.option("--retry-failed", is_flag=True, help="Run again the runs whose recorded result is a failure.")
@click.option("--force", is_flag=True, help="Run even beyond the memory and wall-time limits of one MPM run "
                                            "(docs/errors.md).")
@click.option("--no-progress", is_flag=True, help="No progress bar (for logs).")
@click.option("--json", "as_json", is_flag=True, help="Print the counts as JSON.")
def run(sweep_file, scheduler, workers, out, retry_failed, force, no_progress, as_json) -> None:
    """Run every run of SWEEP.toml that has no result yet; write the dataset and the summary.

    Each run is estimated first (memory, wall time) and the sweep refused beyond the limits of
    one MPM run unless --force; a sweep of more than sweep.max_runs runs is refused.
    """
    out_given = out is not None
    s, out = _load(sweep_file, out)
    if workers is not None and workers < 1:
        raise InputError(f"--workers {workers}: give at least 1")
    output_folder(out, "the sweep's output folder", "--out" if out_given else f"{sweep_file}: sweep.out =")
    runs = plan_runs(s)
    if pending_runs(runs, read_results(out), retry_failed):  # a sweep with nothing left to run is not refused
        for res in check_sweep(s, force):
            if not as_json:
                params.LOG.info(f"each run: {res.describe()}")
    with folder_lock(out):
        todo = pending_runs(runs, read_results(out), retry_failed)
        start = time.perf_counter()
        if todo:
            with dask_client(workers, scheduler or None) as client:
                run_pending(client, todo, out, progress=not (no_progress or as_json or params.quiet()), force=force)
        frame = write_summary(s, out)
    counts = {"sweep": s.name, "out": str(out), "runs": len(runs), "ran": len(todo),
              "done": int((frame["status"] == "done").sum()), "failed": int((frame["status"] == "failed").sum()),
              "wall_s": time.perf_counter() - start}
    if as_json:
        params.echo_json(counts)
    else:
        click.echo(f"sweep {s.name}: {counts['runs']} runs, {counts['ran']} run now; done {counts['done']}, "
                   f"failed {counts['failed']}; summary {out / 'summary.parquet'} ({counts['wall_s']:.1f} s wall)")
    if counts["failed"]:
        raise CheckFailed(f"sweep {s.name}: {counts['failed']} of {counts['runs']} runs failed; see "
                          f"spinsail sweep status {sweep_file}, fix and rerun with --retry-failed")


@sweep.command()
@click.argument("sweep_file", metavar="SWEEP.toml", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), help="Output folder [default: the sweep file's sweep.out].")
@click.option("--json", "as_json", is_flag=True, help="Print the status as JSON.")
def status(sweep_file, out, as_json) -> None:
    """How many runs of SWEEP.toml are done, failed (with the error) or still pending."""
    s, out = _load(sweep_file, out)
    runs = plan_runs(s)
    results = read_results(out)
    rows = []
    for r in runs:
        res = results.get(r.run_id)
        rows.append({"run_id": r.run_id, **r.params, "status": res["status"] if res else "pending",
                     "error": (res or {}).get("error", ""), "wall_s": (res or {}).get("wall_s")})
    counts = {k: sum(row["status"] == k for row in rows) for k in ("done", "failed", "pending")}
    if as_json:
        params.echo_json({"sweep": s.name, "out": str(out), "runs": len(runs), **counts, "rows": rows})
        return
    click.echo(f"sweep {s.name} ({out}): {len(runs)} runs: done {counts['done']}, failed {counts['failed']}, "
               f"pending {counts['pending']}{_stale_note(s, out)}")
    keys = [p.key for p in s.parameters]
    for row in rows:
        values = "  ".join(f"{k} = {row[k]:<10g}" for k in keys)
        wall = f"{row['wall_s']:.1f} s wall" if row["wall_s"] is not None else ""
        click.echo(f"  {row['run_id']}  {values}  {row['status']:<8} {wall}  {row['error']}")


def _stale_note(s: Sweep, out: Path) -> str:
    """A note on results in ``out`` that belong to no run of ``s`` (its config or scenario changed)."""
    ids = {r.run_id for r in plan_runs(s)}
    stale = [rid for rid in read_results(out) if rid not in ids]
    return (f" ({len(stale)} results there are of an earlier base config or scenario: run ids hash both)"
            if stale else "")


@sweep.command()
@click.argument("sweep_file", metavar="SWEEP.toml", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), help="Sweep output folder [default: sweep.out].")
@click.option("--figure", type=click.Path(path_type=Path),
              help=f"PNG to write [default: outputs/figures/sweep_NAME.png {params.CWD}].")
def plot(sweep_file, out, figure) -> None:
    """Measured B0, B1, B2 [f / spin] against each varied parameter, the FMM prediction as lines."""
    s, out = _load(sweep_file, out)
    frame = write_summary(s, out)
    if not (frame["status"] == "done").any():
        raise InputError(f"{out}: no finished runs of sweep {s.name}{_stale_note(s, out)}; "
                         f"run `spinsail sweep {sweep_file}` first")
    figure = figure or Path("outputs") / "figures" / f"sweep_{s.name}.png"
    figures.save(figures.sweep_modes(frame, [p.key for p in s.parameters], s.name, MODE_KEYS), figure, dpi=120)
    click.echo(f"wrote {figure}")
