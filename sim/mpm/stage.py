"""The MPM stage runner: config + scenario in, telemetry Parquet and sidecars out.

Files written next to ``RUN.parquet`` (the canonical telemetry, ``source = "mpm"``):

- ``RUN.diag.parquet``: diagnostics over time (angular momentum, energies, tip
  radius, body rates), units in the ``spinsail`` metadata;
- ``RUN.snapshots.npz``: particle positions at intervals plus the triangles,
  masses and corner nodes, enough to draw the sail;
- ``RUN.checkpoint.npz``: written on Ctrl-C (and removed when a run completes);
  ``--resume`` continues from it.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from spinsail.core.atomic import atomic_path
from spinsail.ingest.canonical import make_metadata, write_telemetry
from spinsail.core.errors import InputError
from spinsail.sim.config import Spacecraft, load_config
from spinsail.sim.mpm import forces, kernel
from spinsail.sim.mpm.forces import Model
from spinsail.sim.mpm.mesh import Mesh, build_mesh
from spinsail.sim.mpm.run import DIAGNOSTICS_UNITS, NonFiniteState, diagnostics_row, integrate_sampled, steps_per_sample
from spinsail.sim.mpm.scenario import Scenario, build_model, geometry_from_spacecraft, initial_state

CHECKPOINT_VERSION = 1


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
    omega_bound_rad_s: float  # Gershgorin bound used for the step
    dt_stable_s: float
    dt_s: float
    steps_per_sample: int
    n_samples: int
    config_sha256: str


def prepare(config_path: str | Path, scenario: Scenario) -> Prepared:
    """Mesh, model, initial state and step of ``scenario`` for the craft in ``config_path``."""
    craft = load_config(config_path)
    mesh = build_mesh(geometry_from_spacecraft(craft), scenario.resolution,
                      split_quadrants=scenario.split_quadrants)
    model = build_model(mesh, scenario)
    spin_hz = scenario.spin_rate_hz or craft.spin_rate_hz
    y0, spin0 = initial_state(mesh, scenario, spin_hz)
    w_pair, w_bound = forces.stability_omega(model)
    dt_stable = scenario.safety_factor * forces.RK4_IMAGINARY_LIMIT / w_bound
    sample = 1.0 / scenario.sample_rate_hz
    nsps, dt = steps_per_sample(dt_stable, sample)
    n_samples = int(round(scenario.duration_s * scenario.sample_rate_hz))
    sha = hashlib.sha256(Path(config_path).read_bytes()).hexdigest()
    return Prepared(craft, scenario, mesh, model, y0, spin0, spin_hz, w_pair, w_bound, dt_stable, dt, nsps,
                    n_samples, sha)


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
        f"stability: stiffest spring-mass pair {p.omega_pair_rad_s:.4g} rad/s, Gershgorin bound "
        f"{p.omega_bound_rad_s:.4g} rad/s; RK-Gill limit 2*sqrt(2)/omega = "
        f"{forces.RK4_IMAGINARY_LIMIT / p.omega_bound_rad_s * 1e3:.4g} ms",
        f"step: safety factor {s.safety_factor:g} -> {p.dt_stable_s * 1e3:.4g} ms; used {p.dt_s * 1e3:.4g} ms "
        f"({p.steps_per_sample} steps per {1.0 / s.sample_rate_hz:g} s sample)",
        f"spin: start {p.spin0_rad_s / (2 * math.pi):.5g} Hz, target after start-up {p.spin_rate_hz:.5g} Hz; "
        f"span {s.duration_s:g} s",
        f"kernel: {'two threads' if kernel.default_parallel(p.model) else 'one thread'} "
        f"({kernel.N_PARTS}-part particle split; the same result either way)",
    ]


def sidecar_paths(out: Path) -> dict[str, Path]:
    stem = out.with_suffix("")
    return {"diag": Path(f"{stem}.diag.parquet"), "snapshots": Path(f"{stem}.snapshots.npz"),
            "checkpoint": Path(f"{stem}.checkpoint.npz")}


@dataclass
class Records:
    """What a run has recorded so far (kept in a checkpoint)."""

    t: list
    w: list
    diag: list
    snap_t: list
    snap_x: list


def _new_records(p: Prepared) -> Records:
    rec = Records([], [], [], [], [])
    rec.diag.append(diagnostics_row(0.0, p.y0, p.model, p.mesh.corner_nodes))
    rec.snap_t.append(0.0)
    rec.snap_x.append(p.y0[:3 * p.model.n_particles].reshape(-1, 3).astype(np.float32))
    return rec


def write_checkpoint(path: Path, p: Prepared, t: float, y: np.ndarray, rec: Records, forcing: str = "none") -> None:
    meta = {"version": CHECKPOINT_VERSION, "scenario": asdict(p.scenario), "config_sha256": p.config_sha256,
            "t": t, "dt": p.dt_s, "forcing": forcing}
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, meta=json.dumps(meta), y=y, t=np.asarray(rec.t), w=np.asarray(rec.w).reshape(-1, 3),
                     diag=json.dumps(rec.diag), snap_t=np.asarray(rec.snap_t), snap_x=np.asarray(rec.snap_x))


def read_checkpoint(path: Path, p: Prepared, forcing: str = "none") -> tuple[float, np.ndarray, Records]:
    if not path.is_file():
        raise InputError(f"{path}: no checkpoint to resume from; run without --resume")
    with np.load(path) as z:
        meta = json.loads(str(z["meta"]))
        if meta.get("version") != CHECKPOINT_VERSION:
            raise InputError(f"{path}: checkpoint version {meta.get('version')!r}; run without --resume")
        if meta["scenario"] != json.loads(json.dumps(asdict(p.scenario))) or meta["config_sha256"] != p.config_sha256:
            raise InputError(f"{path}: checkpoint is of another config or scenario; run without --resume")
        if meta.get("forcing", "none") != forcing:
            raise InputError(f"{path}: checkpoint was run with forcing {meta.get('forcing', 'none')!r}, this run "
                             f"has {forcing!r} (e.g. --no-plume differs); resume with the same options or run "
                             "without --resume")
        rec = Records(list(z["t"]), [row for row in z["w"]], json.loads(str(z["diag"])), list(z["snap_t"]),
                      [x for x in z["snap_x"]])
        return float(meta["t"]), np.array(z["y"]), rec


def _write_outputs(out: Path, p: Prepared, rec: Records, status: str, forcing: str) -> None:
    paths = sidecar_paths(out)
    diag = pd.DataFrame(rec.diag)
    table = pa.Table.from_pandas(diag, preserve_index=False)
    meta = {"source": "mpm", "scenario": p.scenario.name, "status": status, "units": DIAGNOSTICS_UNITS,
            "config_sha256": p.config_sha256, "dt_s": p.dt_s, "forcing": forcing}
    table = table.replace_schema_metadata({b"spinsail": json.dumps(meta).encode()})
    with atomic_path(paths["diag"]) as tmp:
        pq.write_table(table, tmp)
    with atomic_path(paths["snapshots"]) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, t=np.asarray(rec.snap_t), x=np.asarray(rec.snap_x),
                                triangles=p.mesh.triangles, mass=p.mesh.mass, corner_nodes=p.mesh.corner_nodes,
                                quadrant=p.mesh.quadrant)


def _write_telemetry(out: Path, p: Prepared, rec: Records, forcing: str) -> None:
    w = np.asarray(rec.w).reshape(-1, 3)
    frame = pd.DataFrame({"t": np.asarray(rec.t, dtype=np.float64), "wx": w[:, 0], "wy": w[:, 1], "wz": w[:, 2]})
    s = p.scenario
    notes = (f"MPM scenario {s.name!r}: {p.model.n_particles} particles, stiffness scale {s.stiffness_scale:g} "
             f"(membrane), {s.tether_stiffness_scale:g} (tethers), "
             f"RK-Gill step {p.dt_s:.6g} s; t = 0 at release; body-frame rates, each the mean over its "
             f"sample interval (t - T, t]; forcing: {forcing}")
    meta = make_metadata(frame, source="mpm", spacecraft=p.craft.name, epoch_utc=None, notes=notes)
    write_telemetry(frame, meta, out)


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


def run_to_files(p: Prepared, out: Path, *, resume: bool = False,
                 on_sample: Callable[[float], None] | None = None,
                 should_stop: Callable[[], bool] | None = None,
                 external: Callable | None = None, forcing: str = "none") -> Path:
    """Integrate ``p`` and write the telemetry and sidecars; raises RunInterrupted / RunDiverged.

    ``should_stop`` is polled after every sample (the CLI sets it from SIGINT, so that
    Ctrl-C never lands inside the compiled kernel); a KeyboardInterrupt is handled the same.
    ``external`` is the force callback of :func:`sim.mpm.run.integrate_sampled` (thrusters, issue 6);
    ``forcing`` says in words what it applies (e.g. plume on or off). It goes into the telemetry
    notes, the diagnostics and the checkpoint, and a resume with other forcing is refused.
    """
    out = Path(out)
    paths = sidecar_paths(out)
    s = p.scenario
    sample = 1.0 / s.sample_rate_hz
    diag_every = max(1, int(round(s.diagnostics_interval_s / sample)))
    snap_every = max(1, int(round(s.snapshot_interval_s / sample)))
    if resume:
        t, y, rec = read_checkpoint(paths["checkpoint"], p, forcing)
    else:
        t, y, rec = 0.0, p.y0, _new_records(p)
    done = int(round(t / sample))
    n = p.model.n_particles
    try:
        for t, y_new, w_mean in integrate_sampled(p.model, y, p.dt_s, p.steps_per_sample, p.n_samples - done,
                                                  t0=t, external=external):
            y = y_new
            done += 1
            rec.t.append(t)
            rec.w.append(w_mean)
            if done % diag_every == 0:
                rec.diag.append(diagnostics_row(t, y, p.model, p.mesh.corner_nodes))
            if done % snap_every == 0:
                rec.snap_t.append(t)
                rec.snap_x.append(y[:3 * n].reshape(-1, 3).astype(np.float32))
            if on_sample is not None:
                on_sample(t)
            if should_stop is not None and should_stop() and done < p.n_samples:
                raise KeyboardInterrupt
    except KeyboardInterrupt:
        write_checkpoint(paths["checkpoint"], p, t, y, rec, forcing)
        _write_outputs(out, p, rec, "interrupted", forcing)
        raise RunInterrupted(t, paths["checkpoint"]) from None
    except NonFiniteState as exc:
        _write_outputs(out, p, rec, "non-finite", forcing)
        raise RunDiverged(exc.t, paths["diag"]) from None
    _write_outputs(out, p, rec, "complete", forcing)
    _write_telemetry(out, p, rec, forcing)
    paths["checkpoint"].unlink(missing_ok=True)
    return out
