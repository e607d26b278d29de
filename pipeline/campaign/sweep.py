"""Parameter sweeps of MPM runs: plan the runs of a sweep file, run one, tabulate the results.

A sweep file (TOML) names a base spacecraft config, the parameters to vary (dotted
keys into that config's TOML, e.g. ``sail.attachment_radius_m`` = hole radius, which
sets the tether length ``attachment_radius_m - body.radius_m``), the MPM scenario and
its overrides, and the stages to run on each result::

    [sweep]
    name = "tether_length"                 # optional; default: the file's stem
    config = "../../sim/configs/ikaros.toml"   # paths are relative to the sweep file
    scenario = "free_oscillation"
    scenarios = "../../sim/configs/mpm_scenarios.toml"   # optional
    out = "../../outputs/sweeps/tether_length"           # optional; default: outputs/sweeps/NAME
    stages = ["spectrum", "peaks", "fmm"]  # any of these and "linear", at least one; peaks needs spectrum
    settle_s = 100.0                       # spectra start this long after release [s]
    samples = 4                            # random draws (only with random parameters)
    seed = 1                               # seed of the random draws
    max_runs = 10000                       # optional: the most runs the sweep may plan (default MAX_RUNS)

    [mpm]                                  # optional: overrides of the scenario's fields
    resolution = 6
    duration_s = 600.0

    [[parameter]]
    key = "sail.attachment_radius_m"
    values = [1.6, 1.8, 2.0]               # a grid list, or
    # range = {start = 1.6, stop = 2.0, num = 3}    # evenly spaced, both ends included, or
    # random = {low = 1.6, high = 2.0, log = false} # `samples` seeded uniform draws

The stage ``linear`` gives the linear MPM's small-oscillation lines without time stepping: the
sail's relative equilibrium, its prestress, and every particle's height free, as
`spinsail mpm modes --full`. With the ``fmm`` stage, each FMM mode takes the strongest line in
wx within MODE_BAND of it, as the time-domain peaks do; without it, the three strongest lines. A
sweep whose stages have ``linear`` and no ``spectrum`` runs no time-domain MPM at all, so each
point costs the linear solve alone; with ``spectrum`` too, each point has both, side by side.

Runs are the Cartesian product of the grid parameters, crossed with ``samples``
random draws of the random ones. Each run's id is a hash of its parameter values,
the base config's bytes and the scenario (with its ``[firing.NAME]``, if it has one), so the
same sweep file always names the same runs and a changed scenario names new ones. A run is
the scenario as `spinsail mpm run` runs it, thruster firing and plume included.

Layout of the output folder::

    runs/run_id=ID/part.parquet      telemetry t [s], wx, wy, wz [rad/s] + varied parameters
    spectra/run_id=ID/part.parquet   amplitude spectrum of wx: f_hz [Hz], amp_wx [rad/s] + parameters
    results/ID.json                  the run's summary row: written last, so it marks the run done
    summary.parquet, summary.csv     every result row: parameters, status, error, peaks, FMM, deviations

Before any run starts, :func:`check_sweep` estimates the memory and wall time of each run
(the time-domain MPM's as `spinsail mpm run` estimates them, the linear stage's dense
eigenproblem from the mesh size) and refuses a sweep beyond the limits of one MPM run unless
forced; :func:`plan_runs` refuses more than ``max_runs`` runs before it makes any.

The planning functions here are pure; :func:`execute_run` is the stage runner of one
run (it writes files) and :func:`run_in_worker` is what a dask worker calls: it turns any
error that escapes a run into a ``TaskFailed`` that carries the message alone (a MemoryError
or an exception that cannot be pickled would otherwise not reach the client).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
import shutil
import socket
import time
import traceback
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from spinsail.core import arguments, products
from spinsail.core.errors import InputError
from spinsail.core.inputs import read_input
from spinsail.core.products import write_parquet
from spinsail.core.tomlfile import parse_toml, read_toml
from spinsail.core.tomltable import suggest
from spinsail.core.telemetry import read_telemetry
from spinsail.pipeline.analysis import chain
from spinsail.pipeline.compare.match import assign_modes
from spinsail.pipeline.orchestration.cluster import TaskFailed
from spinsail.sim.config import spacecraft_from_mapping
from spinsail.sim.fmm import MODE_NAMES, craft_modes
from spinsail.sim.mpm import linear
from spinsail.sim.mpm.scenario import (DEFAULT_SCENARIOS, Scenario, geometry_from_spacecraft, load_scenario,
                                        with_overrides)
from spinsail.sim.mpm.stage import (Resources, RunInterrupted, check_resources, estimate_resources,
                                    estimate_without_stepping, prepare, run_scenario)
from spinsail.sim.mpm.thrusters import Firing, load_firing

STAGES = ("spectrum", "peaks", "fmm", "linear")
# The FMM's modes as the summary's column keys, by their names: fmm_B0, mpm_B0, dev_B0, linear_B0, ...
MODE_KEYS = tuple(MODE_NAMES)
# Result rows recorded before the columns took the modes' names spelt them in lower case (fmm_b0).
LEGACY_MODE_KEYS = {key.lower(): key for key in MODE_KEYS}
# A measured mode is the highest peak assigned to an FMM mode within this fraction of it (assign_modes).
MODE_BAND = 0.15
# Peaks below 5/T are the residue of detrending (as `spinsail peaks` defaults).
F_MIN_BINS = 5.0
# How many of the highest peaks the summary keeps as columns peak_N_f_hz.
SUMMARY_PEAKS = 5
DEFAULT_SETTLE_FRACTION = 0.1  # settle_s default: a tenth of the span (start-up transient)
RESULT_KIND = "sweep result"  # a run's result row, results/ID.json
RUN_ID_LENGTH = 16  # hex digits of sha256: collisions are not a concern for thousands of runs
# The most runs a sweep plans unless its file raises it (sweep.max_runs): a grid of 100 x 100. A grid
# of 1000 x 1000 is more often a slip than a plan, and planning it alone holds a million configs.
MAX_RUNS = 10_000
# Up to this many particles the sweep prepares the base config's run before it starts (mesh, model,
# stable step: a few seconds at most) for a wall-time estimate with the step; a larger mesh is left
# to each run's worker, which prepares it anyway.
STEP_ESTIMATE_MAX_PARTICLES = 20_000
SWEEP_KEYS = {"name", "config", "scenario", "scenarios", "out", "stages", "settle_s", "samples", "seed",
              "max_runs"}
PARAMETER_KEYS = {"key", "values", "range", "random"}
SUMMARY_UNITS = {
    "run_id": "hash of parameters, base config and scenario", "status": "done | failed",
    "error": "text", "wall_s": "s", "cpu_s": "s (worker process CPU time)",
    "spin_rate_hz": "Hz",
    **{f"peak_{k}_f_hz": "Hz" for k in range(1, SUMMARY_PEAKS + 1)},
    **{f"peak_{k}_f_norm": "1 (f / spin rate)" for k in range(1, SUMMARY_PEAKS + 1)},
    **{f"peak_{k}_amplitude": "rad/s" for k in range(1, SUMMARY_PEAKS + 1)},
    **{f"fmm_{m}": "1 (f / spin rate)" for m in MODE_KEYS},
    **{f"mpm_{m}": "1 (f / spin rate)" for m in MODE_KEYS},
    **{f"dev_{m}": "1 (mpm / fmm - 1)" for m in MODE_KEYS},
    **{f"linear_{m}": "1 (f / spin rate)" for m in MODE_KEYS},
    **{f"dev_linear_{m}": "1 (linear / fmm - 1)" for m in MODE_KEYS},
    "fmm_stable": "bool", "fmm_reason": "text",
}


@dataclass(frozen=True)
class Parameter:
    """One varied config key and how its values are chosen."""

    key: str  # dotted path into the config TOML; integers index arrays of tables
    kind: str  # "grid" | "random"
    values: tuple[float, ...] = ()  # grid values
    low: float = math.nan  # random: uniform in [low, high] (in log space when log)
    high: float = math.nan
    log: bool = False
    integer: bool = False  # the base config holds an integer there


@dataclass(frozen=True)
class Sweep:
    """A parsed, validated sweep file."""

    name: str
    source: str
    config_path: Path
    config: Mapping[str, Any]  # the parsed base config TOML
    config_sha256: str
    scenario: Scenario  # with the [mpm] overrides applied
    scenarios_path: Path  # the scenario file it came from, which holds its [firing.NAME] (if any)
    firing: Firing  # the scenario's thruster firing (no pulses if none)
    parameters: tuple[Parameter, ...]
    stages: tuple[str, ...]
    settle_s: float
    samples: int
    seed: int
    out: Path
    max_runs: int = MAX_RUNS


@dataclass(frozen=True)
class RunSpec:
    """Everything a worker needs to do one run (picklable, no open files)."""

    run_id: str
    params: dict[str, float]
    config: dict[str, Any]  # the varied config mapping
    config_source: str
    scenario: Scenario
    scenarios_toml: str  # the text of the scenario's file (its [firing.NAME]), written beside the run's config
    stages: tuple[str, ...]
    settle_s: float


# ---- parsing and validation -------------------------------------------------------------------

def _lookup(mapping: Any, key: str, where: str) -> Any:
    node = mapping
    for part in key.split("."):
        if isinstance(node, Mapping) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            raise InputError(f"{where}: key {key!r}: the config has no {part!r} there; "
                             f"give a dotted key of the config TOML such as 'sail.tip_mass_kg'")
    return node


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where}: expected a finite number; got {value!r}")
    return float(value)


def _parameter(t: Any, i: int, config: Mapping[str, Any], source: str) -> Parameter:
    where = f"{source}: parameter[{i}]"
    if not isinstance(t, Mapping):
        raise InputError(f"{where}: expected a table [[parameter]] with key and values/range/random")
    unknown = set(t) - PARAMETER_KEYS
    if unknown:
        raise InputError(f"{where}: unknown keys {sorted(unknown)}{suggest(min(unknown), PARAMETER_KEYS)}; "
                         f"allowed: {sorted(PARAMETER_KEYS)}")
    key = t.get("key")
    if not isinstance(key, str) or not key:
        raise InputError(f"{where}.key: give the dotted config key to vary, e.g. 'sail.tip_mass_kg'")
    where = f"{source}: parameter {key!r}"
    base = _lookup(config, key, where)
    if isinstance(base, bool) or not isinstance(base, (int, float)):
        raise InputError(f"{where}: the config's value there is {base!r}; only numbers can be varied")
    integer = isinstance(base, int)
    given = [k for k in ("values", "range", "random") if k in t]
    if len(given) != 1:
        raise InputError(f"{where}: give exactly one of values, range, random; got {given or 'none'}")
    kind = given[0]
    if kind == "values":
        vals = t["values"]
        if not isinstance(vals, list) or not vals:
            raise InputError(f"{where}.values: expected a non-empty list of numbers")
        values = tuple(_number(v, f"{where}.values[{j}]") for j, v in enumerate(vals))
    elif kind == "range":
        r = t["range"]
        if not isinstance(r, Mapping) or set(r) != {"start", "stop", "num"}:
            raise InputError(f"{where}.range: expected {{start = A, stop = B, num = N}}")
        num = r["num"]
        if isinstance(num, bool) or not isinstance(num, int) or not 1 <= num <= arguments.MAX_COUNT:
            raise InputError(f"{where}.range.num: expected an integer in [1, {arguments.MAX_COUNT}]; got {num!r}")
        start, stop = _number(r["start"], f"{where}.range.start"), _number(r["stop"], f"{where}.range.stop")
        values = tuple(float(v) for v in np.linspace(start, stop, num))
    else:
        r = t["random"]
        if not isinstance(r, Mapping) or not {"low", "high"} <= set(r) or set(r) - {"low", "high", "log"}:
            raise InputError(f"{where}.random: expected {{low = A, high = B}} (optional log = true)")
        low, high = _number(r["low"], f"{where}.random.low"), _number(r["high"], f"{where}.random.high")
        log = r.get("log", False)
        if not isinstance(log, bool):
            raise InputError(f"{where}.random.log: expected true or false; got {log!r}")
        if not low < high or (log and low <= 0):
            raise InputError(f"{where}.random: need low < high (and low > 0 with log); got {low:g}, {high:g}")
        if integer:
            raise InputError(f"{where}: the config holds an integer there; random draws are for real values, "
                             f"use values or range")
        return Parameter(key, "random", (), low, high, log, False)
    if integer:
        if any(v != round(v) for v in values):
            raise InputError(f"{where}: the config holds an integer there; give whole numbers")
        values = tuple(float(round(v)) for v in values)
    if len(set(values)) != len(values):
        raise InputError(f"{where}: values repeat ({list(values)}); each run must be distinct")
    return Parameter(key, "grid", values, integer=integer)


def parse_sweep(data: Mapping[str, Any], source: str, folder: Path, config: Mapping[str, Any],
                config_path: Path, config_sha256: str, scenario: Scenario, scenarios_path: Path,
                firing: Firing | None = None) -> Sweep:
    """Validate a parsed sweep file (the base config and scenario already read)."""
    top_unknown = set(data) - {"sweep", "mpm", "parameter"}
    if top_unknown:
        raise InputError(f"{source}: unknown tables {sorted(top_unknown)}"
                         f"{suggest(min(top_unknown), ('sweep', 'mpm', 'parameter'))}; "
                         "allowed: [sweep], [mpm], [[parameter]]")
    s = data["sweep"]
    unknown = set(s) - SWEEP_KEYS
    if unknown:
        raise InputError(f"{source}: [sweep] unknown keys {sorted(unknown)}{suggest(min(unknown), SWEEP_KEYS)}; "
                         f"allowed: {sorted(SWEEP_KEYS)}")
    name = s.get("name", Path(source).stem)
    problem = arguments.name_problem(name) if isinstance(name, str) else f"not a string ({type(name).__name__})"
    if problem is not None:
        default = "" if "name" in s else " (the file's stem: name it in [sweep])"
        raise InputError(f"{source}: sweep.name: {name!r}{default}: {problem}; give a name of {arguments.NAME_RULE}")
    stages = s.get("stages", list(STAGES))
    if not isinstance(stages, list) or any(not isinstance(st, str) or st not in STAGES for st in stages):
        raise InputError(f"{source}: sweep.stages: expected a list of {list(STAGES)}; got {stages!r}")
    if not stages:
        raise InputError(f"{source}: sweep.stages: empty, so a run would give nothing; give at least one of "
                         f"{list(STAGES)}, or leave the key out for all of them")
    if len(set(stages)) != len(stages):
        raise InputError(f"{source}: sweep.stages: {stages!r} names a stage twice; name each once")
    if "peaks" in stages and "spectrum" not in stages:
        raise InputError(f"{source}: sweep.stages: peaks needs spectrum; add 'spectrum'")
    settle = s.get("settle_s", DEFAULT_SETTLE_FRACTION * scenario.duration_s)
    settle = _number(settle, f"{source}: sweep.settle_s")
    if not 0 <= settle < scenario.duration_s:
        raise InputError(f"{source}: sweep.settle_s = {settle:g} s: must be in [0, duration_s = "
                         f"{scenario.duration_s:g} s)")
    params_raw = data.get("parameter", [])
    if not isinstance(params_raw, list) or not params_raw:
        raise InputError(f"{source}: no [[parameter]] tables; give at least one parameter to vary")
    params = tuple(_parameter(t, i, config, source) for i, t in enumerate(params_raw))
    keys = [p.key for p in params]
    if len(set(keys)) != len(keys):
        raise InputError(f"{source}: parameter keys repeat ({keys}); vary each key once")
    has_random = any(p.kind == "random" for p in params)
    samples = s.get("samples", 0 if not has_random else None)
    if has_random and (isinstance(samples, bool) or not isinstance(samples, int)
                       or not 1 <= samples <= arguments.MAX_COUNT):
        raise InputError(f"{source}: sweep.samples: random parameters need samples = N (an integer in "
                         f"[1, {arguments.MAX_COUNT}])")
    if not has_random and samples not in (0, None):
        raise InputError(f"{source}: sweep.samples = {samples!r} but no parameter is random; drop it")
    seed = s.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"{source}: sweep.seed: expected an integer >= 0; got {seed!r}")
    max_runs = s.get("max_runs", MAX_RUNS)
    if isinstance(max_runs, bool) or not isinstance(max_runs, int) or not 1 <= max_runs <= arguments.MAX_COUNT:
        raise InputError(f"{source}: sweep.max_runs: expected an integer in [1, {arguments.MAX_COUNT}]; got "
                         f"{max_runs!r}")
    out = s.get("out")
    if out is not None and not isinstance(out, str):
        raise InputError(f"{source}: sweep.out: expected a path string; got {out!r}")
    out_path = Path(os.path.normpath(folder / out)) if out else Path("outputs") / "sweeps" / name
    return Sweep(name, source, config_path, config, config_sha256, scenario, Path(scenarios_path),
                 firing if firing is not None else Firing(), params, tuple(stages), settle, int(samples or 0), seed,
                 out_path, max_runs)


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read a sweep file, its base config and its scenario; InputError naming the key on bad input."""
    path = Path(path)
    source = str(path)
    data = read_toml(path, "sweep")
    s = data.get("sweep")
    if not isinstance(s, Mapping):
        raise InputError(f"{path}: no [sweep] table; give sweep.config and sweep.scenario")
    for key in ("config", "scenario"):
        if not isinstance(s.get(key), str):
            raise InputError(f"{path}: sweep.{key}: missing or not a string; name the base {key}")
    folder = path.parent
    config_path = folder / s["config"]
    if not config_path.exists():
        raise InputError(f"{path}: sweep.config: no such file {config_path}; paths are relative to the "
                         f"sweep file")
    config_bytes = read_input(config_path, "config")
    config = parse_toml(config_bytes, config_path, "config")
    scenarios = folder / s["scenarios"] if isinstance(s.get("scenarios"), str) else DEFAULT_SCENARIOS
    scenario = load_scenario(s["scenario"], scenarios)
    overrides = data.get("mpm", {})
    if not isinstance(overrides, Mapping):
        raise InputError(f"{path}: [mpm]: expected a table of scenario overrides")
    allowed = {f.name for f in fields(Scenario)} - {"name", "description"}
    bad = set(overrides) - allowed
    if bad:
        raise InputError(f"{path}: [mpm] unknown keys {sorted(bad)}{suggest(min(bad), allowed)}; "
                         f"allowed: scenario fields {sorted(allowed)}")
    scenario = with_overrides(scenario, _where=f"{path}: [mpm] overrides of scenario {scenario.name}", **overrides)
    spacecraft_from_mapping(config, source=str(config_path))  # a bad base config fails here, not in every run
    firing = load_firing(scenario.name, scenarios)  # a bad [firing] table fails here, not in every run
    return parse_sweep(data, source, folder, config, config_path, hashlib.sha256(config_bytes).hexdigest(),
                       scenario, scenarios, firing)


