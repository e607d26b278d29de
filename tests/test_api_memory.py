"""The in-memory API: spinsail.spectrum and spinsail.peaks on arrays and DataFrames, the same numbers as the files."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import spinsail
from spinsail.pipeline.analysis import chain

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def telemetry(tmp_path_factory):
    folder = tmp_path_factory.mktemp("api")
    mapping = spinsail.load_mapping(ROOT / "data/ikaros/surrogate_deployment.mapping.toml")
    return spinsail.ingest_file(ROOT / "data/ikaros/surrogate_deployment.csv", mapping, folder / "tel.parquet").out


def _synthetic(n=4000, f_hz=0.0356, spin_hz=0.04):
    t = np.arange(float(n))
    phase = 2 * np.pi * f_hz * t
    return t, 1e-3 * np.sin(phase), 1e-3 * np.cos(phase), np.full(n, 2 * np.pi * spin_hz)


def test_spectrum_in_memory_equals_the_spectrum_file(telemetry, tmp_path):
    frame, meta = spinsail.read_telemetry(telemetry)
    memory = spinsail.spectrum(frame, meta=meta, start_s=6120.0, duration_s=10000.0)
    spinsail.cut_window(telemetry, tmp_path / "w.parquet", start_s=6120.0, duration_s=10000.0)
    table, smeta = spinsail.take_spectrum(tmp_path / "w.parquet", tmp_path / "s.parquet")
    pd.testing.assert_frame_equal(memory.to_frame(), table)
    written, _ = spinsail.read_spectrum(tmp_path / "s.parquet")
    pd.testing.assert_frame_equal(memory.to_frame(), written)
    assert memory.spin_rate_hz == smeta["spin_rate_hz"] and memory.resolution_hz == smeta["resolution_hz"]
    np.testing.assert_array_equal(memory.frequency_hz, table["f_hz"].to_numpy())
    np.testing.assert_array_equal(memory.amplitude["wy"], table["amp_wy"].to_numpy())


def test_peaks_in_memory_equal_the_peaks_file(telemetry, tmp_path):
    frame, meta = spinsail.read_telemetry(telemetry)
    memory = spinsail.peaks(frame, meta=meta, start_s=6120.0, duration_s=10000.0)
    spinsail.cut_window(telemetry, tmp_path / "w.parquet", start_s=6120.0, duration_s=10000.0)
    spinsail.take_spectrum(tmp_path / "w.parquet", tmp_path / "s.parquet")
    table, doc = spinsail.pick_peaks(tmp_path / "s.parquet")
    pd.testing.assert_frame_equal(memory.to_frame(), table)
    assert memory.f_norm.round(3).tolist() == [0.89, 1.5, 1.99]  # the surrogate's B0, B1, B2
    assert memory.amplitude_unit == doc["columns"]["amplitude"] == "rad/s"


def test_arrays_and_dataframe_give_the_same_spectrum():
    t, wx, wy, wz = _synthetic()
    from_arrays = spinsail.spectrum(t, wx, wy, wz)
    from_frame = spinsail.spectrum(pd.DataFrame({"t": t, "wx": wx, "wy": wy, "wz": wz}))
    pd.testing.assert_frame_equal(from_arrays.to_frame(), from_frame.to_frame())
    assert from_arrays.metadata["source"] == "unknown"


def test_no_default_claims_flight_data(tmp_path):
    """Arrays, a DataFrame without metadata and a raw file without a mapping are of undeclared
    source, and every label says so; flight is only what a user declares."""
    from click.testing import CliRunner

    from spinsail.core.telemetry import source_label
    from spinsail.pipeline.cli import main

    t, wx, wy, wz = _synthetic()
    assert spinsail.spectrum(t, wx, wy, wz).metadata["source"] == "unknown"
    assert spinsail.peaks(t, wx, wy, wz).metadata["source"] == "unknown"
    raw = tmp_path / "r.csv"
    rows = zip(*(x.tolist() for x in (t, wx, wy, wz)))
    raw.write_text("t,wx,wy,wz\n" + "".join(f"{a!r},{b!r},{c!r},{d!r}\n" for a, b, c, d in rows))
    assert CliRunner().invoke(main, ["ingest", str(raw), "--out", str(tmp_path / "r.parquet")]).exit_code == 0
    assert spinsail.read_telemetry(tmp_path / "r.parquet")[1]["source"] == "unknown"
    assert "flight" not in source_label("unknown").replace("not declared flight", "")
    assert CliRunner().invoke(main, ["ingest", str(raw), "--source", "flight", "--out",
                                     str(tmp_path / "f.parquet")]).exit_code == 0
    assert spinsail.read_telemetry(tmp_path / "f.parquet")[1]["source"] == "flight"


def test_window_dataframe_with_its_metadata_is_used_as_cut(telemetry):
    window, wmeta, _ = spinsail.cut_window(telemetry, start_s=6120.0, duration_s=10000.0)
    s = spinsail.spectrum(window, meta=wmeta)
    assert s.metadata["window"]["start_s"] == 6120.0 and s.metadata["source"] == "surrogate"
    with pytest.raises(ValueError, match="cut already"):
        spinsail.spectrum(window, meta=wmeta, start_s=0.0)


def test_cut_window_without_an_output_writes_nothing(telemetry, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    window, wmeta, w = spinsail.cut_window(telemetry, start_s=6120.0, duration_s=10000.0)
    assert len(window) == 10000 and wmeta["product"] == "window"
    assert list(tmp_path.iterdir()) == []


def test_peaks_of_an_in_memory_spectrum_carry_the_window_modes():
    t, wx, wy, wz = _synthetic()
    s = spinsail.spectrum(t, wx, wy, wz)
    p = spinsail.peaks(s, modal=True)
    assert p.columns["mode_f_hz"][0] == pytest.approx(0.0356, rel=1e-3)
    assert "f_start_unc_hz" in p.metadata["columns"]
    frame, smeta = s.to_frame(), s.metadata
    with pytest.raises(ValueError, match="needs the window"):
        spinsail.peaks(frame, meta=smeta, modal=True)
    with pytest.raises(ValueError, match="needs its metadata"):
        spinsail.peaks(frame)


def test_welch_psd_carries_its_unit():
    t, wx, wy, wz = _synthetic(8000)
    s = spinsail.spectrum(t, wx, wy, wz, params=spinsail.SpectrumParams(method="welch"))
    assert s.quantity == "psd" and s.amplitude_unit == "(rad/s)^2/Hz" and s.phase_rad is None
    assert spinsail.peaks(s).amplitude_unit == "(rad/s)^2/Hz"


def test_to_xarray_carries_cf_units():
    xr = pytest.importorskip("xarray", reason="xarray is not installed (pip install 'spinsail[xarray]')")
    t, wx, wy, wz = _synthetic()
    ds = spinsail.spectrum(t, wx, wy, wz).to_xarray()
    assert isinstance(ds, xr.Dataset)
    assert ds["f_hz"].attrs["units"] == "Hz" and ds["f_norm"].attrs["units"] == "1"
    assert ds["amp_wx"].attrs["units"] == "rad/s" and ds["phase_wy"].attrs["units"] == "rad"
    assert ds.attrs["method"] == "fft"
    peaks = spinsail.peaks(t, wx, wy, wz).to_xarray()
    assert peaks["f_hz"].attrs["units"] == "Hz" and peaks["amplitude"].attrs["units"] == "rad/s"
    assert peaks["f_unc_hz"].attrs == {"units": "Hz", "long_name": "1 sigma"}
    assert peaks.sizes["rank"] == 1


def test_to_xarray_without_xarray_names_the_extra(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_xarray(name, *args, **kwargs):
        if name == "xarray":
            raise ImportError("no xarray")
        return real(name, *args, **kwargs)

    t, wx, wy, wz = _synthetic()
    s = spinsail.spectrum(t, wx, wy, wz)
    monkeypatch.setattr(builtins, "__import__", no_xarray)
    with pytest.raises(ImportError, match=r"spinsail\[xarray\]"):
        s.to_xarray()


def test_arrays_are_checked_with_their_names():
    t, wx, wy, wz = _synthetic()
    with pytest.raises(ValueError, match="wx, wy, wz"):
        spinsail.spectrum(t, wx)
    with pytest.raises(ValueError, match="unequal lengths"):
        spinsail.spectrum(t, wx[:-1], wy, wz)
    assert chain.spectrum is spinsail.spectrum
