"""The MPM stage runner: config + scenario in, telemetry Parquet and sidecars out.

Files written next to ``RUN.parquet`` (the canonical telemetry, ``source = "mpm"``):

- ``RUN.diag.parquet``: diagnostics over time (angular momentum, energies, tip
  radius, body rates), units in the ``spinsail`` metadata;
- ``RUN.snapshots.npz``: particle positions at intervals plus the triangles,
  masses and corner nodes, enough to draw the sail;
- ``RUN.checkpoint.npz``: written on Ctrl-C (and removed when a run completes);
  ``--resume`` continues from it.

The telemetry, diagnostics and snapshots are one unit: all three are written to
temporary files and renamed only when all are complete, so a failed or interrupted
run leaves the previous set as it was. A run whose state went non-finite writes its
diagnostics to ``RUN.diverged.diag.parquet`` only.

Before the mesh is built, :func:`estimate_resources` estimates the run's memory from
the particle count, samples and snapshots, and after the model is built its wall
time from the particle-steps; :func:`prepare` refuses a run beyond
:data:`MEMORY_LIMIT_BYTES` or :data:`WALL_LIMIT_S` unless ``force`` (docs/errors.md).
:func:`estimate_without_stepping` does the same for what builds the mesh and integrates
nothing: the linear MPM's eigenproblem (`mpm modes --full`, a sweep's ``linear`` stage) and
`mpm modes`, `mpm firing`; from the particle count alone.
"""

from __future__ import annotations

import hashlib
import json
import math
import zipfile
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from spinsail.core.atomic import atomic_path, atomic_paths
from spinsail.core.errors import InputError
from spinsail.core.products import write_parquet
from spinsail.core.telemetry import make_metadata, write_telemetry
from spinsail.sim.config import Spacecraft, load_config
from spinsail.sim.mpm import forces, kernel
from spinsail.sim.mpm.forces import Model
from spinsail.sim.mpm.mesh import Mesh, build_mesh
from spinsail.sim.mpm.integrate import (DIAGNOSTICS_UNITS, NonFiniteState, StabilityMonitor, UnstableStep,
                                        diagnostics_row, integrate_sampled, stable_step, start_carry,
                                        steps_per_sample)
from spinsail.sim.mpm.scenario import Scenario, build_model, geometry_from_spacecraft, initial_state

CHECKPOINT_VERSION = 2

# Resource limits of one run (docs/errors.md). The machine has 24 GiB shared by several users,
# so one run may take a third of it; a run longer than half a day is a mistake more often than not.
MEMORY_LIMIT_BYTES = 8 * 2**30
WALL_LIMIT_S = 12 * 3600.0
# Cost model, from `make bench-mpm` on the 2-core machine (docs/performance.md): the numba kernel's
# rate in particle-steps/s of Runge-Kutta-Gill (four force evaluations a step) on one thread; a
# Verlet step is one evaluation (FORCE_EVALUATIONS); each telemetry sample costs some Python around it.
PARTICLE_STEPS_PER_S = 1.0e7
FORCE_EVALUATIONS = {"rkg": 4, "verlet": 1}
SAMPLE_OVERHEAD_S = 1.2e-3
# Memory model [bytes]: interpreter and libraries; mesh, model and kernel state per particle
# (about 340 measured, doubled for the kernel's work arrays and copies); one recorded sample
# (time, three rates, list slots); one diagnostics row (a dict of 16 floats); snapshots are
# float32 positions, held twice while they are written.
BASE_BYTES = 400 * 2**20
BYTES_PER_PARTICLE = 1024
BYTES_PER_SAMPLE = 320
BYTES_PER_DIAG_ROW = 2048
BYTES_PER_SNAPSHOT_PARTICLE = 2 * 3 * 4
# The linear MPM (sim/mpm/linear.py, every particle's height free) solves a dense eigenproblem of
# 2 N + 2 unknowns: its memory grows as N^2 (the first-order matrix, its complex eigenvectors and
# their factorisation) and its time as N^3, on one thread (docs/errors.md has the measurements).
LINEAR_BYTES_PER_PARTICLE_SQUARED = 160
LINEAR_S_PER_PARTICLE_CUBED = 1.0e-8


