"""Modes tracked through a whole record: a programmed change is found where, in the direction and by
how much it was programmed; a record without a change gives none; a line that is not there stays
missing; flagged windows stay out of the tracks; the command's products and --json."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import spinsail
from spinsail.core import products
from spinsail.core.errors import InputError
from spinsail.core.schemas import CHANGE_COLUMNS, TRACK_COLUMNS
from spinsail.core.telemetry import make_metadata, read_telemetry, write_telemetry_chunks
from spinsail.pipeline.cli import main
from spinsail.pipeline.compare import track as tracking
from spinsail.sim import surrogate

DAY = surrogate.DAY_S
STEP_T_S = 1.5 * DAY
STEP_F_REL = 0.01  # B1 up by 1 %
PULSE_T_S = 0.6 * DAY
GAP = (2.2 * DAY, 2.2 * DAY + 600.0)
JSON_KEYS = {"mode", "kind", "time_s", "before_f_norm", "before_f_norm_unc", "after_f_norm", "after_f_norm_unc"}


def _record(path, **spec):
    return surrogate.write_long_record(path, surrogate.LongRecordSpec(**spec))


@pytest.fixture(scope="module")
def stepped(tmp_path_factory):
    """Three days with B1 stepped up 1 % at day 1.5, a thruster pulse train and a 10-minute gap, tracked by the CLI."""
    d = tmp_path_factory.mktemp("track")
    spin = surrogate.LongRecordSpec().spin_hz
    tel = _record(d / "stepped.parquet", duration_s=3 * DAY,
                  changes=(surrogate.ModeChange("B1", STEP_T_S, "step", f_rel=STEP_F_REL),),
                  pulses_t_s=tuple(PULSE_T_S + k / spin for k in range(6)), gaps=(GAP,))
    out = d / "out"
    result = CliRunner().invoke(main, ["track", str(tel), "--out-dir", str(out), "--json"])
    assert result.exit_code == 0, result.output
    tracks, meta = tracking.read_tracks(out / "stepped.tracks.parquet")
    changes = pd.read_csv(out / "stepped.changes.csv", comment="#")
    return {"tel": tel, "out": out, "json": json.loads(result.output), "tracks": tracks, "meta": meta,
            "changes": changes}


def test_a_one_percent_step_in_b1_is_found_within_two_hops_with_its_sign_and_size(stepped):
    b1 = [c for c in stepped["json"] if c["mode"] == "B1"]
    assert len(b1) == 1
    change = b1[0]
    assert change["kind"] == "step"
    assert abs(change["time_s"] - STEP_T_S) <= 2 * stepped["meta"]["hop_s"]
    programmed = STEP_F_REL * change["before_f_norm"]
    size = change["after_f_norm"] - change["before_f_norm"]
    assert size > 0
    assert abs(size - programmed) <= math.hypot(change["before_f_norm_unc"], change["after_f_norm_unc"])


def test_the_modes_that_did_not_change_give_no_change_point(stepped):
    assert [c["mode"] for c in stepped["json"]] == ["B1"]


def test_the_json_is_a_list_of_change_points_with_their_sigmas(stepped):
    assert isinstance(stepped["json"], list)
    for change in stepped["json"]:
        assert JSON_KEYS <= set(change)
        assert all(isinstance(change[k], float) for k in JSON_KEYS - {"mode", "kind"})
        assert change["before_f_norm_unc"] > 0 and change["after_f_norm_unc"] > 0


def test_the_change_table_and_the_json_hold_the_same_change_points(stepped):
    table = stepped["changes"]
    assert list(table.columns) == list(CHANGE_COLUMNS)
    assert table["mode"].tolist() == [c["mode"] for c in stepped["json"]]
    assert np.allclose(table["time_s"], [c["time_s"] for c in stepped["json"]])


def test_windows_with_a_thruster_pulse_or_a_gap_are_flagged_and_kept_out_of_the_tracks(stepped):
    tracks = stepped["tracks"]
    end = tracks["start_s"] + tracks["duration_s"]
    pulse = (tracks["start_s"] <= PULSE_T_S) & (end > PULSE_T_S)
    gap = (tracks["start_s"] < GAP[1]) & (end > GAP[0])
    assert pulse.any() and gap.any()
    assert tracks.loc[pulse, "flags"].str.contains("thruster").all()
    assert tracks.loc[gap, "flags"].str.contains("gap").all()
    assert tracks.loc[pulse | gap, "f_norm"].isna().all()
    tracked = tracks[tracks["flags"] == ""]
    assert not (pulse | gap)[tracked.index].any()
    assert stepped["meta"]["n_flagged"]["thruster"] == int(pulse.sum() / 3)


def test_the_tracks_parquet_carries_its_units(stepped):
    units = products.column_units(stepped["out"] / "stepped.tracks.parquet")
    assert units == {name: unit for name, (_t, unit) in TRACK_COLUMNS.items()}
    assert stepped["meta"]["product"] == "tracks" and stepped["meta"]["source"] == "surrogate"


def test_a_tracks_file_without_a_column_is_refused_naming_it(stepped, tmp_path):
    import pyarrow.parquet as pq

    old = tmp_path / "old.tracks.parquet"
    table = pq.read_table(stepped["out"] / "stepped.tracks.parquet")
    pq.write_table(table.drop_columns(["damping_span", "damping_span_unc"]), old)
    with pytest.raises(InputError, match=r"without the column\(s\) damping_span, damping_span_unc .* again"):
        tracking.read_tracks(old)


def test_the_figure_is_written(stepped):
    assert (stepped["out"] / "stepped.tracks.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def steady(tmp_path_factory):
    """Five days without a change, tracked."""
    return spinsail.track(_record(tmp_path_factory.mktemp("steady") / "steady.parquet", duration_s=5 * DAY))


def test_a_record_without_a_change_gives_no_change_point(steady):
    assert steady.metadata["n_windows"] > 5 * DAY / steady.metadata["hop_s"] - 3
    assert len(steady.changes) == 0
    assert (steady.to_frame()["flags"] == "").mean() > 0.99


def test_the_span_damping_finds_the_programmed_damping_within_its_sigma(steady):
    """The mean correlation of a span of 64 windows holds many decay times: its damping lies within 3 sigma
    of the programmed one in every span, and the spans' median within a quarter of it."""
    frame = steady.to_frame()
    for m in surrogate.LongRecordSpec().modes:
        spans = frame[(frame["mode"] == m.label) & np.isfinite(frame["damping_span"])].drop_duplicates("damping_span")
        assert len(spans) >= 3
        assert (np.abs(spans["damping_span"] - m.zeta) <= 3 * spans["damping_span_unc"]).all()
        assert abs(spans["damping_span"].median() / m.zeta - 1) < 0.25
        window_sigma = frame.loc[(frame["mode"] == m.label) & np.isfinite(frame["damping"]), "damping_unc"].median()
        assert spans["damping_span_unc"].median() < window_sigma / 3


