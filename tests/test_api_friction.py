"""The in-memory API as a dynamicist types it without the docs open: each call that got in the way
of a new user now works, or is refused naming what to pass."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

import spinsail  # noqa: E402
from spinsail.core.arguments import BadType, BadValue  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def surrogate(tmp_path_factory):
    out = tmp_path_factory.mktemp("friction") / "tel.parquet"
    mapping = spinsail.load_mapping(ROOT / "data/ikaros/surrogate_deployment.mapping.toml")
    spinsail.ingest_file(ROOT / "data/ikaros/surrogate_deployment.csv", mapping, out)
    return spinsail.read_telemetry(out)


def test_start_is_seconds_a_timestamp_a_datetime64_or_iso_text_and_duration_a_timedelta(surrogate):
    frame, meta = surrogate
    assert meta["epoch_utc"] == "2010-06-09T06:00:00Z"  # the 6120 s of the old call: 07:42 UTC
    by_seconds = spinsail.spectrum(frame, meta=meta, start=6120.0, duration=10000.0)
    for start, duration in (("2010-06-09T07:42:00Z", "10000s"), (pd.Timestamp("2010-06-09 07:42"), pd.Timedelta("10000s")),
                            (np.datetime64("2010-06-09T07:42:00"), np.timedelta64(10000, "s"))):
        s = spinsail.spectrum(frame, meta=meta, start=start, duration=duration)
        assert s.metadata["window"]["start_s"] == by_seconds.metadata["window"]["start_s"] == 6120.0
        np.testing.assert_array_equal(s.amplitude["wx"], by_seconds.amplitude["wx"])
    # the earlier names still work, as one setting
    old = spinsail.spectrum(frame, meta=meta, start_s=6120.0, duration_s=10000.0)
    np.testing.assert_array_equal(old.amplitude["wx"], by_seconds.amplitude["wx"])
    with pytest.raises(BadValue, match="start, start_s: both given"):
        spinsail.spectrum(frame, meta=meta, start=6120.0, start_s=6120.0)


def test_a_utc_instant_without_an_epoch_is_refused_naming_start():
    t = np.arange(3000.0)
    with pytest.raises(BadValue, match=r"start = '2010-06-09T07:42:00Z': a UTC instant, but the data carry no "
                                       r"epoch_utc"):
        spinsail.spectrum(t, np.sin(t), np.cos(t), np.full(t.size, 0.26), start="2010-06-09T07:42:00Z")


def test_event_takes_the_catalogues_window_by_name_or_as_an_event(surrogate):
    frame, meta = surrogate
    s = spinsail.spectrum(frame, meta=meta, event="deployment")
    assert (s.metadata["window"]["start_s"], s.metadata["window"]["duration_s"]) == (6120.0, 10000.0)
    with pytest.raises(BadValue, match="event = 'unfurl': not in the bundled catalogue .deployment, reorientation."):
        spinsail.spectrum(frame, meta=meta, event="unfurl")
    with pytest.raises(BadValue, match="event: given with start or duration"):
        spinsail.spectrum(frame, meta=meta, event="deployment", start=0.0)


def test_window_and_spectrum_settings_are_keywords_and_their_gap_error_names_the_setting(surrogate):
    frame, meta = surrogate
    welch = spinsail.spectrum(frame, meta=meta, event="deployment", method="welch", detrend_degree=2)
    assert welch.quantity == "psd" and welch.metadata["window"]["n_samples"] > 0
    with pytest.raises(Exception, match=r"raise max_gap_s \(--max-gap-s of spinsail window, the key in a "
                                        r"campaign's event, WindowParams in Python\)"):
        spinsail.spectrum(frame, meta=meta, start=2900.0, duration=1000.0, max_gap_s=5.0)  # the long gap
    wide = spinsail.spectrum(frame, meta=meta, start=2900.0, duration=1000.0, max_gap_s=300.0, max_missing=0.5)
    assert wide.metadata["window"]["n_interpolated"] > 0
    with pytest.raises(BadType, match="max_gap: not a setting of spectrum.*give any of max_gap_s"):
        spinsail.spectrum(frame, meta=meta, max_gap=5.0)


def test_peaks_take_their_settings_as_keywords_and_a_peakparams_still_works(surrogate):
    frame, meta = surrogate
    s = spinsail.spectrum(frame, meta=meta, event="deployment")
    wy = spinsail.peaks(s, axis="wy")
    assert wy.axis == "wy"
    assert len(spinsail.peaks(s, max_peaks=2)) == 2
    same = spinsail.peaks(s, params=spinsail.PeakParams(max_peaks=2))
    np.testing.assert_array_equal(same.frequency_hz, spinsail.peaks(s, max_peaks=2).frequency_hz)
    from_telemetry = spinsail.peaks(frame, meta=meta, event="deployment", method="fft", max_peaks=3)
    np.testing.assert_array_equal(from_telemetry.frequency_hz, spinsail.peaks(s, max_peaks=3).frequency_hz)
    with pytest.raises(BadValue, match="method: given with a spectrum"):
        spinsail.peaks(s, method="welch")
    with pytest.raises(BadType, match="n_peaks: not a setting of peaks"):
        spinsail.peaks(s, n_peaks=3)


def test_records_print_short_iterate_and_draw(surrogate):
    frame, meta = surrogate
    s = spinsail.spectrum(frame, meta=meta, event="deployment")
    p = spinsail.peaks(s, max_peaks=5)
    assert len(repr(s)) < 200 and "array" not in repr(s) and "SURROGATE" not in repr(s) and "surrogate" in repr(s)
    assert repr(p).startswith(f"Peaks({len(p)} of wx") and len(repr(p)) < 250
    listed = list(p)
    assert [q.rank for q in listed] == list(range(1, len(p) + 1)) and listed[0] == p[0]
    assert listed[0].frequency_hz == p.frequency_hz[0] and listed[0].f_norm == p.f_norm[0]
    np.testing.assert_array_equal(s.f_hz, s.frequency_hz)
    np.testing.assert_array_equal(p.f_hz, p.frequency_hz)
    import matplotlib.pyplot as plt

    ax = s.plot()
    assert ax.get_xlabel() == "frequency [Hz]" and "[rad/s]" in ax.get_ylabel()
    fig, given = plt.subplots()
    assert p.plot(ax=given, rate_unit="deg/s") is given and "[deg/s]" in given.get_ylabel()
    plt.close("all")
