"""The bundled SURROGATE telemetry: reproducible, labelled, carrying the paper's frequencies,
and recovered through the real raw -> ingest -> window -> spectrum -> peaks path."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from spinsail.core.telemetry import read_telemetry
from spinsail.pipeline.analysis.chain import read_window
from spinsail.pipeline.cli import main
from spinsail.sim import surrogate

DATA = Path(__file__).resolve().parents[1] / "data" / "ikaros"
SPECS = {"deployment": surrogate.DEPLOYMENT, "reorientation": surrogate.REORIENTATION}


def run(*args):
    result = CliRunner().invoke(main, [str(a) for a in args])
    assert result.exit_code == 0, result.output
    return result


def truth(name):
    return json.loads((DATA / f"surrogate_{name}.truth.json").read_text())


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    """Each event taken through the CLI from its raw file: {name: (telemetry, window, peaks json)}."""
    out = tmp_path_factory.mktemp("surrogate")
    done = {}
    for name, spec in SPECS.items():
        tel, win, spec_file = out / f"{name}.parquet", out / f"w_{name}.parquet", out / f"s_{name}.parquet"
        run("ingest", DATA / f"surrogate_{name}.csv", "--mapping", DATA / f"surrogate_{name}.mapping.toml", "--out", tel)
        run("window", tel, "--event", spec.name, "--catalogue", DATA / "events.toml", "--out", win)
        run("spectrum", win, "--out", spec_file)
        doc = json.loads(run("peaks", spec_file, "--modal", win, "--json").output)
        done[name] = (tel, win, doc)
    return done


def test_make_data_regenerates_the_committed_files_byte_for_byte(tmp_path):
    written = surrogate.write_all(tmp_path)
    assert len(written) == 7
    for path in written:
        assert path.read_bytes() == (DATA / path.name).read_bytes(), path.name


def test_every_file_and_its_metadata_says_surrogate(chain):
    for name in SPECS:
        stem = f"surrogate_{name}"
        assert "SURROGATE" in (DATA / f"{stem}.csv").open().readline()
        mapping = tomllib.loads((DATA / f"{stem}.mapping.toml").read_text())
        assert mapping["dataset"]["source"] == "surrogate"
        assert truth(name)["source"] == "surrogate"
        _, meta = read_telemetry(chain[name][0])
        assert meta["source"] == "surrogate"
        assert chain[name][2]["source"] == "surrogate"
    assert "SURROGATE" in (DATA / "events.toml").open().readline()


def test_programmed_frequencies_are_the_papers_flight_peaks_and_fmm_modes():
    # docs/model.md section 4: Table 3, Table 4 (corrected by a factor of ten), Fig. 8a's B1 and B2.
    dep, reo = truth("deployment"), truth("reorientation")
    assert dep["spin"]["after_hz"] == 0.0417 and reo["spin"]["after_hz"] == 0.0247
    assert dep["spin"]["before_hz"] > dep["spin"]["after_hz"]  # the spin drops at deployment
    assert sorted(m["f_hz"] for m in dep["modes"]) == pytest.approx([0.0371, 1.50 * 0.0417, 1.99 * 0.0417])
    assert sorted(m["f_hz"] for m in reo["modes"]) == pytest.approx([0.884 * 0.0247, 0.0391, 0.0488])


def test_spin_rate_drops_at_the_deployment(chain):
    frame, _ = read_telemetry(chain["deployment"][0])
    t0 = truth("deployment")["event"]["t_s"]
    before = frame.loc[(frame.t > t0 - 1000) & (frame.t < t0), "wz"].mean() / (2 * math.pi)
    after = frame.loc[(frame.t > t0 + 300) & (frame.t < t0 + 1300), "wz"].mean() / (2 * math.pi)
    assert before == pytest.approx(truth("deployment")["spin"]["before_hz"], abs=1e-5)
    assert after == pytest.approx(0.0417, abs=1e-5)


def test_transverse_rates_of_about_one_deg_s_decay_over_thousands_of_seconds(chain):
    # Fig. 7: oscillations of about 1 deg/s after the deployment, damped gradually.
    frame, _ = read_telemetry(chain["deployment"][0])
    t0 = truth("deployment")["event"]["t_s"]
    wx_deg = np.degrees(frame["wx"].to_numpy())
    t = frame["t"].to_numpy()
    early = np.sqrt(np.mean(wx_deg[(t >= t0) & (t < t0 + 1000)] ** 2))
    late = np.sqrt(np.mean(wx_deg[(t >= t0 + 5000) & (t < t0 + 6000)] ** 2))
    quiet = np.sqrt(np.mean(wx_deg[(t >= t0 - 1000) & (t < t0)] ** 2))
    assert 0.3 < early < 2.0
    assert 0.05 * early < late < 0.5 * early
    assert quiet < 0.01


def test_ingest_drops_the_duplicated_packets_and_quarantines_the_corrupted_rows(chain):
    for name in SPECS:
        _, meta = read_telemetry(chain[name][0])
        tr = truth(name)
        assert meta["duplicates_dropped"] == len(tr["duplicated_rows_t_s"])
        assert meta["rows_quarantined"] == len(tr["corrupted_rows_t_s"])
        missing = sum(b - a for a, b in tr["gaps_t_s"])
        assert meta["rows_kept"] == tr["duration_s"] - missing - len(tr["corrupted_rows_t_s"])
        # Every programmed gap shows as a gap of the canonical file.
        for a, b in tr["gaps_t_s"]:
            assert any(g0 <= a - 1 and g1 >= b for g0, g1 in meta["gaps"]), (a, b)


def test_thruster_flag_channel_marks_the_reorientation_pulses(chain):
    frame, meta = read_telemetry(chain["reorientation"][0])
    tr = truth("reorientation")
    firing = frame.loc[frame["thruster_flag"] > 0]
    assert set(firing["thruster_flag"]) == {float(surrogate.THRUSTERS_3_AND_4)}
    assert len(firing) == len(tr["thruster_pulses_t_s"]) * tr["thruster_pulse_length_s"]
    assert firing["t"].min() == tr["event"]["t_s"]


@pytest.mark.parametrize("name", list(SPECS))
def test_raw_to_peaks_recovers_programmed_frequencies_within_tenth_of_resolution(chain, name):
    doc = chain[name][2]
    tol = 0.1 * doc["resolution_hz"]
    f_peaks = np.array([p["f_hz"] for p in doc["peaks"]])
    for mode in truth(name)["modes"]:
        best = doc["peaks"][int(np.argmin(np.abs(f_peaks - mode["f_hz"])))]
        assert abs(best["f_hz"] - mode["f_hz"]) < tol, mode["label"]
        # The second estimator beside it: the matrix pencil's frequency and damping ratio.
        assert abs(best["mode_f_hz"] - mode["f_hz"]) < tol, mode["label"]
        assert best["mode_zeta"] == pytest.approx(mode["zeta"], rel=0.2), mode["label"]


@pytest.mark.parametrize("name", list(SPECS))
def test_frequency_uncertainty_of_each_programmed_mode_is_an_honest_one_sigma(chain, name):
    # The record has gaps filled by interpolation, neighbouring modes and decaying lines: f_unc
    # must cover what they do to each programmed mode's peak, |f - f_programmed| < 3 f_unc.
    doc = chain[name][2]
    f_peaks = np.array([p["f_hz"] for p in doc["peaks"]])
    for mode in truth(name)["modes"]:
        best = doc["peaks"][int(np.argmin(np.abs(f_peaks - mode["f_hz"])))]
        z = (best["f_hz"] - mode["f_hz"]) / best["f_unc_hz"]
        assert abs(z) < 3.0, (mode["label"], z, best["f_unc_hz"])
        # The window-start term is a separate, positive figure of the same peak.
        assert best["f_start_unc_hz"] > 0.0, mode["label"]


def test_reorientation_peaks_ranked_as_in_table_4(chain):
    # Flight: the first peak (by height) near B2 at 0.0488 Hz, the second at 0.0391 Hz.
    peaks = chain["reorientation"][2]["peaks"]
    tol = 0.1 * chain["reorientation"][2]["resolution_hz"]
    assert abs(peaks[0]["f_hz"] - 0.0488) < tol and abs(peaks[1]["f_hz"] - 0.0391) < tol
    assert peaks[0]["f_norm"] == pytest.approx(1.98, abs=0.005)
    assert peaks[1]["f_norm"] == pytest.approx(1.58, abs=0.01)


@pytest.mark.parametrize("name", list(SPECS))
def test_window_spin_rate_is_the_programmed_spin_plus_gyro_bias(chain, name):
    _, meta = read_window(chain[name][1])
    spec = SPECS[name]
    grid = meta["start_s"] + np.arange(meta["n_samples"]) * meta["sample_period_s"]
    expected = np.mean(surrogate.spin_rate_hz(grid, spec) + spec.bias_deg_s[2].at(grid) / 360.0)
    assert meta["spin"]["present"]
    assert meta["spin_rate_hz"] == pytest.approx(expected, abs=5 * meta["spin"]["rate_unc_hz"] + 1e-8)