def test_a_line_that_is_not_there_stays_missing_and_takes_no_neighbour(tmp_path):
    modes = tuple(m for m in surrogate.LongRecordSpec().modes if m.label != "B1")
    tel = _record(tmp_path / "no_b1.parquet", duration_s=1.5 * DAY, modes=modes)
    frame = spinsail.track(tel).to_frame()
    b1 = frame[frame["mode"] == "B1"]
    assert (b1["flags"] == "missing").all() and b1["f_norm"].isna().all()
    for m in modes:
        mine = frame[(frame["mode"] == m.label) & (frame["flags"] == "")]
        assert len(mine) > 0.9 * len(b1)
        assert np.allclose(mine["f_norm"], m.f_hz / surrogate.LongRecordSpec().spin_hz, rtol=0.02)


def test_the_record_converts_to_xarray_and_plots(tmp_path):
    tel = _record(tmp_path / "short.parquet", duration_s=0.5 * DAY)
    result = spinsail.track(tel)
    ds = result.to_xarray()
    assert dict(ds.sizes) == {"t_s": result.metadata["n_windows"], "mode": 3}
    assert ds["f_norm"].attrs["units"] == "1" and ds["amplitude"].attrs["units"] == "rad/s"
    ax = result.plot()
    assert ax.get_ylabel() == "f / f_spin [1]"


