"""MPM ensembles: N runs of one event that differ by small physical perturbations of the start.

Member 0 is the scenario as written but at the real stiffness (``stiffness_scale`` and
``tether_stiffness_scale`` 1): the run the comparison table shows. Members k >= 1 keep the
scenario's stiffness, which may be reduced to shorten the step; they then come with a
reference run, member 0 at the members' stiffness (:data:`REFERENCE`), and the shift of each
mode between member 0 and its reference is measured, added to the ensemble's mean and, in
quadrature, to its spread (:func:`ensemble_stats`). Member k >= 1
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

    real_stiffness: bool = True  # member 0 at stiffness_scale = tether_stiffness_scale = 1

    @property
    def perturbed(self) -> bool:
        """Whether members k >= 1 differ from member 0 at all."""
        return bool(self.rate_rad_s or self.deflection_rad or self.asymmetry_rel)


# Member 0 at the members' stiffness: the run whose modes, against member 0's, measure the
# stiffness shift. Its index in member_scenario and member_path.
REFERENCE = -1


def needs_reference(base: Scenario, spec: EnsembleSpec) -> bool:
    """Whether the ensemble needs :data:`REFERENCE`: member 0 runs at the real stiffness and the
    scenario (so the perturbed members, or a one-member ensemble's own stiffness check) at another."""
    return spec.real_stiffness and (base.stiffness_scale != 1.0 or base.tether_stiffness_scale != 1.0)


def member_scenario(base: Scenario, spec: EnsembleSpec, k: int) -> Scenario:
    """Member k's scenario: for k = 0 the base at the real stiffness (``spec.real_stiffness``), for
    :data:`REFERENCE` the base as written, else the base with member k's perturbation."""
    if k == 0:
        return with_overrides(base, stiffness_scale=1.0, tether_stiffness_scale=1.0) if spec.real_stiffness else base
    if k == REFERENCE:
        return base
    return with_overrides(base, perturbation_seed=spec.seed + k, perturbation_rate_rad_s=spec.rate_rad_s,
                          perturbation_deflection_rad=spec.deflection_rad,
                          perturbation_asymmetry_rel=spec.asymmetry_rel)


def member_path(run: Path, k: int) -> Path:
    """Where member k's telemetry goes: the run's own path for k = 0, RUN.memberKK.parquet beside it else
    (RUN.reference.parquet for :data:`REFERENCE`)."""
    run = Path(run)
    if k == REFERENCE:
        return run.with_name(f"{run.stem}.reference{run.suffix}")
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
    "f_norm_spread": "f/f_spin", "f_norm_stiffness_shift": "f/f_spin", "f_hz_stiffness_shift": "Hz",
}


def _mode_peaks(peaks: pd.DataFrame, spin: float, modes: dict[str, float], tolerance: float
                ) -> dict[str, tuple[float, float, float] | None]:
    """Each mode's peak in one member: (f_norm, f [Hz], amplitude), the highest assigned to it."""
    a = assign_modes(peaks["f_norm"].to_numpy(), modes, amplitude=peaks["amplitude"].to_numpy(),
                     strategy="highest", tolerance=tolerance)
    out: dict[str, tuple[float, float, float] | None] = {}
    for m, i in a.chosen.items():
        row = None if i is None else peaks.iloc[i]
        out[m] = None if row is None else (float(row["f_norm"]), float(row["f_norm"]) * spin, float(row["amplitude"]))
    return out


def ensemble_stats(event: str, member_peaks: Sequence[pd.DataFrame], spins_hz: Sequence[float],
                   modes: dict[str, float], tolerance: float,
                   reference: tuple[pd.DataFrame, float] | None = None) -> pd.DataFrame:
    """Per mode: mean, standard deviation (ddof 1) and n of the members' peaks for it.

    Each member's peak for a mode is the highest assigned to it (:func:`assign_modes`,
    strategy "highest", within ``tolerance``). ``f_norm_nominal`` is member 0's.

    ``reference`` (peaks, spin [Hz]) is member 0 at the members' stiffness, given when member 0
    runs at another (the real one). The spread is then that of the members at one stiffness:
    the reference in member 0's place. The stiffness shift of a mode is member 0's frequency
    minus the reference's; ``f_norm_mean`` and ``f_hz_mean`` are the members' mean plus it (the
    ensemble moved to member 0's stiffness), and ``f_norm_std``, ``f_hz_std`` the spread and
    the shift in quadrature (``f_norm_spread`` is the spread alone). Without a reference the
    shift is 0 and the spread is that of all members.
    """
    per_member = [_mode_peaks(p, s, modes, tolerance) for p, s in zip(member_peaks, spins_hz, strict=True)]
    same_stiffness = per_member if reference is None else [_mode_peaks(*reference, modes, tolerance)] + per_member[1:]
    rows = []
    for m in modes:
        v = np.array([p[m] for p in same_stiffness if p[m] is not None]).reshape(-1, 3)
        n = len(v)
        nominal, ref = per_member[0][m], same_stiffness[0][m]
        shift = np.zeros(2) if reference is None else (
            np.array([nominal[0] - ref[0], nominal[1] - ref[1]]) if nominal and ref else np.full(2, math.nan))

        def std(col: int) -> float:
            return float(np.std(v[:, col], ddof=1)) if n > 1 else math.nan

        spread = std(0)
        rows.append({"event": event, "mode": m, "n": n, "members": len(member_peaks),
                     "f_norm_mean": float(v[:, 0].mean() + shift[0]) if n else math.nan,
                     "f_norm_std": math.hypot(spread, shift[0]),
                     "f_hz_mean": float(v[:, 1].mean() + shift[1]) if n else math.nan,
                     "f_hz_std": math.hypot(std(1), shift[1]),
                     "amplitude_mean": float(v[:, 2].mean()) if n else math.nan, "amplitude_std": std(2),
                     "f_norm_nominal": nominal[0] if nominal else math.nan, "f_norm_spread": spread,
                     "f_norm_stiffness_shift": float(shift[0]), "f_hz_stiffness_shift": float(shift[1])})
    return pd.DataFrame(rows, columns=list(ENSEMBLE_COLUMNS))


def write_ensemble(table: pd.DataFrame, dest: Path, spec: EnsembleSpec) -> Path:
    """The ensemble table as CSV, with a comment line stating the members and their perturbation."""
    head = (f"MPM ensemble: {spec.members} member(s); member 0 as written"
            + (" at the real stiffness (the stiffness shift to member 0 at the members' stiffness is added to "
               "the mean, and in quadrature to the std)" if spec.real_stiffness else "")
            + "; members k >= 1 perturbed with "
            f"1-sigma transverse rate {spec.rate_rad_s:g} rad/s, first-mode slope {spec.deflection_rad:g} rad and "
            f"relative asymmetry {spec.asymmetry_rel:g} (quarter-panel folds, thrusts), "
            f"seeds {spec.seed} + k. Units: "
            + ", ".join(f"{c} [{u}]" for c, u in ENSEMBLE_COLUMNS.items() if u))
    products.write_csv(dest, table, header_comment=head)
    return dest


def read_ensemble(path: Path) -> pd.DataFrame:
    """An ensemble table as :func:`write_ensemble` wrote it."""
    return products.read_csv(path, kind="an ensemble table", hint="rerun spinsail validate")
