"""Parameter sweeps: planning, restart after a kill, failed runs, bad sweep files."""

from __future__ import annotations

import json
import math
import os
import pickle
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyarrow.dataset as ds
import pytest
from click.testing import CliRunner

from spinsail.core.telemetry import read_telemetry
from spinsail.core.errors import InputError
from spinsail.pipeline.campaign import sweep as sweep_module
from spinsail.pipeline.campaign.sweep import (LOCK_NAME, SUMMARY_UNITS, check_sweep, execute_run,
                                              folder_lock, load_sweep, measured_modes, parameter_points,
                                              partition_path, plan_runs, read_results, result_path, run_count,
                                              run_id, run_in_worker, run_pending, summary_frame)
from spinsail.pipeline.cli import main
from spinsail.pipeline.orchestration.cluster import TaskFailed
from spinsail.sim.config import load_config, spacecraft_from_mapping
from spinsail.sim.fmm import MODE_NAMES, modes, params_from_mass
from spinsail.sim.mpm.stage import MEMORY_LIMIT_BYTES
from spinsail.sim.mass import mass_properties

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "sim" / "configs" / "ikaros.toml"
SPINSAIL = Path(sys.executable).parent / "spinsail"

# Ten runs: 5 hole radii x 2 tip masses. 0.5 m is inside the 0.8 m body, so those two runs fail.
SMALL_SWEEP = f"""
[sweep]
name = "small"
config = "{CONFIG}"
scenario = "free_oscillation"
out = "out"
stages = ["spectrum", "peaks", "fmm"]
settle_s = 5.0

[mpm]
resolution = 4      # 100 particles
duration_s = 60.0   # about a second of wall time per run

[[parameter]]
key = "sail.attachment_radius_m"
values = [0.5, 1.5, 1.7, 1.9, 2.1]

[[parameter]]
key = "sail.tip_mass_kg"
values = [0.4, 0.6]
"""


