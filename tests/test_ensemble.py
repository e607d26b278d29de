"""MPM ensembles of a campaign under hostile conditions: Ctrl-C, a kill part way, a rerun.

The campaign here is the smallest that has an ensemble: the IKAROS craft, a tone as its
surrogate telemetry, and an event whose MPM run has three members on a coarse mesh.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from spinsail.core.telemetry import make_metadata, write_telemetry
from spinsail.pipeline.campaign import ensemble
from spinsail.pipeline.orchestration.runner import stamp_path
from spinsail.pipeline.validation.validate import run_campaign
from spinsail.sim.mpm.stage import sidecar_paths

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "sim" / "configs" / "ikaros.toml"
SPINSAIL = Path(sys.executable).parent / "spinsail"

SCENARIOS = """
[scenario.tiny]
resolution = 4
split_quadrants = true
stiffness_scale = 0.01
tether_stiffness_scale = 0.01
damping_ratio = 0.02
duration_s = 40.0
sample_rate_hz = 1.0
deflection_rad = 0.01
transverse_rate_rad_s = 0.003
diagnostics_interval_s = 10.0
snapshot_interval_s = 20.0
"""

CAMPAIGN = f"""
[campaign]
name = "TINY"
craft = "{CONFIG}"
scenarios = "scenarios.toml"

[telemetry.run]
canonical = "telemetry.parquet"

[[event]]
name = "release"
kind = "other"
telemetry = "run"
time = 0.0
window_start_s = 100.0
window_duration_s = 1000.0
modal = false

[event.mpm]
scenario = "tiny"
window_start_s = 5.0
window_duration_s = 30.0
members = 3
perturbation_rate_rad_s = 3.0e-4
seed = 2

[preset.long]
description = "members long enough to be interrupted"
[preset.long.mpm]
overrides = {{ duration_s = 20000.0 }}
"""


def _write_telemetry(dest: Path) -> None:
    """Surrogate telemetry: the spin plus one transverse tone, long enough for event detection."""
    t = np.arange(1.0, 1601.0)
    frame = pd.DataFrame({"t": t, "wx": 0.003 * np.cos(2 * np.pi * 0.035 * t),
                          "wy": 0.003 * np.sin(2 * np.pi * 0.035 * t), "wz": np.full(t.size, 0.26)})
    write_telemetry(frame, make_metadata(frame, source="surrogate", spacecraft="IKAROS", epoch_utc=None,
                                         notes="SURROGATE: a test tone"), dest)


@pytest.fixture()
def campaign(tmp_path):
    """A campaign folder with surrogate telemetry and the tiny MPM scenario; the campaign file's path."""
    (tmp_path / "scenarios.toml").write_text(SCENARIOS, encoding="utf-8")
    _write_telemetry(tmp_path / "telemetry.parquet")
    path = tmp_path / "campaign.toml"
    path.write_text(CAMPAIGN, encoding="utf-8")
    return path


def _member_runs(out: Path) -> list[Path]:
    return [ensemble.member_path(out / "mpm" / "release.parquet", k) for k in range(3)]


def test_members_done_before_an_interrupt_are_kept_and_only_the_others_run(campaign, monkeypatch):
    out = campaign.parent / "out"
    real = ensemble.run_member

    def stopped_at_the_last(config, scenario, scenarios, plume, dest, **hooks):
        if dest.endswith("member02.parquet"):
            raise KeyboardInterrupt  # as Ctrl-C before the third member finished
        return real(config, scenario, scenarios, plume, dest, **hooks)

    monkeypatch.setattr(ensemble, "run_member", stopped_at_the_last)
    with pytest.raises(KeyboardInterrupt):
        run_campaign(campaign, out, workers=1)
    runs = _member_runs(out)
    assert all(stamp_path(run).is_file() for run in runs[:2]) and not stamp_path(runs[2]).exists()
    kept = [run.read_bytes() for run in runs[:2]]

    monkeypatch.setattr(ensemble, "run_member", real)
    again = run_campaign(campaign, out, workers=1)
    ran_mpm = [label for label in again.runner.ran if label.startswith("MPM run")]
    # member 2 and, queued after it, member 0 at the members' stiffness (the stiffness shift's reference)
    assert len(ran_mpm) == 2 and ran_mpm[0].endswith("member 2)") and "members' stiffness" in ran_mpm[1]
    assert [run.read_bytes() for run in runs[:2]] == kept
    assert runs[2].is_file() and stamp_path(runs[2]).is_file()

    # Up to date is the stamps' rule: a changed scenario file makes every member stale again.
    scenarios = campaign.parent / "scenarios.toml"
    scenarios.write_text(scenarios.read_text(encoding="utf-8") + "\n# edited\n", encoding="utf-8")
    edited = run_campaign(campaign, out, workers=1)
    assert len([label for label in edited.runner.ran if label.startswith("MPM run")]) == 4  # 3 members, 1 reference


