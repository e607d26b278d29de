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

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from spinsail.core import products
from spinsail.core.errors import InputError
from spinsail.pipeline.compare.match import assign_modes
from spinsail.sim.mpm.scenario import Scenario, with_overrides


@dataclass(frozen=True)
class EnsembleSpec:
    """How many members and how large their perturbations are (1 sigma each)."""

    members: int = 1
    rate_rad_s: float = 0.0  # added to wx and wy [rad/s]
    deflection_rad: float = 0.0  # first-mode slope [rad]
    seed: int = 0
    asymmetry_rel: float = 0.0  # relative error of each quarter panel's fold and each thruster's thrust [1]

    @property
    def perturbed(self) -> bool:
        """Whether members k >= 1 differ from member 0 at all."""
        return bool(self.rate_rad_s or self.deflection_rad or self.asymmetry_rel)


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

    from spinsail.pipeline.campaign.cluster import dask_client

    with dask_client(None if scheduler is not None else min(n_workers, len(jobs)), scheduler) as client:
        index = {client.submit(run_member, *job, key=f"ensemble-{Path(job[4]).name}-{i}", pure=False): i
                 for i, job in enumerate(jobs)}
        rows = []
        for future in as_completed(list(index)):
            rows.append(future.result())
            on_done(index[future])
            report(f"    member done: {Path(rows[-1]['out']).name} ({rows[-1]['wall_s']:.0f} s)")
        return rows


# ---- the members' modes -------------------------------------------------------------------------

ENSEMBLE_COLUMNS = {
    "event": "", "mode": "", "n": "1 (members with a peak for the mode)", "members": "1",
    "f_norm_mean": "f/f_spin", "f_norm_std": "f/f_spin", "f_hz_mean": "Hz", "f_hz_std": "Hz",
    "amplitude_mean": "rad/s", "amplitude_std": "rad/s", "f_norm_nominal": "f/f_spin",
}


def ensemble_stats(event: str, member_peaks: Sequence[pd.DataFrame], spins_hz: Sequence[float],
                   modes: dict[str, float], tolerance: float) -> pd.DataFrame:
    """Per mode: mean, standard deviation (ddof 1) and n of each member's peak for it.

    Each member's peak for a mode is the highest assigned to it (:func:`assign_modes`,
    strategy "highest", within ``tolerance``). ``f_norm_nominal`` is member 0's.
    """
    picked: dict[str, list[tuple[float, float, float]]] = {m: [] for m in modes}
    nominal: dict[str, float] = {m: math.nan for m in modes}
    for k, (peaks, spin) in enumerate(zip(member_peaks, spins_hz, strict=True)):
        a = assign_modes(peaks["f_norm"].to_numpy(), modes, amplitude=peaks["amplitude"].to_numpy(),
                         strategy="highest", tolerance=tolerance)
        for m, i in a.chosen.items():
            if i is not None:
                row = peaks.iloc[i]
                picked[m].append((float(row["f_norm"]), float(row["f_norm"]) * spin, float(row["amplitude"])))
                if k == 0:
                    nominal[m] = float(row["f_norm"])
    rows = []
    for m in modes:
        v = np.array(picked[m]).reshape(-1, 3)
        n = len(v)

        def std(col: int) -> float:
            return float(np.std(v[:, col], ddof=1)) if n > 1 else math.nan

        rows.append({"event": event, "mode": m, "n": n, "members": len(member_peaks),
                     "f_norm_mean": float(v[:, 0].mean()) if n else math.nan, "f_norm_std": std(0),
                     "f_hz_mean": float(v[:, 1].mean()) if n else math.nan, "f_hz_std": std(1),
                     "amplitude_mean": float(v[:, 2].mean()) if n else math.nan, "amplitude_std": std(2),
                     "f_norm_nominal": nominal[m]})
    return pd.DataFrame(rows, columns=list(ENSEMBLE_COLUMNS))


def write_ensemble(table: pd.DataFrame, dest: Path, spec: EnsembleSpec) -> Path:
    """The ensemble table as CSV, with a comment line stating the members and their perturbation."""
    head = (f"MPM ensemble: {spec.members} member(s); member 0 as written, members k >= 1 perturbed with "
            f"1-sigma transverse rate {spec.rate_rad_s:g} rad/s, first-mode slope {spec.deflection_rad:g} rad and "
            f"relative asymmetry {spec.asymmetry_rel:g} (quarter-panel folds, thrusts), "
            f"seeds {spec.seed} + k. Units: "
            + ", ".join(f"{c} [{u}]" for c, u in ENSEMBLE_COLUMNS.items() if u))
    products.write_csv(dest, table, header_comment=head)
    return dest


def read_ensemble(path: Path) -> pd.DataFrame:
    """An ensemble table as :func:`write_ensemble` wrote it."""
    return products.read_csv(path, kind="an ensemble table", hint="rerun spinsail validate")