def test_detect_changes_counts_only_runs_beyond_k_sigma():
    """A level shift of 10 sigma is one change; the same record with no shift none (synthetic tracks)."""
    rng = np.random.default_rng(5)
    n = 120
    x = 1.5 + 0.002 * rng.standard_normal(n)
    shifted = x + np.where(np.arange(n) >= 60, 0.02, 0.0)
    for values, expected in ((x, 0), (shifted, 1)):
        tracks = pd.DataFrame({"window": np.arange(n), "t_s": 100.0 * np.arange(n) + 50.0,
                               "start_s": 100.0 * np.arange(n), "duration_s": 100.0, "mode": "B1",
                               "f_norm": values, "f_unc": 1e-4, "flags": ""})
        found = tracking.detect_changes(tracks)
        assert len(found) == expected
        if expected:
            assert found["window"].iloc[0] in (59, 60, 61)


def _synthetic_tracks(values, hop_s=100.0, window_s=200.0):
    n = len(values)
    return pd.DataFrame({"window": np.arange(n), "t_s": hop_s * np.arange(n) + 0.5 * window_s,
                         "start_s": hop_s * np.arange(n), "duration_s": window_s, "mode": "B1",
                         "f_norm": values, "f_unc": 1e-4, "flags": ""})


def test_a_step_after_a_slow_drift_is_found_against_the_windows_just_before_it():
    """The track wanders away from its first reference, then steps back by 10 sigma: one drift, one step."""
    rng = np.random.default_rng(11)
    n = 400
    level = 1.5 - np.minimum(np.arange(n), 250) * 0.015 / 250 + np.where(np.arange(n) >= 300, 0.02, 0.0)
    found = tracking.detect_changes(_synthetic_tracks(level + 0.002 * rng.standard_normal(n)), overlap_factor=2.0)
    steps = found[found["kind"] == "step"]
    assert len(steps) == 1 and steps["window"].iloc[0] in (299, 300, 301)
    assert steps["size_f_norm"].iloc[0] == pytest.approx(0.02, abs=3 * steps["size_f_norm_unc"].iloc[0])
    drifts = found[found["kind"] == "drift"]
    assert len(drifts) >= 1 and (drifts["size_f_norm"] < 0).all() and (drifts["window"] < 300).all()


def test_a_slow_drift_is_reported_as_a_drift_and_a_steady_track_gives_nothing():
    rng = np.random.default_rng(12)
    n = 600
    noise = 0.002 * rng.standard_normal(n)
    assert tracking.detect_changes(_synthetic_tracks(1.5 + noise), overlap_factor=2.0).empty
    ramp = 1.5 + 0.03 * np.arange(n) / n  # 15 sigma of one window over the record, 0.025 sigma a window
    found = tracking.detect_changes(_synthetic_tracks(ramp + noise), overlap_factor=2.0)
    assert len(found) >= 1 and set(found["kind"]) == {"drift"} and (found["size_f_norm"] > 0).all()


def test_a_step_change_keeps_the_whirl_continuous():
    spec = surrogate.DEPLOYMENT
    changed = surrogate.EventSpec(**{**spec.__dict__, "changes": (surrogate.ModeChange("B1", 9000.0, f_rel=0.01),)})
    t = np.arange(8990.0, 9010.0, 0.01)
    wx, wy = surrogate.transverse_rates_deg_s(t, changed)
    z = wx + 1j * wy
    assert np.max(np.abs(np.diff(z))) < 2 * np.median(np.abs(np.diff(z)))
    f, zeta = surrogate.mode_history(spec.modes[1], changed.changes, np.array([8999.0, 9001.0]))
    assert f[1] / f[0] == pytest.approx(1.0 + 0.01) and zeta[0] == zeta[1]


