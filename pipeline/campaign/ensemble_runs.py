"""A list of MPM ensemble members run alone, through the stage runner: the one dask loop that
``spinsail validate`` uses, here without a campaign (the ensemble benchmark).

Kept apart from :mod:`spinsail.pipeline.campaign.ensemble`, which the campaign's MPM stage imports:
that stage's code must not include the runner's.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from spinsail.pipeline.campaign import ensemble
from spinsail.sim.mpm.scenario import Scenario


def member_stage(config: str, scenario: Scenario, scenarios: str, plume: bool, dest: str) -> None:
    """One member's run as a stage function (:func:`ensemble.run_member`, looked up at call time)."""
    ensemble.run_member(config, scenario, scenarios, plume, dest)


def run_members(jobs: Sequence[tuple], *, workers: int | None = None, scheduler: str | None = None,
                report: Callable[[str], None] = lambda line: None) -> list[dict]:
    """Run ``ensemble.run_member(*job)`` for every job through the stage runner (the one dask loop of
    ``spinsail validate``): in this process for one worker, else on dask; every member runs (forced).

    Parameters
    ----------
    jobs : argument tuples of :func:`ensemble.run_member` (config, scenario, scenarios, plume, out).
    workers : LocalCluster worker processes (one thread each); None: one per core.
    scheduler : address of an existing dask scheduler (tcp://HOST:PORT) instead of a LocalCluster.
    report : the runner's lines (a ``[k/N]`` counter, each member's progress).

    Returns
    -------
    list of dict
        ``{"out", "wall_s"}`` of each job, in the order of ``jobs``.
    """
    from spinsail.pipeline.orchestration.runner import Runner, Stage
    from spinsail.sim.mpm.stage import sidecar_paths

    stages = []
    for config, scenario, scenarios, plume, out in jobs:
        side = sidecar_paths(Path(out))
        stages.append(Stage("mpm", f"MPM member {Path(out).name}", member_stage,
                            {"config": config, "scenario": scenario, "scenarios": scenarios, "plume": plume,
                             "dest": out}, (), (Path(out), side["snapshots"], side["diag"]), heavy=True))
    runner = Runner(report, force=True)
    runner.run(stages, workers=workers, scheduler=scheduler)
    return [{"out": str(job[4]), "wall_s": record.wall_s} for job, record in zip(jobs, runner.records, strict=True)]
