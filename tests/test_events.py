"""Events: detection from telemetry alone finds the surrogate's deployment and reorientation,
and the catalogue format is checked."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from spinsail.core.errors import InputError
from spinsail.core.telemetry import make_metadata, read_telemetry, write_telemetry
from spinsail.pipeline.analysis.events import _uniform, detect_events, parse_catalogue, spin_steps
from spinsail.pipeline.cli import main

DATA = Path(__file__).resolve().parents[1] / "data" / "ikaros"
NAMES = ("deployment", "reorientation")


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def truth(name):
    return json.loads((DATA / f"surrogate_{name}.truth.json").read_text())


@pytest.fixture(scope="module")
def telemetry(tmp_path_factory):
    out = tmp_path_factory.mktemp("events")
    paths = {}
    for name in NAMES:
        paths[name] = out / f"{name}.parquet"
        r = run("ingest", DATA / f"surrogate_{name}.csv", "--mapping", DATA / f"surrogate_{name}.mapping.toml",
                "--out", paths[name])
        assert r.exit_code == 0, r.output
    return paths


@pytest.mark.parametrize("name", NAMES)
def test_detect_finds_the_surrogate_event_within_60_s_with_its_kind(telemetry, name):
    r = run("events", "detect", telemetry[name], "--json")
    assert r.exit_code == 0, r.output
    found = json.loads(r.output)["candidates"]
    t_true = truth(name)["event"]["t_s"]
    near = [c for c in found if abs(c["t_s"] - t_true) <= 60.0]
    assert len(near) == 1, found
    assert near[0]["kind"] == truth(name)["event"]["kind"]
    assert len(found) == 1  # nothing else in 22 000 s of surrogate telemetry (gaps, duplicates included)


def test_reorientation_found_from_transverse_energy_without_the_thruster_flag(telemetry):
    frame, meta = read_telemetry(telemetry["reorientation"])
    found = detect_events(frame.t.to_numpy(), frame.wx.to_numpy(), frame.wy.to_numpy(), frame.wz.to_numpy(),
                          meta["sample_period_s"], flag=None)
    assert len(found) == 1
    assert abs(found[0].t_s - truth("reorientation")["event"]["t_s"]) <= 60.0
    assert found[0].kind == "other"  # without thrusters or a spin step there is no telling what it was


def test_spin_step_alone_times_the_deployment_and_measures_the_drop(telemetry):
    frame, meta = read_telemetry(telemetry["deployment"])
    grid, valid, (wz,) = _uniform(frame.t.to_numpy(), meta["sample_period_s"], frame.wz.to_numpy())
    steps = spin_steps(grid, valid, wz, meta["sample_period_s"])
    tr = truth("deployment")
    assert len(steps) == 1
    assert abs(steps[0][0] - tr["event"]["t_s"]) <= 60.0
    drop = tr["spin"]["after_hz"] - tr["spin"]["before_hz"]
    assert steps[0][1] == pytest.approx(drop, rel=0.1)


def test_steady_spin_with_noise_has_no_events(tmp_path):
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 20_000.0)
    frame = pd.DataFrame({"t": t, "wx": rng.normal(0, 3e-5, t.size), "wy": rng.normal(0, 3e-5, t.size),
                          "wz": 2 * math.pi * 0.0417 + rng.normal(0, 3e-5, t.size)})
    write_telemetry(frame, make_metadata(frame, source="surrogate", spacecraft="IKAROS", epoch_utc=None),
                    tmp_path / "quiet.parquet")
    r = run("events", "detect", tmp_path / "quiet.parquet", "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["candidates"] == []


def test_detected_catalogue_is_a_catalogue_the_window_stage_reads(telemetry, tmp_path):
    cat = tmp_path / "detected.toml"
    r = run("events", "detect", telemetry["deployment"], "--out", cat)
    assert r.exit_code == 0, r.output
    assert "deployment" in r.output and "t [s]" in r.output
    (event,) = parse_catalogue(cat.read_text(), str(cat))
    assert event.kind == "deployment" and event.telemetry == "surrogate_deployment.csv"
    w = run("window", telemetry["deployment"], "--event", event.name, "--catalogue", cat, "--out", tmp_path / "w.parquet")
    assert w.exit_code == 0, w.output


def test_bundled_catalogue_matches_the_surrogate_truth():
    events = parse_catalogue((DATA / "events.toml").read_text(), "events.toml")
    assert {e.kind for e in events} == {"deployment", "reorientation"}
    for name in NAMES:
        tr = truth(name)
        (e,) = [e for e in events if e.telemetry == f"surrogate_{name}.csv"]
        assert e.time_s(tr["epoch_utc"]) == pytest.approx(tr["event"]["t_s"], abs=1e-3)
        assert e.window_start_s >= 0 and e.time_s(tr["epoch_utc"]) + e.window_start_s + e.window_duration_s <= tr["duration_s"]
        # The window starts after the spin change settled / the last thruster pulse.
        assert e.time_s(tr["epoch_utc"]) + e.window_start_s > tr["event"]["excitation_end_t_s"] + 60


def test_window_finds_the_campaigns_event_name_in_the_bundled_catalogue(telemetry, tmp_path):
    w = run("window", telemetry["deployment"], "--event", "deployment", "--out", tmp_path / "w.parquet")
    assert w.exit_code == 0, w.output


def test_bundled_catalogue_and_campaign_name_the_same_events_at_the_same_times():
    # `spinsail window T --event deployment` must find the event the campaign calls deployment.
    from spinsail.pipeline.campaign.campaign import load_campaign

    campaign = load_campaign(DATA / "campaign.toml")
    events = {e.name: e for e in parse_catalogue((DATA / "events.toml").read_text(), "events.toml")}
    assert set(events) == {e.name for e in campaign.events}
    for ce in campaign.events:
        e = events[ce.name]
        assert e.kind == ce.kind
        assert (e.window_start_s, e.window_duration_s) == (ce.window_start_s, ce.window_duration_s)


@pytest.mark.parametrize("body, words", [
    ('[[event]]\nname = "a"\nkind = "deployment"\n', "exactly one of t"),
    ('[[event]]\nname = "a"\nt = 1.0\nutc = "2010-06-09T00:00:00Z"\n', "exactly one of t"),
    ('[[event]]\nname = "a"\nkind = "launch"\nt = 1.0\n', "kind: 'launch' is not one of"),
    ('[[event]]\nname = "a"\nt = 1.0\naxis = "wz"\n', "axis: 'wz' is not one of"),
    ('[[event]]\nname = "a"\nutc = "yesterday"\n', "not an ISO 8601"),
    ('[[event]]\nname = "a"\nt = 1.0\n[[event]]\nname = "a"\nt = 2.0\n', "appears twice"),
    ('title = "nothing"\n', "no [[event]] tables"),
])
def test_malformed_catalogue_is_bad_input(tmp_path, body, words):
    with pytest.raises(InputError, match=words.replace("[", r"\[")):
        parse_catalogue(body, "cat.toml")
    (tmp_path / "cat.toml").write_text(body)
    r = run("events", "list", tmp_path / "cat.toml")
    assert r.exit_code == 2 and words in r.output


def test_window_refuses_an_event_of_another_telemetry_file(telemetry):
    r = run("window", telemetry["deployment"], "--event", "reorientation",
            "--catalogue", DATA / "events.toml")
    assert r.exit_code == 2 and "belongs to surrogate_reorientation.csv" in r.output


def test_every_utc_to_t_conversion_counts_a_leap_second_as_t_does():
    """t is elapsed SI seconds: an event given in UTC, an instant given to spinsail.spectrum and a candidate's
    UTC label all count the leap second at the end of 2012-06-30 (one class of conversion, one rule)."""
    from spinsail.pipeline.analysis import events
    from spinsail.pipeline.analysis.chain.inputs import instant_s

    epoch, utc = "2012-06-30T23:59:00Z", "2012-07-01T00:01:00Z"
    event = events.Event("deployment", "deployment", None, utc, 60.0, 3600.0)
    assert event.time_s(epoch) == 121.0
    assert instant_s("start", utc, epoch) == 121.0
    assert events.utc_after(epoch, 121.0) == "2012-07-01T00:01:00.000Z"
    assert events.elapsed_s("2012-06-30T23:59:60.5Z", epoch, "event") == 60.5
    assert instant_s("start", utc, "2012-06-30T23:59:60Z") == 61.0  # an epoch at the leap second: it, then 60 s
    with pytest.raises(InputError, match="not an ISO 8601 UTC time"):
        events.elapsed_s("2012-07-01T25:00:00Z", epoch, "event 'x'")