def test_a_drift_ramps_the_frequency_over_its_span():
    mode = surrogate.DEPLOYMENT.modes[0]
    drift = (surrogate.ModeChange("B0", 100.0, "drift", f_rel=-0.02, zeta_rel=0.5, duration_s=200.0),)
    f, zeta = surrogate.mode_history(mode, drift, np.array([0.0, 200.0, 300.0, 900.0]))
    assert f.tolist() == pytest.approx([mode.f_hz, 0.99 * mode.f_hz, 0.98 * mode.f_hz, 0.98 * mode.f_hz])
    assert zeta[-1] == pytest.approx(1.5 * mode.zeta)


def test_the_long_record_is_written_a_row_group_a_day_and_reads_back(tmp_path):
    import pyarrow.parquet as pq

    spec = surrogate.LongRecordSpec(duration_s=2.5 * DAY, gaps=((DAY - 100.0, DAY + 50.0),))
    path = surrogate.write_long_record(tmp_path / "r.parquet", spec)
    assert pq.ParquetFile(path).metadata.num_row_groups == 3
    frame, meta = read_telemetry(path)
    assert len(frame) == 2.5 * DAY - 150 and meta["gaps"] == [[DAY - 101.0, DAY + 50.0]]


def test_chunks_that_disagree_with_the_metadata_write_nothing(tmp_path):
    chunk = pd.DataFrame({"t": np.arange(10.0), "wx": 0.0, "wy": 0.0, "wz": 0.26})
    meta = make_metadata(chunk, source="surrogate", spacecraft="demo", epoch_utc=None)
    path = tmp_path / "x.parquet"
    with pytest.raises(InputError, match="rows_kept"):
        write_telemetry_chunks([chunk, chunk.assign(t=chunk["t"] + 10.0)], meta, path)
    with pytest.raises(InputError, match="not after"):
        write_telemetry_chunks([chunk, chunk], {**meta, "rows_kept": 20, "rows_read": 20}, path)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, words", [
    (["track", "{missing}"], "missing.parquet"),
    (["track", "{tel}", "--window-s", "10"], "at least 64 samples"),
    (["track", "{tel}", "--window-s", "1e9"], "shorter than one window"),
    (["track", "{tel}", "--hop-s", "0.01"], "--hop-s"),
    (["track", "{tel}", "--workers", "1", "--scheduler", "tcp://localhost:1"], "not both"),
    (["track", "{tel}", "--damping-windows", "5000"], "damping_windows = 5000"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, words):
    tel = _record(tmp_path / "tiny.parquet", duration_s=8000.0)
    full = [a.format(tel=tel, missing=tmp_path / "missing.parquet") for a in args] + ["--out-dir", str(tmp_path / "o")]
    result = CliRunner().invoke(main, full)
    assert result.exit_code == 2, result.output
    assert words in result.output and len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists() or list((tmp_path / "o").iterdir()) == []


# ---- the campaign's [track] and the report's part ------------------------------------------------



def _ikaros_copy(tmp_path, old, new):
    import shutil
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    folder = tmp_path / "data" / "ikaros"  # the campaign names its craft and scenarios by ../../sim/configs
    shutil.copytree(root / "data" / "ikaros", folder)
    shutil.copytree(root / "sim" / "configs", tmp_path / "sim" / "configs")
    text = (folder / "campaign.toml").read_text(encoding="utf-8")
    assert old in text
    (folder / "campaign.toml").write_text(text.replace(old, new, 1), encoding="utf-8")
    return folder / "campaign.toml"


def test_the_bundled_campaign_tracks_both_surrogate_records(tmp_path):
    from pathlib import Path

    from spinsail.pipeline.campaign import catalog
    from spinsail.pipeline.validation import validate

    c = spinsail.load_campaign(Path(__file__).resolve().parents[1] / "data" / "ikaros" / "campaign.toml", preset="ci")
    assert c.track.telemetry == ("surrogate_deployment", "surrogate_reorientation") == tuple(c.telemetry)
    stages = [s for s in validate.campaign_stages(c, tmp_path, {}).stages if s.kind == "track"]
    assert [s.outputs for s in stages] == [catalog.track_paths(tmp_path, n) for n in c.track.telemetry]
    report = [s for s in validate.campaign_stages(c, tmp_path, {}).stages if s.kind == "report"][-1]
    assert {p for s in stages for p in s.outputs[1:]} <= set(report.inputs)