def _write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _wait_for(predicate, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError("timed out waiting for the sweep")
        time.sleep(0.05)


def _results(out: Path) -> dict[str, dict]:
    return read_results(out)


def test_killed_sweep_resumes_with_every_run_done_exactly_once(tmp_path):
    path = _write(tmp_path, SMALL_SWEEP)
    out = tmp_path / "out"
    runs = plan_runs(load_sweep(path))
    assert len(runs) == 10
    cmd = [str(SPINSAIL), "sweep", str(path), "--workers", "2", "--no-progress"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        done = lambda k: sum(r["status"] == "done" for r in _results(out).values()) >= k  # noqa: E731
        _wait_for(lambda: done(1), 90)
        # End one worker process mid-sweep: dask's nanny restarts it and the scheduler reruns its task.
        victim = next(r["pid"] for r in _results(out).values() if r["status"] == "done")
        os.kill(victim, signal.SIGKILL)
        _wait_for(lambda: done(3), 60)
    finally:
        # Then kill the whole sweep (scheduler, nannies, workers) part way.
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    before = {rid: (result_path(out, rid).read_bytes()) for rid in _results(out)}
    assert 3 <= len(before) < len(runs), "the sweep must be killed part way"
    status = json.loads(CliRunner().invoke(main, ["sweep", "status", str(path), "--json"]).output)
    assert status["pending"] == len(runs) - len(before) and status["done"] + status["failed"] == len(before)

    result = CliRunner().invoke(main, ["sweep", str(path), "--workers", "2", "--no-progress", "--json"])
    assert result.exit_code == 1, result.output  # two runs failed: a failed check, not success
    assert "2 of 10 runs failed" in result.stderr
    counts = json.loads(result.stdout.strip().splitlines()[-1])
    assert counts["ran"] == len(runs) - len(before)  # only what had no result
    assert (counts["done"], counts["failed"]) == (8, 2)

    after = _results(out)
    assert set(after) == {r.run_id for r in runs}
    for rid, text in before.items():  # runs finished before the kill were not run again
        assert result_path(out, rid).read_bytes() == text
    telemetry = ds.dataset(out / "runs", format="parquet", partitioning="hive").to_table().to_pandas()
    partitions = sorted(p.parent.name for p in (out / "runs").glob("run_id=*/*.parquet"))
    done_ids = sorted(f"run_id={rid}" for rid, r in after.items() if r["status"] == "done")
    assert partitions == done_ids  # one file per finished run, none for failed ones
    assert not telemetry.duplicated(["run_id", "t"]).any()
    assert telemetry.groupby("run_id", observed=True).size().eq(60).all()  # 60 s at 1 Hz each
    summary = pd.read_parquet(out / "summary.parquet")
    assert summary["run_id"].is_unique and len(summary) == len(runs)
    failed = summary[summary["status"] == "failed"]
    assert (failed["sail.attachment_radius_m"] == 0.5).all() and len(failed) == 2
    assert failed["error"].str.contains("sail.attachment_radius_m").all()


def test_failed_run_records_its_error_and_writes_no_partition(tmp_path):
    sweep = load_sweep(_write(tmp_path, SMALL_SWEEP))
    bad = next(r for r in plan_runs(sweep) if r.params["sail.attachment_radius_m"] == 0.5)
    row = execute_run(bad, tmp_path / "out")
    assert row["status"] == "failed"
    assert "sail.attachment_radius_m: must be >= body.radius_m" in row["error"]
    assert json.loads(result_path(tmp_path / "out", bad.run_id).read_text())["error"] == row["error"]
    assert not partition_path(tmp_path / "out", "runs", bad.run_id).exists()


def test_run_ids_are_a_function_of_the_parameters_and_the_scenario(tmp_path):
    sweep = load_sweep(_write(tmp_path, SMALL_SWEEP))
    a, b = plan_runs(sweep), plan_runs(load_sweep(tmp_path / "sweep.toml"))
    assert [r.run_id for r in a] == [r.run_id for r in b]
    assert len({r.run_id for r in a}) == len(a)
    longer = load_sweep(_write(tmp_path, SMALL_SWEEP.replace("duration_s = 60.0", "duration_s = 61.0"), "b.toml"))
    assert not {r.run_id for r in a} & {r.run_id for r in plan_runs(longer)}


def test_grid_times_seeded_random_draws(tmp_path):
    text = SMALL_SWEEP.replace('values = [0.4, 0.6]', 'random = {low = 0.3, high = 0.9, log = true}').replace(
        "settle_s = 5.0", "settle_s = 5.0\nsamples = 3\nseed = 7")
    s = load_sweep(_write(tmp_path, text))
    points = parameter_points(s.parameters, s.samples, s.seed)
    assert len(points) == 5 * 3
    tips = [p["sail.tip_mass_kg"] for p in points]
    assert all(0.3 <= v <= 0.9 for v in tips)
    assert tips[:3] == tips[3:6]  # the same draws crossed with every grid value
    assert parameter_points(s.parameters, s.samples, s.seed) == points
    assert parameter_points(s.parameters, s.samples, s.seed + 1) != points


def test_range_includes_both_ends(tmp_path):
    text = SMALL_SWEEP.replace("values = [0.5, 1.5, 1.7, 1.9, 2.1]", "range = {start = 1.5, stop = 2.1, num = 4}")
    s = load_sweep(_write(tmp_path, text))
    assert s.parameters[0].values == pytest.approx((1.5, 1.7, 1.9, 2.1))


def test_longer_tethers_lower_i2_over_i1_and_raise_every_fmm_mode(tmp_path):
    # sim/configs/ikaros.toml: a hinge line at the body rim would give I2/I1 = 0.92, the
    # paper's 0.78 needs it further out. The sweep's varied configs must show that trend.
    s = load_sweep(_write(tmp_path, SMALL_SWEEP))
    by_ra = {}
    for r in plan_runs(s):
        if r.params["sail.tip_mass_kg"] == 0.4 and r.params["sail.attachment_radius_m"] > 0.8:
            craft = spacecraft_from_mapping(r.config, r.config_source)
            assert craft.sail.attachment_radius_m == r.params["sail.attachment_radius_m"]
            mp = mass_properties(craft)
            by_ra[craft.sail.attachment_radius_m] = (mp.i2 / mp.i1, modes(params_from_mass(mp)).as_tuple())
    radii = sorted(by_ra)
    ratios = [by_ra[ra][0] for ra in radii]
    assert all(a > b for a, b in zip(ratios, ratios[1:]))
    for k in range(3):
        b = [by_ra[ra][1][k] for ra in radii]
        assert all(x < y for x, y in zip(b, b[1:]))
    assert s.config["sail"]["attachment_radius_m"] == load_config(CONFIG).sail.attachment_radius_m  # not edited


def test_measured_mode_is_the_highest_peak_near_each_fmm_mode():
    import numpy as np

    f_norm = np.array([0.88, 0.90, 1.40, 3.0])
    amp = np.array([1.0, 2.0, 5.0, 9.0])
    got = measured_modes(f_norm, amp, (0.89, 1.38, 1.9))
    assert got[:2] == [0.90, 1.40] and math.isnan(got[2])


BAD = {
    "unknown sweep key": ("settle_s = 5.0", "settle_s = 5.0\nsettle = 3", "[sweep] unknown keys ['settle']"),
    "key not in the config": ('key = "sail.tip_mass_kg"', 'key = "sail.tip_mas_kg"', "'sail.tip_mas_kg'"),
    "non-number value": ("[0.4, 0.6]", '[0.4, "x"]', "sail.tip_mass_kg'.values[1]"),
    "peaks without spectrum": ('["spectrum", "peaks", "fmm"]', '["peaks"]', "sweep.stages: peaks needs spectrum"),
    "random without samples": ("values = [0.4, 0.6]", "random = {low = 0.3, high = 0.9}", "sweep.samples"),
    "unknown scenario override": ("resolution = 4 ", "resolutoin = 4 ", "[mpm] unknown keys ['resolutoin']"),
    "varying a string": ('key = "sail.tip_mass_kg"', 'key = "name"', "only numbers can be varied"),
    "two ways of giving values": ("values = [0.4, 0.6]", "values = [0.4]\nrange = {start = 1, stop = 2, num = 2}",
                                  "give exactly one of values, range, random"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_sweep_file_exits_2_naming_the_key(tmp_path, case):
    old, new, message = BAD[case]
    assert old in SMALL_SWEEP
    path = _write(tmp_path, SMALL_SWEEP.replace(old, new, 1))
    result = CliRunner().invoke(main, ["sweep", str(path), "--workers", "1"])
    assert result.exit_code == 2, result.output
    assert message in result.output
    assert not (tmp_path / "out").exists()  # nothing ran, nothing written


def test_missing_sweep_file_exits_2(tmp_path):
    result = CliRunner().invoke(main, ["sweep", "status", str(tmp_path / "nope.toml")])
    assert result.exit_code == 2 and "no such sweep file" in result.output


def test_sweep_runs_on_an_existing_scheduler(tmp_path):
    from dask.distributed import LocalCluster

    text = SMALL_SWEEP.replace("values = [0.5, 1.5, 1.7, 1.9, 2.1]", "values = [1.6]")
    path = _write(tmp_path, text)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster:
        result = CliRunner().invoke(main, ["sweep", "run", str(path), "--scheduler", cluster.scheduler_address,
                                           "--no-progress", "--json"])
    assert result.exit_code == 0, result.output
    counts = json.loads(result.output.strip().splitlines()[-1])
    assert (counts["runs"], counts["done"], counts["failed"]) == (2, 2, 0)
    status = CliRunner().invoke(main, ["sweep", "status", str(path), "--json"])
    assert json.loads(status.output)["pending"] == 0


def test_second_sweep_on_a_folder_in_use_is_refused(tmp_path):
    path = _write(tmp_path, SMALL_SWEEP)
    out = tmp_path / "out"
    with folder_lock(out) as lock:  # this process holds the folder, as a running sweep would
        result = CliRunner().invoke(main, ["sweep", "run", str(path), "--workers", "1", "--no-progress"])
        assert result.exit_code == 2, result.output
        assert f"pid {os.getpid()}" in result.output and "another sweep" in result.output
        assert lock.is_file() and not (out / "summary.parquet").exists()
    assert not lock.exists()


def test_lock_of_a_killed_sweep_is_taken_over(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK_NAME).write_text(f"{dead.pid} {socket.gethostname()}\n", encoding="utf-8")
    with folder_lock(out) as lock:
        assert lock.read_text(encoding="utf-8").split()[0] == str(os.getpid())
    assert not lock.exists()


# A reorientation in miniature: a flat sail and one thruster pulse early in a short span.
KICK_SCENARIOS = """
[scenario.kick]
resolution = 4
split_quadrants = true
stiffness_scale = 0.01
tether_stiffness_scale = 0.01
compression_alpha = 0.01
damping_ratio = 0.02
safety_factor = 0.8
duration_s = 12.0
sample_rate_hz = 1.0
spin_rate_hz = 0.0247
diagnostics_interval_s = 4.0
snapshot_interval_s = 6.0

[firing.kick]
plume = true
[[firing.kick.pulses]]
group = [3, 4]
start_s = 2.0
duration_s = 0.5
period_s = 40.5
count = 1
"""

# The sweep varies the tip mass over one value, the base config's own, so its run is the craft as written.
KICK_SWEEP = f"""
[sweep]
config = "{CONFIG}"
scenario = "kick"
scenarios = "scenarios.toml"
out = "out"
stages = ["spectrum"]
settle_s = 0.0

[[parameter]]
key = "sail.tip_mass_kg"
values = [{load_config(CONFIG).sail.tip_mass_kg!r}]
"""


def test_sweep_run_of_a_firing_scenario_is_the_mpm_run_of_it_bit_for_bit(tmp_path):
    _write(tmp_path, KICK_SCENARIOS, "scenarios.toml")
    sweep = load_sweep(_write(tmp_path, KICK_SWEEP))
    [run] = plan_runs(sweep)
    row = execute_run(run, tmp_path / "out")
    assert row["status"] == "done", row["error"]
    swept = pd.read_parquet(partition_path(tmp_path / "out", "runs", run.run_id))[["t", "wx", "wy", "wz"]]

    single = tmp_path / "single.parquet"
    res = CliRunner().invoke(main, ["mpm", "run", str(CONFIG), "--scenario", "kick", "--scenarios",
                                    str(tmp_path / "scenarios.toml"), "--out", str(single), "--no-progress"])
    assert res.exit_code == 0, res.output
    frame, meta = read_telemetry(single)
    assert "thruster firing [firing.kick]" in meta["notes"]
    assert (frame["wx"].abs() > 0).any() and (frame["wy"].abs() > 0).any()  # the pulse tipped the spin axis
    pd.testing.assert_frame_equal(swept.reset_index(drop=True), frame[["t", "wx", "wy", "wz"]], check_exact=True)


def test_a_firing_enters_the_run_id_and_a_scenario_without_one_keeps_its_id(tmp_path):
    _write(tmp_path, KICK_SCENARIOS, "scenarios.toml")
    with_firing = load_sweep(_write(tmp_path, KICK_SWEEP))
    _write(tmp_path, KICK_SCENARIOS.split("[firing.kick]")[0], "scenarios.toml")
    without = load_sweep(tmp_path / "sweep.toml")
    assert with_firing.firing.pulses and not without.firing.pulses
    [a], [b] = plan_runs(with_firing), plan_runs(without)
    assert a.run_id != b.run_id
    assert b.run_id == run_id(b.params, without.config_sha256, without.scenario)


LINEAR_SWEEP = f"""
[sweep]
name = "linear"
config = "{CONFIG}"
scenario = "free_oscillation"
out = "out"
stages = ["linear", "fmm"]

[mpm]
resolution = 4

[[parameter]]
key = "sail.attachment_radius_m"
values = [1.4, 1.9, 2.4]
"""


def test_linear_stage_alone_integrates_nothing_and_follows_the_fmm_with_the_hole_radius(tmp_path):
    """The linear MPM's lines as a sweep stage: no time-domain run (no telemetry partition), each
    FMM mode's line within a few per cent of it, and moving the same way as the FMM's when the
    hole radius (the tethers' length) changes."""
    path = _write(tmp_path, LINEAR_SWEEP)
    runs = plan_runs(load_sweep(path))
    rows = sorted((execute_run(r, tmp_path / "out") for r in runs), key=lambda row: row["sail.attachment_radius_m"])
    assert [row["status"] for row in rows] == ["done"] * 3, [row["error"] for row in rows]
    assert not (tmp_path / "out" / "runs").exists() and not (tmp_path / "out" / "work").exists()
    for m, bound in (("B0", 0.02), ("B1", 0.03), ("B2", 0.06)):
        linear_b = [row[f"linear_{m}"] for row in rows]
        fmm_b = [row[f"fmm_{m}"] for row in rows]
        assert max(abs(row[f"dev_linear_{m}"]) for row in rows) < bound, (m, linear_b, fmm_b)
        assert all(b > a for a, b in zip(linear_b, linear_b[1:])), (m, linear_b)
        assert all(b > a for a, b in zip(fmm_b, fmm_b[1:])), (m, fmm_b)


def test_linear_stage_takes_the_line_near_each_fmm_mode_not_the_three_strongest(tmp_path):
    """At a 1.4 m hole radius and a light tip mass, two strong lines sit near B0: the three
    strongest are then not B0, B1 and B2, and the stage assigns by the FMM instead."""
    text = LINEAR_SWEEP.replace("values = [1.4, 1.9, 2.4]", "values = [1.4]") + """
[[parameter]]
key = "sail.tip_mass_kg"
values = [0.3]
"""
    (run,) = plan_runs(load_sweep(_write(tmp_path, text)))
    row = execute_run(run, tmp_path / "out")
    assert row["status"] == "done", row["error"]
    for m in ("B0", "B1", "B2"):
        assert abs(row[f"dev_linear_{m}"]) < 0.05, (m, row[f"linear_{m}"], row[f"fmm_{m}"])


# ---- the summary's columns, limits before any run, errors that come back from a worker ------------

def _documented_summary_columns() -> set[str]:
    """The summary columns docs/data-products.md names in its Sweeps section, `a_B0..B2` expanded."""
    text = (REPO / "docs" / "data-products.md").read_text(encoding="utf-8")
    section = text[text.index("## Sweeps"):]
    section = section[:section.index("\n## ", 1)]
    names = set()
    for name in re.findall(r"`([a-z_]+B0)\.\.B2[` ]", section):
        names |= {name[:-2] + mode for mode in MODE_NAMES}
    return names


def test_the_summary_names_the_modes_as_the_docs_do():
    documented = _documented_summary_columns()
    mode_columns = {c for c in SUMMARY_UNITS if any(c.endswith(f"_{m}") for m in MODE_NAMES)}
    assert documented and documented == mode_columns, (documented ^ mode_columns)
    frame = summary_frame([{"run_id": "x", "p": 1.0, "status": "done"}], ["p"])
    assert documented <= set(frame.columns)


def test_result_rows_with_the_modes_in_lower_case_are_read_under_their_names():
    row = {"run_id": "x", "p": 1.0, "status": "done", "error": "",
           **{f"{kind}_{m.lower()}": 0.5 + i for i, m in enumerate(MODE_NAMES) for kind in ("fmm", "dev_linear")}}
    frame = summary_frame([row], ["p"])
    for i, m in enumerate(MODE_NAMES):
        assert frame.loc[0, f"fmm_{m}"] == frame.loc[0, f"dev_linear_{m}"] == 0.5 + i


def test_too_many_runs_are_refused_before_any_is_planned(tmp_path, monkeypatch):
    text = SMALL_SWEEP.replace('values = [0.5, 1.5, 1.7, 1.9, 2.1]', "range = {start = 1.5, stop = 2.1, num = 1000}")
    text = text.replace("values = [0.4, 0.6]", "range = {start = 0.3, stop = 0.9, num = 1000}")
    sweep = load_sweep(_write(tmp_path, text))
    assert run_count(sweep) == 1000 * 1000
    planned = []
    monkeypatch.setattr(sweep_module, "varied_config", lambda *a: planned.append(a))
    with pytest.raises(InputError, match=r"1000000 runs \(1000 x 1000\), beyond the limit of 10000.*max_runs"):
        plan_runs(sweep)
    assert planned == []
    raised = load_sweep(_write(tmp_path, text.replace('settle_s = 5.0', 'settle_s = 5.0\nmax_runs = 1000000')))
    assert raised.max_runs == 10**6 and run_count(raised) == 10**6  # the limit is the file's to raise


def test_a_sweep_beyond_the_limits_is_refused_unless_forced(tmp_path):
    """The linear stage at resolution 64 (a dense eigenproblem of 2 x 16 640 unknowns) is refused
    from the mesh size alone, and allowed with force; at resolution 4 it is within the limits."""
    sweep = load_sweep(_write(tmp_path, LINEAR_SWEEP.replace("resolution = 4", "resolution = 64"), "big.toml"))
    with pytest.raises(InputError, match="big.toml: .*no time stepping: needs about .* GiB of memory, beyond"):
        check_sweep(sweep)
    (big,) = check_sweep(sweep, force=True)
    (small,) = check_sweep(load_sweep(_write(tmp_path, LINEAR_SWEEP)))
    assert big.memory_bytes > MEMORY_LIMIT_BYTES > small.memory_bytes and big.particles > 100 * small.particles


class _Unpicklable(Exception):
    def __init__(self, message, callback):
        super().__init__(message)
        self.callback = callback  # a lambda: pickling the exception fails


@pytest.mark.parametrize("error", [MemoryError(), _Unpicklable("the kernel blew up", lambda: None),
                                   SystemExit(3)])
def test_an_error_that_escapes_a_run_comes_back_from_the_worker_as_a_plain_one(tmp_path, monkeypatch, error):
    (run,) = plan_runs(load_sweep(_write(tmp_path, LINEAR_SWEEP.replace("values = [1.4, 1.9, 2.4]",
                                                                        "values = [1.9]"))))

    def escapes(*args):
        raise error

    import tblib.pickling_support

    tblib.pickling_support.install()  # as on a dask worker: an exception pickles with its causes and context
    monkeypatch.setattr(sweep_module, "execute_run", escapes)
    with pytest.raises(TaskFailed) as info:
        run_in_worker(run, str(tmp_path / "out"))
    back = pickle.loads(pickle.dumps(info.value))
    assert str(back) == str(info.value) and run.run_id in str(back) and type(error).__name__ in str(back)
    assert info.value.__cause__ is None and info.value.__context__ is None
    if isinstance(error, MemoryError):
        assert "ran out of memory" in str(back)


def test_a_run_out_of_memory_is_recorded_as_failed_saying_so(tmp_path, monkeypatch):
    (run,) = plan_runs(load_sweep(_write(tmp_path, LINEAR_SWEEP.replace("values = [1.4, 1.9, 2.4]",
                                                                        "values = [1.9]"))))

    def no_memory(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(sweep_module.linear, "spinning_sail", no_memory)
    row = execute_run(run, tmp_path / "out")
    assert row["status"] == "failed" and row["error"].startswith("MemoryError: the run ran out of memory")
    assert read_results(tmp_path / "out")[run.run_id]["error"] == row["error"]


def test_a_run_that_raises_in_its_worker_is_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch):
    from dask.distributed import Client, LocalCluster

    runs = plan_runs(load_sweep(_write(tmp_path, LINEAR_SWEEP)))

    def escapes(run, out, force=False):
        if run.run_id == runs[0].run_id:
            raise _Unpicklable("the kernel blew up", lambda: None)
        return {"run_id": run.run_id, **run.params, "status": "done", "error": ""}

    monkeypatch.setattr(sweep_module, "execute_run", escapes)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        rows = run_pending(client, runs, tmp_path / "out", progress=False)
    by_id = {row["run_id"]: row for row in rows}
    assert len(by_id) == 3 and by_id[runs[0].run_id]["status"] == "failed"
    assert "_Unpicklable: the kernel blew up" in by_id[runs[0].run_id]["error"]
    assert read_results(tmp_path / "out")[runs[0].run_id]["status"] == "failed"