def _sigint_default() -> None:
    # A job started in the background (or a test worker) may ignore SIGINT, and a child inherits
    # that: the CLI under test then gets SIGINT's default handling, as from a terminal.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.skipif(not hasattr(signal, "SIGINT") or os.name != "posix",
                    reason="needs POSIX signals to send Ctrl-C to a process group")
def test_ctrl_c_during_an_in_process_member_exits_130_with_one_line_and_no_traceback(campaign):
    out = campaign.parent / "out"
    cmd = [str(SPINSAIL), "validate", str(campaign), "--preset", "long", "--out", str(out), "--workers", "1",
           "--no-progress"]
    proc = subprocess.Popen(cmd, start_new_session=True, preexec_fn=_sigint_default, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stdout:  # the ensemble's batch line: the first member starts now
            if line.startswith("[") and "MPM run" in line and line.rstrip().endswith("..."):
                break
        else:
            pytest.fail(f"validate ended before its MPM runs: {proc.wait()}, {proc.stderr.read()}")
        time.sleep(3.0)  # inside the first member's run (its kernel, or numba compiling it)
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal sends Ctrl-C: to the whole process group
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "SystemError" not in stderr
    assert stderr.strip().splitlines() == ["spinsail: interrupted (Ctrl-C); nothing was written under a final name"]
    first = _member_runs(out)[0]
    assert not first.exists() and not stamp_path(first).exists()
    assert not sidecar_paths(first)["diag"].exists() and not sidecar_paths(first)["snapshots"].exists()


@pytest.mark.skipif(not hasattr(signal, "SIGINT") or os.name != "posix",
                    reason="needs POSIX signals to send Ctrl-C to a process group")
def test_ctrl_c_during_members_on_dask_workers_exits_130_with_one_line_and_no_traceback(campaign):
    out = campaign.parent / "out"
    cmd = [str(SPINSAIL), "validate", str(campaign), "--preset", "long", "--out", str(out), "--workers", "2",
           "--no-progress"]
    proc = subprocess.Popen(cmd, start_new_session=True, preexec_fn=_sigint_default, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stdout:
            if line.startswith("[") and "MPM run" in line and line.rstrip().endswith("..."):
                break
        else:
            pytest.fail(f"validate ended before its MPM runs: {proc.wait()}, {proc.stderr.read()}")
        # A Ctrl-C while the local cluster starts is not seen, so press it again, as a person would.
        end = time.monotonic() + 120
        while proc.poll() is None and time.monotonic() < end:
            os.killpg(proc.pid, signal.SIGINT)
            time.sleep(3.0)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines() == ["spinsail: interrupted (Ctrl-C); nothing was written under a final name"]
    assert not any(stamp_path(run).exists() or run.exists() for run in _member_runs(out))


def test_a_local_worker_logs_nothing_once_it_shuts_down_nor_a_heartbeat_failure_nor_a_failed_task():
    import logging
    from types import SimpleNamespace

    from distributed.core import Status

    from spinsail.pipeline.orchestration.cluster import HEARTBEAT_FAILURE, _WorkerQuiet

    def record(message: str) -> logging.LogRecord:
        return logging.LogRecord("distributed.worker", logging.ERROR, __file__, 1, message, None, None)

    worker = SimpleNamespace(status=Status.running)
    quiet = _WorkerQuiet(worker)
    assert quiet.filter(record("Starting worker"))  # what a running worker says still shows
    # a failed task comes back to the command, which reports it once: the worker does not print it first
    assert not quiet.filter(record("Compute Failed\nKey: x\nTraceback: ..."))
    assert not quiet.filter(record(f"{HEARTBEAT_FAILURE}."))
    for status in (Status.closing, Status.closing_gracefully, Status.closed):
        worker.status = status
        assert not quiet.filter(record("Connection to tcp://127.0.0.1:1 has been closed."))


def test_run_members_runs_every_member_through_the_stage_runner(tmp_path, monkeypatch):
    from spinsail.pipeline.campaign import ensemble, ensemble_runs
    from spinsail.pipeline.orchestration import runner
    from spinsail.sim.mpm.scenario import Scenario

    def stand_in(config, scenario, scenarios, plume, out, **_):
        for path in (Path(out), Path(out).with_suffix(".snapshots.npz"), Path(out).with_suffix(".diag.parquet")):
            path.write_text(scenario.name, encoding="utf-8")

    monkeypatch.setattr(ensemble, "run_member", stand_in)
    jobs = [("craft.toml", Scenario(f"s{k}"), "scenarios.toml", False, str(tmp_path / f"m{k}.parquet"))
            for k in range(3)]
    lines: list[str] = []
    rows = ensemble_runs.run_members(jobs, workers=1, report=lines.append)
    assert [row["out"] for row in rows] == [job[4] for job in jobs]
    assert all((tmp_path / f"m{k}.parquet").read_text() == f"s{k}" for k in range(3))
    assert any(line.startswith("[done 3/3] MPM member m2.parquet: done in") for line in lines), lines
    assert len(ensemble_runs.run_members(jobs, workers=1)) == 3  # forced: run again, as a benchmark wants
    assert not [m for m in runner.imported_modules("spinsail.pipeline.validation.steps.mpm")
                if m.startswith("spinsail.pipeline.orchestration.runner")]  # the runner's code is not the MPM's


def test_member0_at_the_real_stiffness_moves_the_ensemble_by_the_measured_shift():
    # Members at a reduced stiffness, member 0 at the real one: the spread is that of the runs at one
    # stiffness (the reference in member 0's place), the shift member 0 minus its reference, the mean
    # moved by it and sigma the spread and the shift in quadrature.
    import pandas as pd

    def peaks(f_b0: float, f_b1: float):
        return pd.DataFrame({"f_norm": [f_b0, f_b1], "amplitude": [1e-3, 5e-4]})

    modes = {"B0": 0.88, "B1": 1.50}
    members = [peaks(0.8830, 1.4930), peaks(0.8800, 1.5010), peaks(0.8804, 1.5000)]
    reference = (peaks(0.8802, 1.5020), 0.04)
    t = ensemble.ensemble_stats("e", members, [0.04] * 3, modes, 0.08, reference).set_index("mode")
    soft = {"B0": [0.8802, 0.8800, 0.8804], "B1": [1.5020, 1.5010, 1.5000]}
    for mode, nominal, ref in (("B0", 0.8830, 0.8802), ("B1", 1.4930, 1.5020)):
        spread = float(np.std(soft[mode], ddof=1))
        assert t.loc[mode, "f_norm_stiffness_shift"] == pytest.approx(nominal - ref)
        assert t.loc[mode, "f_norm_spread"] == pytest.approx(spread)
        assert t.loc[mode, "f_norm_mean"] == pytest.approx(np.mean(soft[mode]) + nominal - ref)
        assert t.loc[mode, "f_norm_std"] == pytest.approx(math.hypot(spread, nominal - ref))
        assert t.loc[mode, "f_norm_nominal"] == pytest.approx(nominal)
    # without a reference nothing moves: the spread of all members
    plain = ensemble.ensemble_stats("e", members, [0.04] * 3, modes, 0.08).set_index("mode")
    assert plain.loc["B0", "f_norm_stiffness_shift"] == 0.0
    assert plain.loc["B0", "f_norm_std"] == pytest.approx(float(np.std([0.8830, 0.8800, 0.8804], ddof=1)))


def test_member0_runs_at_the_real_stiffness_and_its_reference_at_the_members():
    from spinsail.sim.mpm.scenario import load_scenario

    base = load_scenario("deployment")  # 1 % of the membrane's and tethers' stiffness
    spec = ensemble.EnsembleSpec(members=3, rate_rad_s=1e-4, seed=1)
    m0, ref, m1 = (ensemble.member_scenario(base, spec, k) for k in (0, ensemble.REFERENCE, 1))
    assert (m0.stiffness_scale, m0.tether_stiffness_scale) == (1.0, 1.0)
    assert (ref.stiffness_scale, m1.stiffness_scale) == (base.stiffness_scale, base.stiffness_scale)
    assert ref.perturbation_seed < 0 and m1.perturbation_seed == 2
    assert ensemble.needs_reference(base, spec)
    assert not ensemble.needs_reference(base, replace(spec, real_stiffness=False))