# ---- planning (pure) ---------------------------------------------------------------------------

def parameter_points(params: Sequence[Parameter], samples: int, seed: int) -> list[dict[str, float]]:
    """Every run's parameter values: grid product x ``samples`` seeded random draws."""
    grid = [p for p in params if p.kind == "grid"]
    rand = [p for p in params if p.kind == "random"]
    draws: list[dict[str, float]] = [{}]
    if rand:
        rng = np.random.default_rng(seed)
        u = rng.random((samples, len(rand)))
        draws = []
        for row in u:
            d = {}
            for p, x in zip(rand, row):
                v = (math.exp(math.log(p.low) + x * (math.log(p.high) - math.log(p.low))) if p.log
                     else p.low + x * (p.high - p.low))
                d[p.key] = float(v)
            draws.append(d)
    points = []
    for combo in itertools.product(*(p.values for p in grid)):
        for d in draws:
            point = {p.key: (int(v) if p.integer else float(v)) for p, v in zip(grid, combo)}
            point.update(d)
            points.append({p.key: point[p.key] for p in params})  # the file's order
    return points


def run_id(params: Mapping[str, float], config_sha256: str, scenario: Scenario, firing: Firing | None = None) -> str:
    """Deterministic id of a run: hash of its parameter values, the base config, the scenario and its firing.

    A scenario without pulses hashes as it did before sweeps applied firings; one with pulses
    hashes them too, so that results of runs made without its firing are not taken for its own.
    """
    doc = {"params": {k: repr(float(v)) for k, v in sorted(params.items())}, "config": config_sha256,
           "scenario": asdict(scenario)}
    if firing is not None and firing.pulses:
        doc["firing"] = asdict(firing)
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:RUN_ID_LENGTH]


