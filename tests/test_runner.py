"""The generic stage runner: code hashed from imports, stamps with product digests, the graph, dask.

The last test is a telemetry-only campaign of 20 events run on a two-worker LocalCluster:
the events' stages run side by side, and what they make is up to date for a run in this process.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from spinsail.core.errors import InputError
from spinsail.core.telemetry import make_metadata, write_telemetry
from spinsail.pipeline.orchestration import runner
from spinsail.pipeline.orchestration.runner import Runner, Stage, plan, why_stale
from spinsail.pipeline.validation.validate import run_campaign
from spinsail.sim import fmm
from spinsail.sim.config import load_config

KESTREL = Path(__file__).resolve().parent / "data" / "kestrel" / "kestrel.toml"


def upper_case(source: Path, dest: Path, suffix: str = "") -> None:
    """A stage function for the tests: ``dest`` is ``source`` in capitals."""
    dest.write_text(source.read_text(encoding="utf-8").upper() + suffix, encoding="utf-8")


def _stage(folder: Path, suffix: str = "", source: Path | None = None) -> Stage:
    source = source or folder / "in.txt"
    return Stage("upper", "upper in.txt", upper_case, {"source": source, "dest": folder / "out.txt", "suffix": suffix},
                 (source,), (folder / "out.txt",))


def test_code_is_every_spinsail_module_reached_through_imports_function_level_ones_included():
    reached = runner.imported_modules("spinsail.pipeline.campaign.ensemble")
    assert "spinsail.sim.mpm.stage" in reached  # imported inside run_member only
    assert {"spinsail", "spinsail.pipeline", "spinsail.pipeline.campaign", "spinsail.pipeline.compare.match",
            "spinsail.core.atomic"} <= set(reached)
    assert not any(name.split(".")[0] != "spinsail" for name in reached)  # numpy, pandas: not hashed
    assert "spinsail.pipeline.report.report" not in runner.imported_modules("spinsail.pipeline.validation.steps.mpm")
    assert "spinsail.pipeline.report.figures" not in runner.imported_modules(
        "spinsail.pipeline.validation.steps.peaks")


def test_the_code_hash_is_keyed_by_module_name_and_source_not_by_path():
    digests = runner.code_digests("spinsail.pipeline.validation.steps.peaks")
    for name, digest in digests.items():
        origin = Path(importlib.util.find_spec(name).origin)
        assert digest == hashlib.sha256(origin.read_bytes()).hexdigest()
    expected = hashlib.sha256(json.dumps(sorted(digests.items())).encode()).hexdigest()
    assert runner.code_hash("spinsail.pipeline.validation.steps.peaks") == expected


def test_a_stage_runs_when_missing_damaged_or_changed_and_not_otherwise(tmp_path):
    (tmp_path / "in.txt").write_text("sail", encoding="utf-8")
    stage = _stage(tmp_path)
    assert why_stale(stage).startswith("missing: ")
    lines: list[str] = []
    r = Runner(report=lines.append)
    r.run([stage], workers=1)
    assert r.ran == ["upper in.txt"] and (tmp_path / "out.txt").read_text() == "SAIL"
    stamp = json.loads(stage.stamp.read_text(encoding="utf-8"))
    assert stamp["products"] == [["out.txt", 4, hashlib.sha256(b"SAIL").hexdigest()]]
    assert "test_runner" in stamp["code"]  # the function's own module
    assert why_stale(stage) is None

    (tmp_path / "out.txt").write_text("SAI")  # damaged after it was stamped
    assert why_stale(stage).startswith("damaged: ")
    Runner().run([stage], workers=1)
    assert why_stale(stage) is None
    assert why_stale(_stage(tmp_path, suffix="!")) == "parameters changed: suffix"
    (tmp_path / "in.txt").write_text("spin", encoding="utf-8")
    assert why_stale(stage) == "input changed: in.txt"
    assert why_stale(stage, force=True) == "forced (--force)"
    (tmp_path / "in.txt").unlink()
    with pytest.raises(InputError, match="in.txt: input of the upper stage is missing"):
        why_stale(stage)


def test_the_graph_comes_from_inputs_and_outputs(tmp_path):
    (tmp_path / "in.txt").write_text("sail", encoding="utf-8")
    first = _stage(tmp_path)
    second = Stage("upper", "upper out.txt", upper_case, {"source": tmp_path / "out.txt", "dest": tmp_path / "o2.txt"},
                   (tmp_path / "out.txt",), (tmp_path / "o2.txt",))
    assert runner.dependencies([first, second]) == [set(), {0}]
    decisions = plan([first, second])
    assert [d.reason.split(":")[0] for d in decisions] == ["missing", "missing"]
    Runner().run([first, second], workers=1)
    assert [d.reason for d in plan([first, second])] == [None, None]
    (tmp_path / "in.txt").write_text("spin", encoding="utf-8")
    assert [d.reason for d in plan([first, second])] == ["input changed: in.txt", f"input made again: {tmp_path / 'out.txt'}"]
    with pytest.raises(RuntimeError, match="declared before"):
        runner.dependencies([second, first])
    with pytest.raises(RuntimeError, match="written by both"):
        runner.producers([first, first])


# ---- 20 events on a LocalCluster ------------------------------------------------------------------

SPIN_HZ = 0.08
N_EVENTS = 20


def _telemetry_only_campaign(folder: Path, n_events: int) -> Path:
    """A campaign of the KESTREL craft with ``n_events`` events in one canonical telemetry file."""
    folder.mkdir(parents=True)
    shutil.copy(KESTREL, folder / "kestrel.toml")
    modes = fmm.mode_dict(fmm.craft_modes(load_config(KESTREL)), "kestrel")
    t = np.arange(0.0, 500.0 * n_events + 2500.0)
    wx = sum(a * np.cos(2 * np.pi * modes[m] * SPIN_HZ * t) for m, a in (("B0", 0.003), ("B1", 0.001), ("B2", 0.0008)))
    wy = sum(a * np.sin(2 * np.pi * modes[m] * SPIN_HZ * t) for m, a in (("B0", 0.003), ("B1", 0.001), ("B2", 0.0008)))
    frame = pd.DataFrame({"t": t, "wx": wx, "wy": wy, "wz": np.full(t.size, 2 * np.pi * SPIN_HZ)})
    write_telemetry(frame, make_metadata(frame, source="surrogate", spacecraft="KESTREL", epoch_utc=None,
                                         notes="SURROGATE: three tones"), folder / "telemetry.parquet")
    text = ('[campaign]\nname = "MANY"\ncraft = "kestrel.toml"\n\n[telemetry.tones]\ncanonical = "telemetry.parquet"\n')
    for k in range(n_events):
        text += (f'\n[[event]]\nname = "event{k:02d}"\nkind = "other"\ntelemetry = "tones"\ntime = {500.0 * k}\n'
                 "window_start_s = 0.0\nwindow_duration_s = 2000.0\nmodal = false\n")
    (folder / "campaign.toml").write_text(text, encoding="utf-8")
    return folder / "campaign.toml"


def test_twenty_events_run_side_by_side_on_dask_and_are_then_up_to_date(tmp_path):
    campaign = _telemetry_only_campaign(tmp_path / "many", N_EVENTS)
    out = tmp_path / "many" / "out"
    result = run_campaign(campaign, out, workers=2)
    assert len(result.runner.ran) == len(result.runner.records) == 6 * N_EVENTS + 3  # + detect, diagram, report
    assert result.runner.ran[:2] == ["events detect tones", "window event00"]  # in plan order, whatever finished first
    for k in range(N_EVENTS):
        verdict = pd.read_csv(out / "tables" / f"verdict_event{k:02d}.csv", comment="#")
        assert (verdict["fmm_verdict"] == "consistent").all()
    assert run_campaign(campaign, out, workers=1).runner.ran == []

    # the first event alone, run in this process, gives the same tables
    one = _telemetry_only_campaign(tmp_path / "one", 1)
    run_campaign(one, tmp_path / "one" / "out", workers=1)
    for name in ("tables/event00.csv", "tables/verdict_event00.csv"):
        assert (tmp_path / "one" / "out" / name).read_bytes() == (out / name).read_bytes()


def test_a_change_to_the_source_of_a_stage_module_reruns_the_stage(tmp_path, monkeypatch):
    module = tmp_path / "stage_module_probe.py"
    module.write_text("def make(dest):\n    dest.write_text('made')\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    probe = importlib.import_module("stage_module_probe")
    stage = Stage("probe", "probe", probe.make, {"dest": tmp_path / "made.txt"}, (), (tmp_path / "made.txt",))
    Runner().run([stage], workers=1)
    assert why_stale(stage) is None
    module.write_text("def make(dest):\n    dest.write_text('made')  # edited\n", encoding="utf-8")
    runner.module_digest.cache_clear()  # a new process reads the sources afresh
    assert why_stale(stage) == "code changed: stage_module_probe"


def test_an_existing_scheduler_runs_the_stages(tmp_path):
    from dask.distributed import LocalCluster

    campaign = _telemetry_only_campaign(tmp_path / "one", 2)
    out = tmp_path / "one" / "out"
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0") as cluster:
        result = run_campaign(campaign, out, scheduler=cluster.scheduler_address)
    assert len(result.runner.ran) == len(result.runner.records) == 6 * 2 + 3
    assert run_campaign(campaign, out, workers=1).runner.ran == []


# ---- answers first, and progress from the heavy stages ---------------------------------------------

def log_and_write(log: Path, name: str, dest: Path, total_s: float = 0.0) -> None:
    """A stage function for the tests: notes its start and end in ``log``; with ``total_s``, reports a
    simulated time of 0 .. total_s as an MPM member does."""
    from spinsail.pipeline.orchestration import reporting

    with log.open("a", encoding="utf-8") as f:
        f.write(f"start {name}\n")
    if total_s:
        on_sample = reporting.sample_reporter(total_s)
        for t in range(1, int(total_s) + 1):
            on_sample(float(t))
    dest.write_text(name, encoding="utf-8")
    with log.open("a", encoding="utf-8") as f:
        f.write(f"end {name}\n")


def _answers_first_stages(folder: Path) -> list[Stage]:
    """telemetry -> peaks -> (first table | heavy member -> table) -> report, declared member first."""
    log = folder / "log.txt"

    def stage(name, inputs=(), output=None, **flags):
        dest = folder / (output or f"{name}.txt")
        return Stage(name.split()[0], name, log_and_write, {"log": log, "name": name, "dest": dest,
                                                            "total_s": 10.0 if flags.get("heavy") else 0.0},
                     tuple(folder / i for i in inputs), (dest,), **flags)

    return [stage("member", heavy=True, output="member.txt"),
            stage("peaks"),
            stage("table first", ["peaks.txt"], "table.txt", provisional=True),
            stage("table", ["peaks.txt", "member.txt"], "table.txt"),
            stage("report", ["table.txt"])]


def test_the_cheap_stages_and_a_first_answer_come_before_a_heavy_stage_and_its_readers_after(tmp_path,
                                                                                               monkeypatch):
    from spinsail.pipeline.orchestration import reporting

    monkeypatch.setattr(reporting, "SEND_PERIOD_S", 0.0)  # every sample reported: the lines do not depend on speed
    stages = _answers_first_stages(tmp_path)
    lines: list[str] = []
    Runner(report=lines.append).run(stages, workers=1)
    log = (tmp_path / "log.txt").read_text(encoding="utf-8").splitlines()
    # the member is declared first, but waits until the stages that do not need it are done
    assert log.index("end peaks") < log.index("end table first") < log.index("start member")
    assert log.index("end member") < log.index("start table") < log.index("start report")
    assert (tmp_path / "table.txt").read_text() == "table"  # the final table over the first one
    assert why_stale(stages[3]) is None  # the stamp is the final table's (a first answer stamps nothing)
    # a [k/N] counter of started and of finished stages, and the member's progress with percent and ETA
    assert "[started 1/5] peaks ..." in lines and any(line.startswith("[done 5/5] report: done in") for line in lines)
    progress = [line for line in lines if line.startswith("    member: ")]
    assert progress[0].startswith("    member: 10 % (1 of 10 s simulated), ETA ") and "100 %" in progress[-1]
    again: list[str] = []
    r = Runner(report=again.append)
    r.run(_answers_first_stages(tmp_path), workers=1)
    assert r.ran == [] and "[done 3/5] table first: not needed (nothing it would wait for runs)" in again


def test_a_first_answer_runs_only_when_a_heavy_stage_it_would_wait_for_runs(tmp_path):
    stages = _answers_first_stages(tmp_path)
    decisions = plan(stages)
    assert decisions[2].reason == "a first answer while 1 heavy stage(s) run"
    order, held, front = runner.schedule(stages, decisions)
    assert held == {0} and front == {1, 2} and order[:2] == [1, 2]
    Runner().run(stages, workers=1)
    (tmp_path / "peaks.txt").write_text("changed", encoding="utf-8")  # the member is up to date: no first answer
    assert [d.reason is not None for d in plan(stages)] == [False, True, False, True, True]


def test_a_stamp_holds_every_argument_and_refuses_what_it_cannot_record(tmp_path):
    (tmp_path / "in.txt").write_text("sail", encoding="utf-8")
    assert runner.call_record({"b": [1.5, tmp_path / "in.txt"], "a": {"nan": float("nan")}}) == {
        "a": {"nan": "nan"}, "b": [1.5, "in.txt"]}  # a path by its name: the folder may move
    with pytest.raises(TypeError, match=r"arguments\.source: a object is not a value a stamp can record"):
        runner.call_record({"source": object()})
    assert runner.changed_keys({"event": {"t_s": 1.0, "axis": "wx"}}, {"event": {"t_s": 2.0, "axis": "wx"}}) == [
        "event.t_s"]


def test_a_heavy_stage_on_a_dask_worker_reports_its_progress_to_the_driver(tmp_path, monkeypatch):
    from dask.distributed import LocalCluster

    from spinsail.pipeline.orchestration import reporting

    monkeypatch.setattr(reporting, "SEND_PERIOD_S", 0.0)
    lines: list[str] = []
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0") as cluster:
        Runner(report=lines.append).run(_answers_first_stages(tmp_path), scheduler=cluster.scheduler_address)
    log = (tmp_path / "log.txt").read_text(encoding="utf-8").splitlines()
    assert log.index("end table first") < log.index("start member") < log.index("end member") < log.index("start table")
    assert any(line.startswith("    member: ") and "s simulated), ETA " in line for line in lines), lines


def test_a_run_reads_the_campaign_once_and_builds_its_graph_once(tmp_path, monkeypatch):
    from spinsail.core import tomlfile
    from spinsail.pipeline.validation import validate

    campaign = _telemetry_only_campaign(tmp_path / "one", 2)
    calls = {"read": 0, "graph": 0}
    read, build = tomlfile.read_toml, validate.campaign_stages

    def counting_read(path, kind):
        calls["read"] += kind == "campaign"
        return read(path, kind)

    def counting_build(*args, **kwargs):
        calls["graph"] += 1
        return build(*args, **kwargs)

    monkeypatch.setattr("spinsail.pipeline.campaign.campaign.read_toml", counting_read)
    monkeypatch.setattr(validate, "campaign_stages", counting_build)
    run_campaign(campaign, tmp_path / "one" / "out", workers=1)
    assert calls == {"read": 1, "graph": 1}


def test_the_display_shows_percent_and_eta_and_ignores_reports_after_a_stage_is_done():
    from spinsail.pipeline.orchestration.progress import Display, eta_text

    lines: list[str] = []
    display = Display(lines.append)
    for t in (0.0, 5.0, 50.0):
        display.receive({"label": "member", "t_s": t, "total_s": 100.0})
    assert len(lines) == 1 and lines[0].startswith("    member: 50 % (50 of 100 s simulated), ETA ")
    display.finished("member")
    display.receive({"label": "member", "t_s": 100.0, "total_s": 100.0})  # late, from the worker
    assert len(lines) == 1
    assert [eta_text(s) for s in (45.0, 200.0, 3720.0, float("inf"))] == ["45 s", "3 min 20 s", "1 h 02 min", "?"]


class _Unpicklable(Exception):
    def __init__(self, message, callback):
        super().__init__(message)
        self.callback = callback  # a lambda: pickling the exception fails


def _raises(error):
    raise error


@pytest.mark.parametrize("error, sent", [(MemoryError(), "TaskFailed"),
                                         (_Unpicklable("blew up", lambda: 0), "TaskFailed"),
                                         (InputError("x.toml: bad key"), "InputError")])
def test_a_stage_error_a_worker_could_not_send_back_comes_back_in_words(error, sent):
    """A MemoryError or an exception that does not pickle would never reach the driver from a dask
    worker (which would wait for it); the stage raises its type and message instead. An error that
    pickles, such as bad input, stays as it is (its exit code depends on it)."""
    import pickle

    import tblib.pickling_support

    tblib.pickling_support.install()  # as on a dask worker: an exception pickles with its causes and context
    with pytest.raises(Exception) as info:
        runner.call_stage(_raises, {"error": error}, label="mpm member 3")
    assert type(info.value).__name__ == sent
    back = pickle.loads(pickle.dumps(info.value))
    assert str(back) == str(info.value) and str(error) in str(back)
    if sent == "TaskFailed":
        assert str(back).startswith(f"mpm member 3: {type(error).__name__}: ") and info.value.__context__ is None