@dataclass(frozen=True)
class Resources:
    """Estimated cost of a run: memory [bytes] and wall time [s] (None before the step is known)."""

    particles: int
    samples: int
    snapshots: int
    memory_bytes: float
    wall_s: float | None = None
    steps: int | None = None
    least: bool = False  # wall_s is a lower bound: one step per sample, before the step is known

    def describe(self) -> str:
        about = "at least" if self.least else "about"
        steps = "" if self.steps is None else f" ({self.steps:.3g} steps)"
        wall = "" if self.wall_s is None else f", {about} {_duration(self.wall_s)} wall on one thread{steps}"
        return (f"estimate: about {self.memory_bytes / 2**20:.0f} MiB of memory{wall}; limits "
                f"{MEMORY_LIMIT_BYTES / 2**30:g} GiB, {_duration(WALL_LIMIT_S)} (--force to go beyond)")


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def particle_count(resolution: int, split_quadrants: bool, hub_grading: bool = False,
                   geometry=None) -> int:
    """Sail particles of a mesh of ``resolution`` (see :func:`sim.mpm.mesh.build_mesh`) of the
    sail ``geometry`` (a :class:`sim.mpm.mesh.SailGeometry`).

    The hub grading depends on the hole's radius over the square's size; without
    ``geometry`` those of the bundled craft (sim/configs/ikaros.toml) are assumed, since the
    estimate runs before any craft's mesh is built (another craft's count then differs by
    the few hub-ring particles the grading removes or keeps, well inside the estimate's margins).
    """
    from importlib import resources  # noqa: PLC0415  (kept inside: this function alone needs it)

    from spinsail.sim.mpm.mesh import node_count, ring_strides  # noqa: PLC0415
    if not hub_grading:
        strides = ring_strides(resolution, 0.0, 1.0, hub_grading=False)  # uniform: no geometry involved
    else:
        if geometry is None:
            geometry = geometry_from_spacecraft(load_config(Path(str(resources.files("spinsail.sim.configs")
                                                                     / "ikaros.toml"))))
        strides = ring_strides(resolution, geometry.attachment_radius_m, geometry.half_diagonal_m)
    return node_count(strides, split_quadrants)