def varied_config(config: Mapping[str, Any], params: Mapping[str, float]) -> dict[str, Any]:
    """A deep copy of the config mapping with each dotted key set to its value."""
    new = copy.deepcopy(dict(config))
    for key, value in params.items():
        *head, last = key.split(".")
        node = new
        for part in head:
            node = node[int(part)] if isinstance(node, list) else node[part]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    return new


def run_count(sweep: Sweep) -> int:
    """How many runs the sweep has: the product of the grid's sizes times the random draws."""
    return math.prod(len(p.values) for p in sweep.parameters if p.kind == "grid") * max(sweep.samples, 1)


def plan_runs(sweep: Sweep) -> list[RunSpec]:
    """The runs of a sweep, in a stable order; InputError beyond ``sweep.max_runs``, before any is made."""
    n = run_count(sweep)
    if n > sweep.max_runs:
        sizes = " x ".join([str(len(p.values)) for p in sweep.parameters if p.kind == "grid"]
                           + ([f"{sweep.samples} draws"] if sweep.samples else []))
        raise InputError(f"{sweep.source}: {n} runs ({sizes}), beyond the limit of {sweep.max_runs}; vary fewer "
                         f"values, or raise it with sweep.max_runs = N in the [sweep] table")
    # A worker gets the scenario file's text, not its path: the path may not exist where it runs.
    scenarios_toml = sweep.scenarios_path.read_text(encoding="utf-8")
    runs = []
    for point in parameter_points(sweep.parameters, sweep.samples, sweep.seed):
        rid = run_id(point, sweep.config_sha256, sweep.scenario, sweep.firing)
        label = ", ".join(f"{k} = {v:g}" for k, v in point.items())
        runs.append(RunSpec(rid, point, varied_config(sweep.config, point),
                            f"{sweep.config_path} with {label}", sweep.scenario, scenarios_toml,
                            sweep.stages, sweep.settle_s))
    ids = [r.run_id for r in runs]
    if len(set(ids)) != len(ids):
        raise InputError(f"{sweep.source}: two runs have the same parameters; make the values distinct")
    return runs


