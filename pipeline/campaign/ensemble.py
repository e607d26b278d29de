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

Each member is a stage of the campaign's runner (``spinsail validate``), and
:func:`spinsail.pipeline.campaign.ensemble_runs.run_members` runs a list of them alone (the
ensemble benchmark). Nothing here imports the runner: an MPM member's code hash (what its
stage reaches through imports) must not change when the runner does.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from spinsail.core.errors import InputError
from spinsail.pipeline.campaign.ensemble_table import (ENSEMBLE_COLUMNS, EnsembleSpec, ensemble_stats, read_ensemble,
                                                       write_ensemble)
from spinsail.sim.mpm.scenario import Scenario, with_overrides

# The members' table lives in ensemble_table, which imports nothing of the MPM: the stages that
# read or write it (ensemble table, verdict) do not rerun when the MPM's code changes.
__all__ = ["ENSEMBLE_COLUMNS", "REFERENCE", "EnsembleSpec", "ensemble_stats", "member_path", "member_scenario",
           "needs_reference", "read_ensemble", "run_member", "write_ensemble"]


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