def estimate_resources(scenario: Scenario, dt_s: float | None = None, steps_per_sample: int | None = None,
                       *, least: bool = False, geometry=None) -> Resources:
    """Memory (and, given the step, wall time) of running ``scenario``; cheap: builds nothing.

    With ``least`` and no step, the wall time is the least it can be: one step per sample.
    ``geometry``: the sail's, for the particle count (:func:`particle_count`).
    """
    s = scenario
    n = particle_count(s.resolution, s.split_quadrants, s.hub_grading, geometry)
    samples = int(round(s.duration_s * s.sample_rate_hz))
    snaps = 1 + int(s.duration_s // max(s.snapshot_interval_s, 1.0 / s.sample_rate_hz))
    diags = 1 + int(s.duration_s // max(s.diagnostics_interval_s, 1.0 / s.sample_rate_hz))
    memory = (BASE_BYTES + n * BYTES_PER_PARTICLE + samples * BYTES_PER_SAMPLE + diags * BYTES_PER_DIAG_ROW
              + snaps * n * BYTES_PER_SNAPSHOT_PARTICLE)
    if steps_per_sample is None and not least:
        return Resources(n, samples, snaps, float(memory))
    steps = samples * (steps_per_sample or 1)
    evaluations = steps * FORCE_EVALUATIONS[s.integrator] / FORCE_EVALUATIONS["rkg"]
    wall = evaluations * n / PARTICLE_STEPS_PER_S + samples * SAMPLE_OVERHEAD_S
    return Resources(n, samples, snaps, float(memory), float(wall), int(steps), least=steps_per_sample is None)


def estimate_without_stepping(scenario: Scenario, geometry=None, *, full_modes: bool = False) -> Resources:
    """Memory (and wall time) of ``scenario``'s mesh without time stepping; cheap: builds nothing.

    The mesh, its spinning equilibrium (sparse) and, with ``full_modes``, the modes with every
    particle's height free (:func:`sim.mpm.linear.out_of_plane_modes`, dense). No samples, no
    snapshots; without ``full_modes`` no wall time is estimated (the sparse solve is quick).
    """
    s = scenario
    n = particle_count(s.resolution, s.split_quadrants, s.hub_grading, geometry)
    dense = LINEAR_BYTES_PER_PARTICLE_SQUARED * float(n) ** 2 if full_modes else 0.0
    memory = BASE_BYTES + n * BYTES_PER_PARTICLE + dense
    return Resources(n, 0, 0, float(memory), LINEAR_S_PER_PARTICLE_CUBED * float(n) ** 3 if full_modes else None)


def check_resources(res: Resources, scenario: Scenario, force: bool) -> None:
    """InputError if ``res`` is beyond the limits and not ``force``."""
    if force:
        return
    what = (f"scenario {scenario.name!r}: {res.particles} particles"
            + (f", {res.samples} samples" if res.samples else ", no time stepping")
            + ("" if res.steps is None else f", {res.steps:.3g} steps"))
    fix = (f"lower the resolution{', span or sample rate' if res.samples else ''}, or pass --force "
           "(docs/errors.md, limits)")
    if res.memory_bytes > MEMORY_LIMIT_BYTES:
        raise InputError(f"{what}: needs about {res.memory_bytes / 2**30:.3g} GiB of memory, beyond the limit of "
                         f"{MEMORY_LIMIT_BYTES / 2**30:g} GiB; {fix}")
    if res.wall_s is not None and res.wall_s > WALL_LIMIT_S:
        raise InputError(f"{what}: would take {'at least' if res.least else 'about'} {_duration(res.wall_s)} of "
                         f"wall time, beyond the limit of {_duration(WALL_LIMIT_S)}; {fix}")


@dataclass
class Prepared:
    """A scenario ready to integrate."""

    craft: Spacecraft
    scenario: Scenario
    mesh: Mesh
    model: Model
    y0: np.ndarray
    spin0_rad_s: float
    spin_rate_hz: float
    omega_pair_rad_s: float  # stiffest spring-mass pair
    omega_bound_rad_s: float  # Gershgorin bound (RK-Gill's step)
    omega_max_rad_s: float  # the tangent's highest frequency, at the start and deployed (Verlet's step)
    stability_limit: float  # the integrator's limit on omega dt (with the model's damping)
    dt_stable_s: float
    dt_s: float
    steps_per_sample: int
    n_samples: int
    config_sha256: str
    resources: Resources | None = None


def prepare(config_path: str | Path, scenario: Scenario, *, force: bool = False) -> Prepared:
    """Mesh, model, initial state and step of ``scenario`` for the craft in ``config_path``.

    Refuses (InputError) a run whose estimated memory or wall time is beyond the limits
    unless ``force``: the memory before the mesh is built, the time once the step is known.
    """
    craft = load_config(config_path)
    check_resources(estimate_resources(scenario), scenario, force)
    mesh = build_mesh(geometry_from_spacecraft(craft), scenario.resolution,
                      split_quadrants=scenario.split_quadrants, hub_grading=scenario.hub_grading)
    model = build_model(mesh, scenario)
    spin_hz = scenario.spin_rate_hz or craft.spin_rate_hz
    y0, spin0 = initial_state(mesh, scenario, spin_hz)
    w_pair, w_bound = forces.stability_omega(model)
    w_max = max_frequency_over_deployment(model, mesh, y0)
    limit = (forces.verlet_limit(scenario.damping_ratio) if scenario.integrator == "verlet"
             else forces.RK4_IMAGINARY_LIMIT)
    dt_stable = stable_step(model, y0, scenario.safety_factor, integrator=scenario.integrator,
                            damping_ratio=scenario.damping_ratio, omega_max=w_max)
    sample = 1.0 / scenario.sample_rate_hz
    nsps, dt = steps_per_sample(dt_stable, sample)
    n_samples = int(round(scenario.duration_s * scenario.sample_rate_hz))
    sha = hashlib.sha256(Path(config_path).read_bytes()).hexdigest()
    resources = estimate_resources(scenario, dt, nsps)
    check_resources(resources, scenario, force)
    return Prepared(craft, scenario, mesh, model, y0, spin0, spin_hz, w_pair, w_bound, w_max, limit, dt_stable, dt,
                    nsps, n_samples, sha, resources)


def max_frequency_over_deployment(model: Model, mesh: Mesh, y0: np.ndarray) -> float:
    """The tangent's highest frequency [rad/s]: the larger at the start state and at the deployed
    flat sail (where a gathered start unfolds to, its springs all taut)."""
    flat = y0.copy()
    flat[:3 * model.n_particles] = mesh.x0.ravel()
    return max(forces.max_frequency(y0, model), forces.max_frequency(flat, model))


def describe(p: Prepared) -> list[str]:
    """Human-readable lines: the mesh, the step and why."""
    s = p.scenario
    return [
        f"mesh: {p.model.n_particles} particles, {p.model.spring_i.size} springs, "
        f"{p.mesh.tether_node.size} tether legs, {p.model.link_p.size - p.mesh.tether_node.size} stays; "
        f"sail mass {p.mesh.mass.sum():.4g} kg",
        f"stiffness scale {s.stiffness_scale:g} on the membrane's E h, {s.tether_stiffness_scale:g} on the tethers' EA; "
        f"{'quarter panels' if s.split_quadrants else 'one continuous membrane'}; compression alpha {s.compression_alpha:g}; "
        f"damping ratio {s.damping_ratio:g}",
        f"stability: highest frequency of the tangent {p.omega_max_rad_s:.4g} rad/s (Lanczos; start and deployed), "
        f"Gershgorin bound {p.omega_bound_rad_s:.4g} rad/s, stiffest spring-mass pair {p.omega_pair_rad_s:.4g} rad/s",
        f"integrator: {INTEGRATOR_NAMES[s.integrator]}; limit omega dt <= {p.stability_limit:.4g} "
        + (f"(damping ratio {s.damping_ratio:g}) on the tangent's frequency" if s.integrator == "verlet"
           else "on the Gershgorin bound"),
        f"step: safety factor {s.safety_factor:g} -> {p.dt_stable_s * 1e3:.4g} ms; used {p.dt_s * 1e3:.4g} ms "
        f"({p.steps_per_sample} steps per {1.0 / s.sample_rate_hz:g} s sample)",
        f"spin: start {p.spin0_rad_s / (2 * math.pi):.5g} Hz, target after start-up {p.spin_rate_hz:.5g} Hz; "
        f"span {s.duration_s:g} s",
        f"kernel: {'two threads' if kernel.default_parallel(p.model) else 'one thread'} "
        f"({kernel.N_PARTS}-part particle split; the same result either way)",
        *([p.resources.describe()] if p.resources is not None else []),
    ]


def sidecar_paths(out: Path) -> dict[str, Path]:
    stem = out.with_suffix("")
    return {"diag": Path(f"{stem}.diag.parquet"), "snapshots": Path(f"{stem}.snapshots.npz"),
            "checkpoint": Path(f"{stem}.checkpoint.npz"), "diverged_diag": Path(f"{stem}.diverged.diag.parquet")}


@dataclass
class Records:
    """What a run has recorded so far (kept in a checkpoint)."""

    t: list
    w: list
    diag: list
    snap_t: list
    snap_x: list


INTEGRATOR_NAMES = {"verlet": "velocity Verlet", "rkg": "Runge-Kutta-Gill"}


def _new_records(p: Prepared, monitor: StabilityMonitor) -> Records:
    rec = Records([], [], [], [], [])
    rec.diag.append(diagnostics_row(0.0, p.y0, p.model, p.mesh.corner_nodes) | monitor.values(p.y0))
    rec.snap_t.append(0.0)
    rec.snap_x.append(p.y0[:3 * p.model.n_particles].reshape(-1, 3).astype(np.float32))
    return rec


def write_checkpoint(path: Path, p: Prepared, t: float, y: np.ndarray, rec: Records, forcing: str = "none",
                     carry: np.ndarray | None = None) -> None:
    """The run at ``t``: state, what the integrator carries (``carry``), and the records so far."""
    meta = {"version": CHECKPOINT_VERSION, "scenario": asdict(p.scenario), "config_sha256": p.config_sha256,
            "t": t, "dt": p.dt_s, "forcing": forcing}
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, meta=json.dumps(meta), y=y, carry=np.zeros(0) if carry is None else carry,
                     t=np.asarray(rec.t), w=np.asarray(rec.w).reshape(-1, 3),
                     diag=json.dumps(rec.diag), snap_t=np.asarray(rec.snap_t), snap_x=np.asarray(rec.snap_x))


def read_checkpoint(path: Path, p: Prepared, forcing: str = "none"
                    ) -> tuple[float, np.ndarray, Records, np.ndarray | None]:
    """(t, state, records, carry) of a checkpoint of this run; InputError for another run or a damaged file."""
    if not path.is_file():
        raise InputError(f"{path}: no checkpoint to resume from; run without --resume")
    corrupt = f"{path}: not a readable checkpoint (truncated or corrupt); delete it and run without --resume"
    try:
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            if not isinstance(meta, dict):
                raise InputError(corrupt)
            if meta.get("version") != CHECKPOINT_VERSION:
                raise InputError(f"{path}: checkpoint version {meta.get('version')!r}; run without --resume")
            if meta.get("scenario") != json.loads(json.dumps(asdict(p.scenario))) \
                    or meta.get("config_sha256") != p.config_sha256:
                raise InputError(f"{path}: checkpoint is of another config or scenario; run without --resume")
            if meta.get("forcing", "none") != forcing:
                raise InputError(f"{path}: checkpoint was run with forcing {meta.get('forcing', 'none')!r}, this run "
                                 f"has {forcing!r} (e.g. --no-plume differs); resume with the same options or run "
                                 "without --resume")
            y = np.array(z["y"], dtype=np.float64)
            carry = np.array(z["carry"], dtype=np.float64)
            t_rec, w_rec = np.asarray(z["t"], dtype=np.float64), np.asarray(z["w"], dtype=np.float64)
            snap_t, snap_x = np.asarray(z["snap_t"], dtype=np.float64), np.asarray(z["snap_x"])
            diag = json.loads(str(z["diag"]))
            t = float(meta["t"])
    except InputError:
        raise
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{corrupt} ({type(exc).__name__})") from None
    n = p.model.n_particles
    if (y.shape != p.y0.shape or not np.all(np.isfinite(y)) or not math.isfinite(t) or t < 0
            or w_rec.shape != (t_rec.size, 3) or not isinstance(diag, list)
            or snap_x.ndim != 3 or snap_x.shape[1:] != (n, 3) or snap_x.shape[0] != snap_t.size
            or (t_rec.size and not math.isclose(float(t_rec[-1]), t, rel_tol=1e-9, abs_tol=1e-9))):
        raise InputError(corrupt)
    expected = start_carry(p.scenario.integrator, p.y0, p.model)
    if (0 if expected is None else expected.size) != carry.size or not np.all(np.isfinite(carry)):
        raise InputError(corrupt)
    rec = Records(list(t_rec), [row for row in w_rec], diag, list(snap_t), [x for x in snap_x])
    return t, y, rec, (carry if carry.size else None)


DIAGNOSTICS_PRODUCT = "mpm diagnostics"
DIAGNOSTICS_COLUMNS = {name: (pa.float64(), unit) for name, unit in DIAGNOSTICS_UNITS.items()}


def write_diagnostics(dest: Path, p: Prepared, rec: Records, status: str, forcing: str) -> Path:
    """Write the run's diagnostics rows as ``RUN.diag.parquet`` (or the diverged one) through the one writer.

    ``status`` is complete, interrupted, non-finite or unstable. The metadata keeps ``units`` (column ->
    unit, as files written before this writer had it) beside the writer's own ``columns``.
    """
    frame = pd.DataFrame(rec.diag) if rec.diag else pd.DataFrame({c: [] for c in DIAGNOSTICS_UNITS}, dtype=float)
    meta = {"product": DIAGNOSTICS_PRODUCT, "source": "mpm", "scenario": p.scenario.name, "status": status,
            "units": DIAGNOSTICS_UNITS, "config_sha256": p.config_sha256, "dt_s": p.dt_s, "forcing": forcing}
    return write_parquet(frame, meta, dest, DIAGNOSTICS_COLUMNS)


def _write_snapshots(dest: Path, p: Prepared, rec: Records) -> None:
    with open(dest, "wb") as fh:
        np.savez_compressed(fh, t=np.asarray(rec.snap_t), x=np.asarray(rec.snap_x),
                            triangles=p.mesh.triangles, mass=p.mesh.mass, corner_nodes=p.mesh.corner_nodes,
                            quadrant=p.mesh.quadrant)


def _telemetry(p: Prepared, rec: Records, forcing: str) -> tuple[pd.DataFrame, dict]:
    w = np.asarray(rec.w).reshape(-1, 3)
    frame = pd.DataFrame({"t": np.asarray(rec.t, dtype=np.float64), "wx": w[:, 0], "wy": w[:, 1], "wz": w[:, 2]})
    s = p.scenario
    notes = (f"MPM scenario {s.name!r}: {p.model.n_particles} particles, stiffness scale {s.stiffness_scale:g} "
             f"(membrane), {s.tether_stiffness_scale:g} (tethers), "
             f"{INTEGRATOR_NAMES[s.integrator]} step {p.dt_s:.6g} s; t = 0 at release; body-frame rates, each the mean over its "
             f"sample interval (t - T, t]; forcing: {forcing}")
    meta = make_metadata(frame, source="mpm", spacecraft=p.craft.name, epoch_utc=None, notes=notes)
    return frame, meta


def _write_run(out: Path, p: Prepared, rec: Records, forcing: str) -> None:
    """Telemetry, diagnostics and snapshots of a complete run, as one unit (all or none renamed)."""
    paths = sidecar_paths(out)
    frame, meta = _telemetry(p, rec, forcing)
    with atomic_paths(paths["diag"], paths["snapshots"], out) as (diag_tmp, snap_tmp, out_tmp):
        write_diagnostics(diag_tmp, p, rec, "complete", forcing)
        _write_snapshots(snap_tmp, p, rec)
        write_telemetry(frame, meta, out_tmp)


class RunInterrupted(Exception):
    """Ctrl-C: a checkpoint was written at ``t`` [s]."""

    def __init__(self, t: float, path: Path):
        super().__init__(f"interrupted at t = {t:.6g} s; checkpoint {path}; continue with --resume")
        self.t, self.path = t, path


class RunDiverged(Exception):
    """The state went non-finite; diagnostics up to ``t`` were written."""

    def __init__(self, t: float, diag: Path):
        super().__init__(f"the state became non-finite after t = {t:.6g} s (step too large or the model "
                         f"blew up); diagnostics so far are in {diag}; try a smaller safety_factor")
        self.t = t


class RunUnstable(RunDiverged):
    """The step proved too long for the state the run reached (a kind of divergence, caught before
    the state goes non-finite or while the compression kink keeps it finite); diagnostics up to
    ``t`` were written."""

    def __init__(self, t: float, why: str, diag: Path):
        Exception.__init__(self, f"{why}; diagnostics so far are in {diag}")
        self.t = t


def run_to_files(p: Prepared, out: Path, *, resume: bool = False,
                 on_sample: Callable[[float], None] | None = None,
                 should_stop: Callable[[], bool] | None = None,
                 external: Callable | None = None, forcing: str = "none") -> Path:
    """Integrate a prepared scenario and write its telemetry and sidecar files.

    Parameters
    ----------
    p : Prepared
        The scenario, its model, initial state, step [s] and sample count (:func:`prepare`).
    out : Path
        Canonical telemetry to write (``source = "mpm"``; t [s], wx, wy, wz [rad/s], body
        frame, each the mean over its sample interval). ``RUN.diag.parquet`` and
        ``RUN.snapshots.npz`` go beside it (docs/data-products.md).
    resume : bool
        Continue from ``RUN.checkpoint.npz`` instead of t = 0; refused for another config,
        scenario or forcing.
    on_sample : callable, optional
        Called with the simulated time t [s] after every sample (progress bars).
    should_stop : callable, optional
        Polled after every sample; True stops the run with a checkpoint. The CLI sets it from
        SIGINT, so that Ctrl-C never lands inside the compiled kernel; a KeyboardInterrupt is
        handled the same way.
    external : callable, optional
        The force callback of :func:`sim.mpm.integrate.integrate_sampled` (thrusters and plume).
    forcing : str
        What ``external`` applies, in words (e.g. plume on or off); recorded in the telemetry
        notes, the diagnostics and the checkpoint.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    RunInterrupted
        Stopped by ``should_stop`` or Ctrl-C; the checkpoint and the diagnostics so far are written.
    RunDiverged
        The state became non-finite; the diagnostics so far are written.
    """
    out = Path(out)
    paths = sidecar_paths(out)
    s = p.scenario
    sample = 1.0 / s.sample_rate_hz
    diag_every = max(1, int(round(s.diagnostics_interval_s / sample)))
    snap_every = max(1, int(round(s.snapshot_interval_s / sample)))
    monitor = StabilityMonitor(p.model, p.dt_s, p.stability_limit if s.integrator == "verlet" else None)
    if resume:
        t, y, rec, carry = read_checkpoint(paths["checkpoint"], p, forcing)
    else:
        t, y, rec, carry = 0.0, p.y0, _new_records(p, monitor), None
    done = int(round(t / sample))
    n = p.model.n_particles
    try:
        for t, y_new, w_mean, carry in integrate_sampled(p.model, y, p.dt_s, p.steps_per_sample,
                                                         p.n_samples - done, t0=t, external=external,
                                                         integrator=s.integrator, carry=carry):
            y = y_new
            done += 1
            rec.t.append(t)
            rec.w.append(w_mean)
            if done % diag_every == 0:
                rec.diag.append(diagnostics_row(t, y, p.model, p.mesh.corner_nodes) | monitor.check(t, y))
            if done % snap_every == 0:
                rec.snap_t.append(t)
                rec.snap_x.append(y[:3 * n].reshape(-1, 3).astype(np.float32))
            if on_sample is not None:
                on_sample(t)
            if should_stop is not None and should_stop() and done < p.n_samples:
                raise KeyboardInterrupt
    except KeyboardInterrupt:
        write_checkpoint(paths["checkpoint"], p, t, y, rec, forcing, carry)
        raise RunInterrupted(t, paths["checkpoint"]) from None
    except UnstableStep as exc:
        write_diagnostics(paths["diverged_diag"], p, rec, "unstable", forcing)
        raise RunUnstable(exc.t, str(exc), paths["diverged_diag"]) from None
    except NonFiniteState as exc:
        write_diagnostics(paths["diverged_diag"], p, rec, "non-finite", forcing)
        raise RunDiverged(exc.t, paths["diverged_diag"]) from None
    _write_run(out, p, rec, forcing)
    paths["checkpoint"].unlink(missing_ok=True)
    return out


@dataclass
class ForcedRun:
    """A prepared run with its thruster forcing: what `spinsail mpm run` and a campaign integrate."""

    prepared: Prepared
    external: Callable | None  # the force callback of the scenario's firing, or None
    forcing: str  # in words, recorded with the run
    header: list[str]  # what the run is, for people (mesh, step, span, firing)


def prepare_forced(config_path: str | Path, scenario: Scenario, scenarios_path: str | Path,
                   *, plume: bool = True, force: bool = False) -> ForcedRun:
    """Prepare ``scenario`` for the craft in ``config_path`` with its ``[firing.NAME]`` (if any).

    ``plume`` False applies the firing's reaction only (no plume on sail or body); ``force`` runs
    beyond the resource limits (see :func:`prepare`).
    """
    from spinsail.sim.mpm.integrate import hold_interval
    from spinsail.sim.mpm.scenario import thrust_factors
    from spinsail.sim.mpm.thrusters import describe_firing, load_firing, make_external

    p = prepare(config_path, scenario, force=force)
    firing = load_firing(scenario.name, scenarios_path)
    hold = hold_interval(p.dt_s, p.steps_per_sample)
    with_plume = firing.plume and plume
    factors = thrust_factors(scenario, firing.thruster_ids)
    external = (make_external(p.craft, p.mesh.triangles, p.model.n_particles, firing, hold, plume=with_plume,
                              thrust_factors=factors)
                if firing.pulses else None)
    forcing = (f"thruster firing [firing.{scenario.name}], plume {'on' if with_plume else 'off'}"
               if firing.pulses else "none")
    return ForcedRun(p, external, forcing, describe(p) + describe_firing(firing, p.craft, with_plume, hold, factors))


def run_scenario(config_path: str | Path, scenario: Scenario, scenarios_path: str | Path, out: str | Path, *,
                 plume: bool = True, force: bool = False, resume: bool = False,
                 on_sample: Callable[[float], None] | None = None,
                 should_stop: Callable[[], bool] | None = None,
                 report: Callable[[str], None] | None = None) -> ForcedRun:
    """Run ``scenario`` with its ``[firing.NAME]`` from ``scenarios_path`` and write its files: the one MPM run driver.

    `spinsail mpm run`, a campaign's runs, ensemble members and sweep runs all run a scenario
    through here, so they integrate the same forcing and give the same telemetry. ``scenario``
    is passed on as it is. ``report`` gets the run's header lines (mesh, step, firing) before it
    starts; ``plume``, ``force``: :func:`prepare_forced`; ``resume``, ``on_sample``,
    ``should_stop``: :func:`run_to_files`. Ctrl-C only asks the run to stop after the current
    sample (the kernel is never interrupted mid-call): :class:`RunInterrupted`, with a
    checkpoint. A Ctrl-C after the last sample leaves the run complete and raises
    KeyboardInterrupt, so that what follows the run does not start.

    Returns the prepared run (its model, step and forcing); raises as :func:`run_to_files`.
    """
    from spinsail.core.interrupt import sigint_as_request

    forced = prepare_forced(config_path, scenario, scenarios_path, plume=plume, force=force)
    for line in forced.header if report is not None else ():
        report(line)
    with sigint_as_request() as pressed:
        stop = pressed if should_stop is None else (lambda: pressed() or should_stop())
        run_to_files(forced.prepared, Path(out), resume=resume, on_sample=on_sample, should_stop=stop,
                     external=forced.external, forcing=forced.forcing)
        if pressed():
            raise KeyboardInterrupt
    return forced