# ---- resources (pure, before any run) ---------------------------------------------------------

def run_resources(sweep: Sweep) -> list[Resources]:
    """What each run of the sweep costs, by stage: the linear modes, the time-domain MPM (if run).

    Every run has the scenario's mesh, so the memory holds for each run alike. The time-domain
    run's wall time is the least it can be (one step per sample); :func:`check_sweep` then takes
    the base config's step where the mesh is small enough to prepare at once.
    """
    geometry = geometry_from_spacecraft(spacecraft_from_mapping(sweep.config, source=str(sweep.config_path)))
    out = []
    if "linear" in sweep.stages:
        out.append(estimate_without_stepping(sweep.scenario, geometry, full_modes=True))
    if time_domain(sweep.stages):
        out.append(estimate_resources(sweep.scenario, least=True, geometry=geometry))
    return out


def check_sweep(sweep: Sweep, force: bool = False) -> list[Resources]:
    """Refuse (InputError naming the sweep file) a sweep one of whose runs is beyond the resource
    limits of an MPM run (docs/errors.md), unless ``force``; return the estimates.

    A time-domain run within the limits before its step is known, on a mesh of at most
    STEP_ESTIMATE_MAX_PARTICLES, is estimated again with the step of the base config (the varied
    runs' steps differ a little; each run's worker checks its own).
    """
    estimates = run_resources(sweep)
    for i, res in enumerate(estimates):
        _within_limits(sweep, res, force)
        if res.least and res.particles <= STEP_ESTIMATE_MAX_PARTICLES:
            estimates[i] = prepare(sweep.config_path, sweep.scenario, force=True).resources
            _within_limits(sweep, estimates[i], force)
    return estimates


