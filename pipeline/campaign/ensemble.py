"""MPM ensembles: N runs of one event that differ by small physical perturbations of the start.

Member 0 is the scenario as written (the run the comparison table shows); member k >= 1
adds, seeded by ``seed + k``, a transverse rate to wx and wy, a first-mode deflection at
a random azimuth and an asymmetry (each quarter panel's fold of a gathered start, each
thruster's thrust in a firing, scaled by 1 + a relative error), each drawn from a normal
distribution of the stated standard deviation
(:class:`spinsail.sim.mpm.scenario.Scenario`'s ``perturbation_*`` keys). The spread of a
mode's frequency across the members is how well the MPM determines it: it includes the
run's sensitivity to its start and to rounding, which one deterministic run cannot show.

Members run as tasks on dask.distributed (a LocalCluster of one-thread workers, one per
core, or an existing scheduler), or one after the other in this process for one worker.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from spinsail.core.errors import InputError
from spinsail.pipeline.campaign.ensemble_table import (ENSEMBLE_COLUMNS, EnsembleSpec, ensemble_stats, read_ensemble,
                                                       write_ensemble)
from spinsail.sim.mpm.scenario import Scenario, with_overrides

# The members' table lives in ensemble_table, which imports nothing of the MPM: the stages that
# read or write it (ensemble table, verdict) do not rerun when the MPM's code changes.
__all__ = ["ENSEMBLE_COLUMNS", "EnsembleSpec", "ensemble_stats", "member_path", "member_scenario", "read_ensemble",
           "run_member", "run_members", "write_ensemble"]


def member_scenario(base: Scenario, spec: EnsembleSpec, k: int) -> Scenario:
    """Member k's scenario: the base for k = 0, else the base with member k's perturbation."""
    if k == 0:
        return base
    return with_overrides(base, perturbation_seed=spec.seed + k, perturbation_rate_rad_s=spec.rate_rad_s,
                          perturbation_deflection_rad=spec.deflection_rad,
                          perturbation_asymmetry_rel=spec.asymmetry_rel)


def member_path(run: Path, k: int) -> Path:
    """Where member k's telemetry goes: the run's own path for k = 0, RUN.memberKK.parquet beside it else."""
    run = Path(run)
    return run if k == 0 else run.with_name(f"{run.stem}.member{k:02d}{run.suffix}")


def run_member(config: str, scenario: Scenario, scenarios: str, plume: bool, out: str, *,
               on_sample: Callable[[float], None] | None = None,
               report: Callable[[str], None] | None = None) -> dict:
    """One member's MPM run into ``out`` (a task a dask worker runs); returns its wall time [s].

    ``on_sample`` and ``report`` are :func:`spinsail.sim.mpm.stage.run_scenario`'s (a progress bar
    and the run's header lines, for a run in this process).
    """
    from spinsail.sim.mpm.stage import RunDiverged, RunInterrupted, run_scenario

    start = time.perf_counter()
    try:
        run_scenario(config, scenario, scenarios, out, plume=plume, on_sample=on_sample, report=report)
    except RunDiverged as exc:
        perturbed = bool(scenario.perturbation_rate_rad_s or scenario.perturbation_deflection_rad
                         or scenario.perturbation_asymmetry_rel)
        which = f" (seed {scenario.perturbation_seed})" if perturbed else ""
        raise InputError(f"MPM run {scenario.name}{which}: {exc}; reduce the step (safety_factor), the stiffness "
                         "or the perturbation") from None
    except RunInterrupted:
        raise KeyboardInterrupt from None  # a campaign reruns a member from its start: its checkpoint is not used
    return {"out": out, "wall_s": time.perf_counter() - start}


def run_members(jobs: Sequence[tuple], *, workers: int | None = None, scheduler: str | None = None,
                report: Callable[[str], None] = lambda line: None,
                on_done: Callable[[int], None] = lambda index: None) -> list[dict]:
    """Run ``run_member(*job)`` for every job: in this process for one worker, else on dask.

    Parameters
    ----------
    jobs : argument tuples of :func:`run_member`.
    workers : LocalCluster worker processes (one thread each); None: one per core.
    scheduler : address of an existing dask scheduler (tcp://HOST:PORT) instead of a LocalCluster.
    on_done : called with a job's index in ``jobs`` as soon as its member's files are complete, so that
        a campaign stamps it then: members done before a Ctrl-C or a kill are not run again.
    """
    n_workers = workers or os.cpu_count() or 1
    if scheduler is None and (n_workers == 1 or len(jobs) == 1):
        rows = []
        for index, job in enumerate(jobs):
            rows.append(run_member(*job))
            on_done(index)
            report(f"    member done: {Path(job[4]).name} ({rows[-1]['wall_s']:.0f} s)")
        return rows
    from dask.distributed import as_completed

    from spinsail.pipeline.orchestration.cluster import dask_client

    with dask_client(None if scheduler is not None else min(n_workers, len(jobs)), scheduler) as client:
        index = {client.submit(run_member, *job, key=f"ensemble-{Path(job[4]).name}-{i}", pure=False): i
                 for i, job in enumerate(jobs)}
        rows = []
        for future in as_completed(list(index)):
            rows.append(future.result())
            on_done(index[future])
            report(f"    member done: {Path(rows[-1]['out']).name} ({rows[-1]['wall_s']:.0f} s)")
        return rows