@pytest.mark.parametrize("old, new, words", [
    ('telemetry = ["surrogate_deployment", "surrogate_reorientation"]', 'telemetry = ["surrogate_deploy"]',
     r"track\.telemetry: 'surrogate_deploy' is not a \[telemetry.NAME\]"),
    ('telemetry = ["surrogate_deployment", "surrogate_reorientation"]', 'telemetry = "surrogate_deployment"',
     r"track\.telemetry: give a list"),
    ('telemetry = ["surrogate_deployment", "surrogate_reorientation"]',
     'telemetry = ["surrogate_deployment"]\nk_sigma = -1', r"track\.k_sigma: must be > 0"),
    ('telemetry = ["surrogate_deployment", "surrogate_reorientation"]',
     'telemetry = ["surrogate_deployment"]\nwindow = 10', r"track\.window: unknown key; did you mean 'window_s'"),
    ('telemetry = ["surrogate_deployment", "surrogate_reorientation"]',
     'telemetry = ["surrogate_deployment"]\ndamping_windows = 0', r"track\.damping_windows"),
])
def test_a_bad_track_section_is_refused_naming_its_key(tmp_path, old, new, words):
    import re

    with pytest.raises(InputError) as caught:
        spinsail.load_campaign(_ikaros_copy(tmp_path, old, new))
    assert re.search(words, str(caught.value)), str(caught.value)


def test_the_report_part_shows_each_figure_and_change_table(stepped, tmp_path):
    from spinsail.pipeline.report.report import Figure, Table, render, tracks_part

    empty = tmp_path / "none.changes.csv"
    empty.write_text(",".join(CHANGE_COLUMNS) + "\n", encoding="utf-8")
    png = stepped["out"] / "stepped.tracks.png"
    parquet = stepped["out"] / "stepped.tracks.parquet"
    part = tracks_part([("stepped", parquet, stepped["out"] / "stepped.changes.csv", png),
                        ("steady", parquet, empty, png)])
    kinds = [type(s) for s in part.sections]
    assert kinds == [Figure, Table, Table] * 2
    summary = part.sections[1].frame
    assert summary["Mode"].tolist() == ["B0", "B1", "B2"] and (summary["Spans"].astype(int) >= 1).all()
    assert part.sections[2].frame["Mode"].tolist() == ["B1"] and part.sections[5].frame.empty
    assert "Mode tracks" in render("t", "b", [part])


def test_each_batch_reads_only_its_own_span_of_the_file(tmp_path, monkeypatch):
    """Memory is bounded by a batch of windows, not by the record: no read holds more than its span's rows."""
    tel = _record(tmp_path / "r.parquet", duration_s=DAY)
    reads = []
    real = tracking.read_telemetry_span

    def counting(path, start_s, end_s, *, meta=None):
        frame = real(path, start_s, end_s, meta=meta)
        reads.append((len(frame), end_s - start_s))
        return frame

    monkeypatch.setattr(tracking, "read_telemetry_span", counting)
    result = tracking.track(tel, damping_windows=4)
    span = 3 * result.metadata["hop_s"] + result.metadata["window_s"]  # 4 windows a hop apart
    assert len(reads) >= math.ceil(result.metadata["n_windows"] / 4)
    assert all(length <= span for _, length in reads)
    assert max(n for n, _ in reads) <= span < DAY / 2


def test_windows_spread_on_dask_give_the_same_tracks_as_in_one_process(tmp_path):
    tel = _record(tmp_path / "r.parquet", duration_s=0.5 * DAY)
    here = spinsail.track(tel).to_frame()
    spread = spinsail.track(tel, workers=1).to_frame()
    pd.testing.assert_frame_equal(here, spread)