def _within_limits(sweep: Sweep, res: Resources, force: bool) -> None:
    try:
        check_resources(res, sweep.scenario, force)
    except InputError as exc:
        raise InputError(f"{sweep.source}: [mpm] each run of {exc}") from None


# ---- results on disk ---------------------------------------------------------------------------

LOCK_NAME = "sweep.lock"


def _holder_alive(pid: int, host: str) -> bool:
    """Whether the process that wrote a lock may still run (another host's cannot be checked: assume so)."""
    if host != socket.gethostname():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextmanager
def folder_lock(out: Path) -> Iterator[Path]:
    """Hold ``out/sweep.lock`` while a sweep writes to ``out``: a second sweep on the same folder is refused.

    The lock holds the writer's pid and host. A lock whose process has ended on this host
    (a killed sweep) is stale and is taken over.
    """
    out.mkdir(parents=True, exist_ok=True)
    lock = out / LOCK_NAME
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            break
        except FileExistsError:
            try:
                pid_text, host = lock.read_text(encoding="utf-8").split()[:2]
                pid = int(pid_text)
            except (OSError, ValueError):
                pid, host = -1, "?"
            if pid > 0 and _holder_alive(pid, host):
                raise InputError(f"{out}: another sweep (pid {pid} on {host}) is writing to this folder; wait for "
                                 f"it to finish, give another --out, or remove {lock} if that process is gone")
            lock.unlink(missing_ok=True)  # stale: its sweep was killed
    else:
        raise InputError(f"{lock}: could not take the sweep lock; another sweep started at the same moment?")
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(f"{os.getpid()} {socket.gethostname()}\n")
    try:
        yield lock
    finally:
        lock.unlink(missing_ok=True)


def result_path(out: Path, rid: str) -> Path:
    return Path(out) / "results" / f"{rid}.json"


def partition_path(out: Path, dataset: str, rid: str) -> Path:
    return Path(out) / dataset / f"run_id={rid}" / "part.parquet"


def write_result(out: Path, rid: str, row: Mapping[str, Any], *, lost_worker: bool = False) -> Path:
    """Record a run's result row (NaN where a number is missing); the run is done or failed from then on.

    A row recorded for a run whose worker died is one line, the others one key a line, as they
    have always been written.
    """
    return products.write_json(result_path(out, rid), row, kind=RESULT_KIND, indent=None if lost_worker else 1,
                               sort_keys=False, allow_nan=True, final_newline=False)


def read_results(out: Path) -> dict[str, dict]:
    """Every recorded result row, by run id."""
    folder = Path(out) / "results"
    rows = {}
    if folder.is_dir():
        for p in sorted(folder.glob("*.json")):
            corrupt = InputError(f"{p}: not a sweep result row (corrupt); delete it and run the sweep again to "
                                 f"redo that run")
            try:
                row = products.read_json(p, kind=RESULT_KIND, hint="")
            except InputError:
                raise corrupt from None
            if not isinstance(row, dict) or not isinstance(row.get("status"), str):
                raise corrupt
            rows[p.stem] = row
    return rows


def pending_runs(runs: Sequence[RunSpec], results: Mapping[str, dict], retry_failed: bool = False
                 ) -> list[RunSpec]:
    """The runs with no result yet (and failed ones too when ``retry_failed``)."""
    return [r for r in runs if r.run_id not in results
            or (retry_failed and results[r.run_id].get("status") != "done")]


# ---- the numbers of one run (pure) ------------------------------------------------------------

def measured_modes(f_norm: np.ndarray, amplitude: np.ndarray, fmm: Sequence[float]) -> list[float]:
    """Each FMM mode's measured counterpart: the highest peak assigned to it within MODE_BAND (nan if none)."""
    a = assign_modes(np.asarray(f_norm), dict(zip(MODE_KEYS, fmm, strict=True)), amplitude=np.asarray(amplitude),
                     strategy="highest", tolerance=MODE_BAND)
    return list(a.mode_f_norm(f_norm).values())


def spectral_summary(frame: pd.DataFrame, meta: Mapping[str, Any], settle_s: float, with_peaks: bool
                     ) -> tuple[pd.DataFrame, dict[str, float], pd.DataFrame | None]:
    """A run's telemetry through the pipeline's stages: window after ``settle_s``, spectrum, peaks.

    Returns (spectrum frame, numbers, peaks table or None).
    """
    t = frame["t"].to_numpy()
    dt = float(meta["sample_period_s"])
    after = t >= settle_s - 1e-9 * dt
    params = chain.WindowParams(start_s=float(t[after][0]), duration_s=int(np.count_nonzero(after)) * dt)
    window, wmeta, _ = chain.window_product(frame, dict(meta), params)
    spectrum, smeta = chain.spectrum_product(window, wmeta)
    numbers = {"spin_rate_hz": float(wmeta["spin_rate_hz"])}
    if not with_peaks:
        return spectrum, numbers, None
    found, _ = chain.peaks_product(spectrum, smeta)
    return spectrum, numbers, found


# ---- one run (the stage runner a worker calls) ----------------------------------------------

def _write_table(frame: pd.DataFrame, params: Mapping[str, float], units: Mapping[str, str], dest: Path,
                 meta: Mapping[str, Any] | None = None) -> None:
    """Write ``frame`` with the run's parameters as constant columns (one hive partition)."""
    frame = frame.copy()
    for k, v in params.items():
        frame[k] = v
    columns = {**{c: (None, units.get(c, "1")) for c in frame.columns if c not in params},
               **{k: (None, units.get(k, "config unit (key suffix)")) for k in params}}
    write_parquet(frame, dict(meta or {}), dest, columns, compression="snappy")


def time_domain(stages: Sequence[str]) -> bool:
    """Whether a run with these stages integrates the MPM in time: not for the linear lines alone."""
    return "spectrum" in stages or "linear" not in stages


def execute_run(run: RunSpec, out: str | os.PathLike, force: bool = False) -> dict:
    """Do one run: the FMM and the linear MPM if asked, the time-domain MPM and its stages unless
    the linear lines are all it asks for (:func:`time_domain`); write its partitions and its
    result row; return the row. ``force``: run beyond the resource limits (docs/errors.md).

    Never raises for a failed run: the error goes into the row (status "failed"); running out of
    memory says so. A Ctrl-C is no failure of the run: it raises KeyboardInterrupt and records
    nothing, so the run is pending again.
    """
    out = Path(out)
    start, cpu_start = time.perf_counter(), time.process_time()
    row: dict[str, Any] = {"run_id": run.run_id, **run.params, "status": "failed", "error": "",
                           "pid": os.getpid(), "started_unix_s": time.time()}
    work = out / "work" / run.run_id
    try:
        craft = spacecraft_from_mapping(run.config, source=run.config_source)
        if "fmm" in run.stages:
            m = craft_modes(craft)
            row["fmm_stable"] = bool(m.stable)
            row["fmm_reason"] = m.reason
            for name, key in zip(MODE_NAMES, MODE_KEYS, strict=True):
                b = m.get(name)
                row[f"fmm_{key}"] = math.nan if b is None else float(b)
        if "linear" in run.stages:
            spin = run.scenario.spin_rate_hz or craft.spin_rate_hz
            row["spin_rate_hz"] = spin  # the time-domain stages replace it by the run's mean spin
            geometry = geometry_from_spacecraft(craft)
            check_resources(estimate_without_stepping(run.scenario, geometry, full_modes=True), run.scenario, force)
            sail = linear.spinning_sail(geometry, run.scenario, spin)
            lines = linear.out_of_plane_modes(sail.prestress)
            if "fmm" in run.stages and row["fmm_stable"]:
                # As for the time-domain peaks: each FMM mode takes the strongest line near it
                # (two strong lines can sit near B0, and the three strongest are then not B0-B2).
                fmm = [row[f"fmm_{n}"] for n in MODE_KEYS]
                for name, b, b_fmm in zip(MODE_KEYS, measured_modes(lines.nu, lines.wx_response, fmm), fmm):
                    row[f"linear_{name}"] = b
                    row[f"dev_linear_{name}"] = b / b_fmm - 1.0
            else:
                row.update({f"linear_{name}": float(b)
                            for name, b in zip(MODE_KEYS, lines.strongest(len(MODE_KEYS)))})
        if time_domain(run.stages):
            if work.exists():
                shutil.rmtree(work)  # left by a run that was killed: start it afresh
            work.mkdir(parents=True)
            config_file = work / "config.toml"
            products.write_toml(config_file, run.config)
            scenarios_file = work / "scenarios.toml"
            scenarios_file.write_text(run.scenarios_toml, encoding="utf-8")
            telemetry = work / "run.parquet"
            run_scenario(config_file, run.scenario, scenarios_file, telemetry, force=force)
            frame, meta = read_telemetry(telemetry)
            _write_table(frame, run.params, meta["columns"], partition_path(out, "runs", run.run_id))
            if "spectrum" in run.stages:
                spectrum, numbers, found = spectral_summary(frame, meta, run.settle_s, "peaks" in run.stages)
                row.update(numbers)
                spectrum = spectrum[["f_hz", "amp_wx"]]
                _write_table(spectrum, run.params, {"f_hz": "Hz", "amp_wx": "rad/s"},
                             partition_path(out, "spectra", run.run_id))
                if found is not None:
                    for k in range(SUMMARY_PEAKS):
                        has = k < len(found)
                        row[f"peak_{k + 1}_f_hz"] = float(found["f_hz"].iloc[k]) if has else math.nan
                        row[f"peak_{k + 1}_f_norm"] = float(found["f_norm"].iloc[k]) if has else math.nan
                        row[f"peak_{k + 1}_amplitude"] = float(found["amplitude"].iloc[k]) if has else math.nan
                    if "fmm" in run.stages and row["fmm_stable"]:
                        fmm = [row[f"fmm_{n}"] for n in MODE_KEYS]
                        for name, b_mpm, b_fmm in zip(MODE_KEYS, measured_modes(found["f_norm"].to_numpy(),
                                                                                  found["amplitude"].to_numpy(), fmm),
                                                      fmm):
                            row[f"mpm_{name}"] = b_mpm
                            row[f"dev_{name}"] = b_mpm / b_fmm - 1.0
        row["status"] = "done"
        shutil.rmtree(work, ignore_errors=True)
    except RunInterrupted:
        raise KeyboardInterrupt from None  # Ctrl-C stops the sweep, not a failure of this run; it reruns afresh
    except Exception as exc:  # a failed run is recorded, never allowed to stop the sweep
        row["error"] = failure_message(exc)
    row["wall_s"] = time.perf_counter() - start
    row["cpu_s"] = time.process_time() - cpu_start  # cpu_s / wall_s: the share of a core the run got
    write_result(out, run.run_id, row)
    return row


def failure_message(exc: BaseException) -> str:
    """One line for a failed run: the error, and where it was raised; out of memory said in words."""
    frames = traceback.extract_tb(exc.__traceback__)
    at = f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    if isinstance(exc, MemoryError):
        return (f"MemoryError: the run ran out of memory{f' ({exc})' if str(exc) else ''}{at}; lower [mpm] "
                "resolution or duration_s, or give the workers more memory")
    return f"{type(exc).__name__}: {exc}{at}"


# ---- running on dask ------------------------------------------------------------------------

def run_in_worker(run: RunSpec, out: str, force: bool = False) -> dict:
    """:func:`execute_run` as a dask task: whatever escapes it comes back as
    :class:`~spinsail.pipeline.orchestration.cluster.TaskFailed`, its message in words.

    A MemoryError raised where the run could not record it (its result row unwritten), or an
    exception that cannot be pickled, would otherwise fail to reach the client and the sweep
    would wait for it for ever. The traceback is dropped with the exception, so that the
    memory it holds is freed before the message is sent.
    """
    try:
        return execute_run(run, out, force)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # noqa: BLE001 (every kind, or the client never hears of it)
        message = f"run {run.run_id}: {failure_message(exc)}"
    raise TaskFailed(message)


def run_pending(client, runs: list[RunSpec], out: Path, progress: bool = True, force: bool = False) -> list[dict]:
    """Submit each run to the cluster and collect the result rows as they finish (``force``: beyond
    the resource limits)."""
    from dask.distributed import as_completed

    # The key is the run id: a run is never submitted twice to the same scheduler.
    futures = [client.submit(run_in_worker, r, str(out), force, key=f"sweep-run-{r.run_id}", pure=False,
                             retries=1) for r in runs]
    rows = []
    bar = tqdm(total=len(futures), unit="run", disable=not progress, dynamic_ncols=True)
    for future in as_completed(futures):
        try:
            row = future.result()
        except Exception as exc:  # the run raised (TaskFailed) or its worker died twice: record, keep going
            rid = future.key.removeprefix("sweep-run-")
            error = str(exc) if isinstance(exc, TaskFailed) else f"{type(exc).__name__}: {exc}"
            row = {"run_id": rid, **next(r.params for r in runs if r.run_id == rid), "status": "failed",
                   "error": error}
            write_result(out, rid, row, lost_worker=True)
        rows.append(row)
        bar.set_postfix_str(f"failed {sum(r['status'] != 'done' for r in rows)}")
        bar.update(1)
    bar.close()
    return rows


# ---- the summary table ---------------------------------------------------------------------------

def current_keys(row: Mapping[str, Any]) -> dict[str, Any]:
    """A result row with the mode columns of rows recorded in lower case (fmm_b0) under their names (fmm_B0)."""
    out = {}
    for key, value in row.items():
        head, _, mode = key.rpartition("_")
        named = f"{head}_{LEGACY_MODE_KEYS.get(mode, mode)}"
        out[named if named in SUMMARY_UNITS else key] = value
    return out


def summary_frame(rows: Sequence[Mapping[str, Any]], param_keys: Sequence[str]) -> pd.DataFrame:
    """One row per run: run_id, parameters, status, error, then the numbers, in a fixed column order."""
    numbers = [c for c in SUMMARY_UNITS if c not in ("run_id", "status", "error")]
    columns = ["run_id", *param_keys, "status", "error", *numbers]
    frame = pd.DataFrame([{c: row.get(c) for c in columns} for row in map(current_keys, rows)], columns=columns)
    for c in numbers:
        if c not in ("fmm_stable", "fmm_reason"):
            frame[c] = pd.to_numeric(frame[c], errors="coerce").astype("float64")
    frame["fmm_reason"] = frame["fmm_reason"].astype("string")
    frame["fmm_stable"] = frame["fmm_stable"].astype("boolean")
    for c in ("run_id", "status", "error"):
        frame[c] = frame[c].astype("string")
    return frame.sort_values(list(param_keys) + ["run_id"], kind="stable").reset_index(drop=True)


def write_summary(sweep: Sweep, out: Path) -> pd.DataFrame:
    """Write summary.parquet and summary.csv from every result row on disk of the sweep's runs."""
    runs = {r.run_id for r in plan_runs(sweep)}
    rows = [r for rid, r in read_results(out).items() if rid in runs]
    frame = summary_frame(rows, [p.key for p in sweep.parameters])
    units = {**SUMMARY_UNITS, **{p.key: "config unit (key suffix)" for p in sweep.parameters}}
    write_parquet(frame, {"product": "sweep summary", "sweep": sweep.name}, Path(out) / "summary.parquet",
                  {c: (None, units.get(c, "1")) for c in frame.columns}, compression="snappy")
    products.write_csv(Path(out) / "summary.csv", frame, float_format=None)
    return frame
