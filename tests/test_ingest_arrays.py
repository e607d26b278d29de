"""HDF5, NetCDF and CDF telemetry: each file is written here by the format's own library, read back
through the mapping, and its hostile forms (a missing variable, a wrong shape, NaN and fill values,
times out of order, wrong units) are refused or quarantined as the other readers do."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from spinsail.core.errors import InputError
from spinsail.ingest import Mapping, ingest_file, quarantine_path, read_telemetry
from spinsail.ingest.arrays import rate_unit_of
from spinsail.pipeline.cli import main

h5py = pytest.importorskip("h5py")
h5netcdf = pytest.importorskip("h5netcdf")
cdflib = pytest.importorskip("cdflib")

DEG = math.pi / 180.0
EPOCH = "2010-06-09T00:00:00Z"
N = 6


def run_cli(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def one_line_error(result, *needles: str) -> str:
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("spinsail: error:"), result.output
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def _rates(n: int = N) -> dict[str, np.ndarray]:
    """Body rates in deg/s: a 0.03 Hz nutation on wx, wy about a 15 deg/s spin."""
    t = np.arange(n, dtype=np.float64)
    return {"wx": 0.5 * np.sin(2 * np.pi * 0.03 * t), "wy": 0.5 * np.cos(2 * np.pi * 0.03 * t),
            "wz": np.full(n, 15.0)}


def write_hdf5(path: Path, t=None, rates=None, units="deg/s", time_units="s", vector=False) -> Path:
    rates = _rates() if rates is None else rates
    t = np.arange(len(rates["wx"]), dtype=np.float64) if t is None else t
    with h5py.File(path, "w") as f:
        g = f.create_group("adcs")
        g.create_dataset("time", data=t).attrs["units"] = time_units
        if vector:
            g.create_dataset("omega", data=np.column_stack([rates[c] for c in ("wx", "wy", "wz")]))
            g["omega"].attrs["units"] = units
        else:
            for c, v in rates.items():
                g.create_dataset(f"g{c[1]}", data=v).attrs["units"] = units
    return path


def write_netcdf4(path: Path, t=None, rates=None, time_units=f"seconds since {EPOCH}", fill=None) -> Path:
    rates = _rates() if rates is None else rates
    t = np.arange(len(rates["wx"]), dtype=np.float64) if t is None else t
    with h5netcdf.File(path, "w") as f:
        f.dimensions = {"time": len(t)}
        time = f.create_variable("time", ("time",), "f8")
        time[...] = t
        time.attrs["units"] = time_units
        for c, v in rates.items():
            var = f.create_variable(c.upper(), ("time",), "f8", fillvalue=fill)
            var[...] = v
            var.attrs["units"] = "degrees/s"
    return path


def write_netcdf3(path: Path, rates=None, time_units=f"seconds since {EPOCH}", wy_attrs=None) -> Path:
    from scipy.io import netcdf_file

    rates = _rates() if rates is None else rates
    n = len(rates["wx"])
    with netcdf_file(path, "w") as f:
        f.createDimension("time", n)
        time = f.createVariable("time", "d", ("time",))
        time[:] = np.arange(n, dtype=np.float64)
        time.units = time_units
        for c, v in rates.items():
            # packed as CF does: 0.001 deg/s per count
            var = f.createVariable(c.upper(), "i", ("time",))
            var[:] = np.round(v / 0.001).astype(np.int32)
            var.scale_factor = 0.001
            var.units = "deg s-1"
            var._FillValue = np.int32(-99999)
        for key, value in (wy_attrs or {}).items():
            setattr(f.variables["WY"], key, value)
    return path


def write_cdf(path: Path, epochs, rates=None, epoch_type=33, units="deg/s", fill=-1e31) -> Path:
    from cdflib.cdfwrite import CDF

    rates = _rates(len(epochs)) if rates is None else rates
    cdf = CDF(str(path), cdf_spec={"Compressed": False}, delete=True)
    cdf.write_var({"Variable": "Epoch", "Data_Type": epoch_type, "Num_Elements": 1, "Rec_Vary": True,
                   "Dim_Sizes": []}, var_attrs={"FILLVAL": [-9223372036854775808, "CDF_TIME_TT2000"]}
                  if epoch_type == 33 else None, var_data=np.asarray(epochs))
    omega = np.column_stack([rates[c] for c in ("wx", "wy", "wz")])
    cdf.write_var({"Variable": "omega_body", "Data_Type": 45, "Num_Elements": 1, "Rec_Vary": True,
                   "Dim_Sizes": [3]}, var_attrs={"UNITS": units, "FILLVAL": fill}, var_data=omega)
    cdf.close()
    return path


def tt2000(*stamps: list[int]) -> np.ndarray:
    return np.atleast_1d(np.asarray(cdflib.cdfepoch.compute_tt2000([list(s) for s in stamps]), dtype=np.int64))


def mapping_file(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text).lstrip("\n"), encoding="utf-8")
    return path


HDF5_MAPPING = """
    [file]
    format = "hdf5"
    [columns]
    t = "adcs/time"
    wx = "adcs/gx"
    wy = "adcs/gy"
    wz = "adcs/gz"
    [units]
    wx = "deg/s"
    wy = "deg/s"
    wz = "deg/s"
    [time]
    epoch_utc = "2010-06-09T00:00:00Z"
    """

DEG_UNITS = {c: "deg/s" for c in ("wx", "wy", "wz")}


# ---- what each reader accepts ------------------------------------------------------------------


def test_hdf5_datasets_by_path_give_the_rates_in_rad_per_s(tmp_path):
    raw = write_hdf5(tmp_path / "adcs.h5")
    mapping = mapping_file(tmp_path / "m.toml", HDF5_MAPPING)
    result = run_cli("ingest", raw, "--mapping", mapping, "--out", tmp_path / "o.parquet")
    assert result.exit_code == 0, result.output
    frame, meta = read_telemetry(tmp_path / "o.parquet")
    np.testing.assert_array_equal(frame["t"], np.arange(N))
    np.testing.assert_allclose(frame["wx"], _rates()["wx"] * DEG, rtol=1e-15)
    assert meta["epoch_utc"] == EPOCH and meta["raw_variables"]["format"] == "hdf5"
    assert meta["raw_variables"]["columns"]["wx"] == "adcs/gx"


def test_hdf5_components_of_a_vector_dataset(tmp_path):
    raw = write_hdf5(tmp_path / "adcs.h5", vector=True)
    mapping = Mapping(format="hdf5", units=DEG_UNITS,
                      columns={"t": "adcs/time", "wx": "adcs/omega[0]", "wy": "adcs/omega[1]", "wz": "adcs/omega[2]"})
    frame, _ = read_telemetry(ingest_file(raw, mapping, tmp_path / "o.parquet").out)
    np.testing.assert_allclose(frame["wz"], 15.0 * DEG)
    np.testing.assert_allclose(frame["wy"], _rates()["wy"] * DEG, rtol=1e-15)


@pytest.mark.parametrize("writer", [write_netcdf4, write_netcdf3], ids=["netcdf4", "netcdf3-classic"])
def test_netcdf_cf_time_places_the_records_in_utc(tmp_path, writer):
    raw = writer(tmp_path / "adcs.nc")
    mapping = Mapping(format="netcdf", units=DEG_UNITS, columns={"t": "time", "wx": "WX", "wy": "WY", "wz": "WZ"})
    frame, meta = read_telemetry(ingest_file(raw, mapping, tmp_path / "o.parquet").out)
    assert meta["epoch_utc"] == EPOCH and meta["raw_variables"]["time"] == f"seconds since {EPOCH}"
    np.testing.assert_array_equal(frame["t"], np.arange(N))
    # the classic file is packed in counts of 0.001 deg/s (scale_factor): unpacked to within a count
    np.testing.assert_allclose(frame["wx"], _rates()["wx"] * DEG, rtol=0, atol=0.0006 * DEG)


def test_netcdf_time_in_days_since_an_epoch(tmp_path):
    raw = write_netcdf4(tmp_path / "a.nc", t=np.arange(N) / 86400.0, time_units="days since 2010-06-09 00:00:00")
    mapping = Mapping(format="netcdf", units=DEG_UNITS, columns={"t": "time", "wx": "WX", "wy": "WY", "wz": "WZ"},
                      epoch_utc="2010-06-08T23:59:58Z")
    frame, meta = read_telemetry(ingest_file(raw, mapping, tmp_path / "o.parquet").out)
    assert meta["epoch_utc"] == "2010-06-08T23:59:58Z"
    np.testing.assert_allclose(frame["t"], np.arange(N) + 2.0, atol=1e-6)


def test_cdf_tt2000_across_a_leap_second_counts_it(tmp_path):
    epochs = tt2000([2016, 12, 31, 23, 59, 58, 0, 0, 0], [2016, 12, 31, 23, 59, 59, 0, 0, 0],
                    [2016, 12, 31, 23, 59, 60, 0, 0, 0], [2017, 1, 1, 0, 0, 0, 0, 0, 0])
    raw = write_cdf(tmp_path / "a.cdf", epochs)
    mapping = Mapping(format="cdf", units=DEG_UNITS,
                      columns={"t": "Epoch", "wx": "omega_body[0]", "wy": "omega_body[1]", "wz": "omega_body[2]"})
    frame, meta = read_telemetry(ingest_file(raw, mapping, tmp_path / "o.parquet").out)
    assert meta["epoch_utc"] == "2016-12-31T23:59:58Z" and meta["raw_variables"]["time"] == "CDF_TIME_TT2000"
    np.testing.assert_array_equal(frame["t"], [0.0, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(frame["wz"], 15.0 * DEG)


def test_cdf_epoch16_seconds_and_picoseconds_are_utc_instants():
    # cdflib's writer splits EPOCH16 records in two, so this converts values as its reader returns them.
    from spinsail.ingest import arrays

    ep = np.asarray(cdflib.cdfepoch.compute_epoch16([[2010, 6, 9, 0, 0, s, 250, 0, 0, 0] for s in range(3)]))
    stamps, time_format, epoch = arrays._cdf_times("e.cdf", ep, arrays.CDF_EPOCH16, np.ones(3, bool), Mapping())
    assert time_format == "iso8601" and epoch is None
    assert stamps.astype(str).tolist() == [f"2010-06-09T00:00:0{s}.250000000" for s in range(3)]


def test_cdf_epoch_milliseconds_with_the_mapping_epoch(tmp_path):
    epochs = np.asarray(cdflib.cdfepoch.compute_epoch([[2010, 6, 9, 0, 0, s, 500] for s in range(N)]))
    raw = write_cdf(tmp_path / "a.cdf", epochs, epoch_type=31)
    mapping = Mapping(format="cdf", units=DEG_UNITS, epoch_utc=EPOCH,
                      columns={"t": "Epoch", "wx": "omega_body[0]", "wy": "omega_body[1]", "wz": "omega_body[2]"})
    frame, meta = read_telemetry(ingest_file(raw, mapping, tmp_path / "o.parquet").out)
    assert meta["epoch_utc"] == EPOCH
    np.testing.assert_allclose(frame["t"], np.arange(N) + 0.5, atol=1e-9)


# ---- hostile files ---------------------------------------------------------------------------------


def test_a_missing_variable_exits_2_listing_what_the_file_holds(tmp_path):
    raw = write_hdf5(tmp_path / "adcs.h5")
    mapping = mapping_file(tmp_path / "m.toml", HDF5_MAPPING.replace("adcs/gz", "adcs/gyro_z"))
    one_line_error(run_cli("ingest", raw, "--mapping", mapping, "--out", tmp_path / "o.parquet"),
                   "adcs.h5", "wz maps to 'adcs/gyro_z'", "adcs/gz", "fix [columns] wz")
    assert not (tmp_path / "o.parquet").exists()


@pytest.mark.parametrize("columns, needles", [
    ({"wx": "adcs/omega"}, ["shape (6, 3)", "adcs/omega[k]"]),
    ({"wx": "adcs/omega[3]"}, ["component 3", "components 0 to 2"]),
    ({"wx": "adcs/time[0]"}, ["two-dimensional", "shape (6,)"]),
    ({"wx": "adcs/short"}, ["differ in length", "4"]),
    ({"wx": "adcs/label"}, ["text, not numbers"]),
])
def test_a_variable_of_the_wrong_shape_or_type_exits_2(tmp_path, columns, needles):
    raw = write_hdf5(tmp_path / "adcs.h5", vector=True)
    with h5py.File(raw, "a") as f:
        f["adcs/short"] = np.zeros(4)
        f["adcs/label"] = np.array([b"a"] * N)
        f["adcs/gy"] = np.zeros(N)
        f["adcs/gz"] = np.zeros(N)
    mapping = Mapping(format="hdf5", units=DEG_UNITS,
                      columns={"t": "adcs/time", "wy": "adcs/gy", "wz": "adcs/gz", **columns})
    with pytest.raises(InputError) as err:
        ingest_file(raw, mapping, tmp_path / "o.parquet")
    for needle in needles:
        assert needle in str(err.value), err.value


def test_nan_and_fill_values_are_quarantined_with_the_record(tmp_path):
    rates = _rates()
    rates["wx"][1] = np.nan
    rates["wy"][3] = -1e30  # the fill value
    t = np.arange(N, dtype=np.float64)
    t[5] = np.nan
    raw = write_netcdf4(tmp_path / "a.nc", t=t, rates=rates, fill=-1e30)
    mapping = Mapping(format="netcdf", units=DEG_UNITS, columns={"t": "time", "wx": "WX", "wy": "WY", "wz": "WZ"})
    result = ingest_file(raw, mapping, tmp_path / "o.parquet")
    assert (result.rows_read, result.rows_kept, result.rows_quarantined) == (N, N - 3, 3)
    q = pd.read_parquet(quarantine_path(tmp_path / "o.parquet"))
    assert q["raw_row"].tolist() == [1, 3, 5]
    assert q["reason"].tolist() == ["non-finite wx (nan)", "field wy is the fill value (-1e+30)", "non-finite t (nan)"]
    assert json.loads(q["raw_text"].iloc[1]) == {"time": 3.0, "WX": rates["wx"][3], "WY": -1e30, "WZ": 15.0}


def test_cdf_fill_epochs_and_rates_are_quarantined(tmp_path):
    epochs = tt2000(*[[2010, 6, 9, 0, 0, s, 0, 0, 0] for s in range(N)])
    epochs[2] = -9223372036854775808
    rates = _rates()
    rates["wz"][4] = -1e31
    raw = write_cdf(tmp_path / "a.cdf", epochs, rates=rates)
    mapping = Mapping(format="cdf", units=DEG_UNITS,
                      columns={"t": "Epoch", "wx": "omega_body[0]", "wy": "omega_body[1]", "wz": "omega_body[2]"})
    result = ingest_file(raw, mapping, tmp_path / "o.parquet")
    q = pd.read_parquet(result.quarantine)
    assert q["raw_row"].tolist() == [2, 4]
    assert q["reason"].str.contains("fill value").all()
    frame, _ = read_telemetry(result.out)
    np.testing.assert_array_equal(frame["t"], [0.0, 1.0, 3.0, 5.0])


def test_times_out_of_order_are_sorted_and_conflicting_duplicates_quarantined(tmp_path):
    t = np.array([0.0, 2.0, 1.0, 3.0, 3.0, 4.0])
    rates = _rates()
    rates["wx"][4] = 0.25  # a second record at t = 3 s with another value
    raw = write_hdf5(tmp_path / "adcs.h5", t=t, rates=rates)
    mapping = mapping_file(tmp_path / "m.toml", HDF5_MAPPING)
    result = ingest_file(raw, __import__("spinsail").load_mapping(mapping), tmp_path / "o.parquet")
    frame, _ = read_telemetry(result.out)
    np.testing.assert_array_equal(frame["t"], [0.0, 1.0, 2.0, 4.0])
    q = pd.read_parquet(result.quarantine)
    assert q["raw_row"].tolist() == [3, 4] and q["reason"].str.startswith("conflicting duplicate").all()


@pytest.mark.parametrize("units, mapping_units, needles", [
    ("rad/s", "deg/s", ["'rad/s' (rad/s)", "mapping as deg/s", 'set [units] wx = "rad/s"']),
    ("m/s", "deg/s", ["'m/s' are not an angular rate", "[scale] wx"]),
])
def test_rates_in_units_other_than_the_mapping_says_exit_2(tmp_path, units, mapping_units, needles):
    raw = write_hdf5(tmp_path / "adcs.h5", units=units)
    mapping = mapping_file(tmp_path / "m.toml", HDF5_MAPPING)
    one_line_error(run_cli("ingest", raw, "--mapping", mapping, "--out", tmp_path / "o.parquet"), *needles)


def test_rates_in_counts_are_taken_when_the_mapping_scales_them(tmp_path):
    raw = write_hdf5(tmp_path / "adcs.h5", units="counts")
    mapping = Mapping(format="hdf5", units=DEG_UNITS, scale={c: 1.0 for c in ("wx", "wy", "wz")},
                      columns={"t": "adcs/time", "wx": "adcs/gx", "wy": "adcs/gy", "wz": "adcs/gz"})
    assert ingest_file(raw, mapping, tmp_path / "o.parquet").rows_kept == N


@pytest.mark.parametrize("time_units, mapping_changes, needle", [
    ("ms", {}, "'ms' are not seconds"),
    ("seconds since 2010-06-09", {"time_format": "counts"}, "[time] format counts"),
    ("seconds since 2010-06-09", {"scale": {"t": 2.0}}, "[scale] t"),
    ("days since 2010-06-09", {}, None),
    ("seconds since 2010-06-09", {"time_format": "iso8601"}, None),
])
def test_time_units_the_mapping_cannot_apply_exit_2(tmp_path, time_units, mapping_changes, needle):
    raw = write_hdf5(tmp_path / "adcs.h5", time_units=time_units)
    mapping = Mapping(format="hdf5", units=DEG_UNITS,
                      columns={"t": "adcs/time", "wx": "adcs/gx", "wy": "adcs/gy", "wz": "adcs/gz"}).replace(
        **mapping_changes)
    if needle is None:
        assert ingest_file(raw, mapping, tmp_path / "o.parquet").rows_kept == N
        return
    with pytest.raises(InputError, match=None) as err:
        ingest_file(raw, mapping, tmp_path / "o.parquet")
    assert needle in str(err.value), err.value


def test_a_model_calendar_is_not_telemetry_time(tmp_path):
    raw = write_netcdf4(tmp_path / "a.nc")
    with h5netcdf.File(raw, "a") as f:
        f.variables["time"].attrs["calendar"] = "360_day"
    mapping = Mapping(format="netcdf", units=DEG_UNITS, columns={"t": "time", "wx": "WX", "wy": "WY", "wz": "WZ"})
    with pytest.raises(InputError, match="calendar '360_day' is a model calendar"):
        ingest_file(raw, mapping, tmp_path / "o.parquet")


@pytest.mark.parametrize("fmt, content, needle", [
    ("hdf5", b"t,wx,wy,wz\n0,0,0,0\n", "cannot be read as HDF5"),
    ("netcdf", b"t,wx,wy,wz\n0,0,0,0\n", "not a NetCDF file"),
    ("netcdf", b"CDF\x05" + bytes(60), "CDF-5"),
    ("cdf", b"t,wx,wy,wz\n0,0,0,0\n", "cannot be read as CDF"),
])
def test_a_file_not_of_its_format_exits_2_naming_the_format(tmp_path, fmt, content, needle):
    (tmp_path / "x.bin").write_bytes(content)
    one_line_error(run_cli("ingest", tmp_path / "x.bin", "--format", fmt, "--out", tmp_path / "o.parquet"),
                   "x.bin", needle)


@pytest.mark.parametrize("fmt, form", [("hdf5", "hdf5"), ("netcdf", "netcdf4"), ("netcdf", "netcdf3"), ("cdf", "cdf")])
def test_a_variable_beyond_the_record_limit_is_refused_before_it_is_read(tmp_path, monkeypatch, fmt, form):
    from spinsail.ingest import arrays

    raw, mapping = _vector_file(tmp_path / "v.bin", fmt, N, 3, form)
    monkeypatch.setattr(arrays, "MAX_ARRAY_RECORDS", N - 1)
    monkeypatch.setattr(arrays, "_values", lambda *args: pytest.fail("a value was read"))
    with pytest.raises(InputError, match=f"{raw.name}: t -> 't': 6 records, more than the 5 .* split the file"):
        ingest_file(raw, mapping, tmp_path / "o.parquet")


def test_a_compressed_cdf_that_would_inflate_beyond_the_limit_is_refused(tmp_path, monkeypatch):
    from spinsail.core import inputs

    from cdflib.cdfwrite import CDF

    epochs = np.full(5000, tt2000([2010, 6, 9, 0, 0, 0, 0, 0, 0])[0])

    cdf = CDF(str(tmp_path / "z.cdf"), cdf_spec={"Compressed": 6}, delete=True)
    cdf.write_var({"Variable": "Epoch", "Data_Type": 33, "Num_Elements": 1, "Rec_Vary": True, "Dim_Sizes": []},
                  var_data=epochs)
    cdf.close()
    size = (tmp_path / "z.cdf").stat().st_size
    assert size < 5000 * 8  # compressed
    monkeypatch.setitem(inputs.INPUT_LIMITS_BYTES, "CDF", size)
    mapping = Mapping(format="cdf", columns={"t": "Epoch", "wx": "a", "wy": "b", "wz": "c"})
    with pytest.raises(InputError, match="a compressed CDF of .* bytes uncompressed, beyond the limit"):
        ingest_file(tmp_path / "z.cdf", mapping, tmp_path / "o.parquet")


@pytest.mark.parametrize("fmt, module, extra", [("hdf5", "h5py", "hdf5"), ("netcdf", "h5netcdf", "netcdf"),
                                                ("cdf", "cdflib", "cdf")])
def test_without_its_extra_a_format_names_the_extra_to_install(tmp_path, monkeypatch, fmt, module, extra):
    raw = {"hdf5": lambda p: write_hdf5(p), "netcdf": lambda p: write_netcdf4(p),
           "cdf": lambda p: write_cdf(p, tt2000([2010, 6, 9, 0, 0, 0, 0, 0, 0]))}[fmt](tmp_path / f"x.{fmt}")  # cdflib's writer names its file .cdf
    for name in [m for m in list(sys.modules) if m == module or m.startswith(module + ".")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, module, None)
    one_line_error(run_cli("ingest", raw, "--format", fmt, "--out", tmp_path / "o.parquet"),
                   f"x.{fmt}", module, f"pip install 'spinsail[{extra}]'")


def test_netcdf_classic_needs_no_extra(tmp_path, monkeypatch):
    raw = write_netcdf3(tmp_path / "a.nc")
    monkeypatch.setitem(sys.modules, "h5netcdf", None)
    mapping = Mapping(format="netcdf", units=DEG_UNITS, columns={"t": "time", "wx": "WX", "wy": "WY", "wz": "WZ"})
    assert ingest_file(raw, mapping, tmp_path / "o.parquet").rows_kept == N


def test_array_formats_name_their_variables_not_indices():
    with pytest.raises(InputError, match="must be variable names"):
        Mapping(format="hdf5", columns={"t": 0, "wx": "a", "wy": "b", "wz": "c"})


@pytest.mark.parametrize("text, unit", [("rad/s", "rad/s"), ("rad s-1", "rad/s"), ("radians per second", "rad/s"),
                                        ("deg/s", "deg/s"), ("degrees/second", "deg/s"), ("deg s^-1", "deg/s"),
                                        ("°/s", "deg/s"), ("rpm", "rpm"), ("rev/min", "rpm"), ("m/s", None),
                                        ("counts", None)])
def test_unit_attributes_spelled_as_cf_and_istp_files_spell_them(text, unit):
    assert rate_unit_of(text) == unit


# ---- references to other files: external links, external storage, virtual datasets ----------------
#
# HDF5 follows them by itself. Each kind, in an HDF5 and in a NetCDF-4 file, is pointed at a named
# pipe (which would block ingest forever), a device and an ordinary file: refused unless the mapping
# allows it, and then only the ordinary file is read. The runs with a pipe go through a separate
# process with a timeout, so that a reader that blocks fails the test instead of hanging it.

REFERENCES = ("link", "storage", "virtual")
TARGETS = ("fifo", "device", "regular")
PLAIN = {c: np.full(N, 0.25) for c in ("wx", "wy")}


def _target(tmp_path: Path, target: str, reference: str) -> str:
    if target == "fifo":
        os.mkfifo(tmp_path / "pipe")
        return str(tmp_path / "pipe")
    if target == "device":
        return "/dev/urandom"
    if reference == "storage":  # raw little-endian float64
        (tmp_path / "other.bin").write_bytes(np.full(N, 7.0, dtype="<f8").tobytes())
        return str(tmp_path / "other.bin")
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["wz"] = np.full(N, 7.0)
    return str(tmp_path / "other.h5")


def _referencing_file(tmp_path: Path, fmt: str, reference: str, target: str) -> Path:
    """A file whose wz (NetCDF-4: wz, or for a link a group beside the variables) is a reference to ``target``."""
    raw = tmp_path / ("r.h5" if fmt == "hdf5" else "r.nc")
    if fmt == "hdf5":
        with h5py.File(raw, "w") as f:
            f["t"] = np.arange(N, dtype=np.float64)
            for c, v in PLAIN.items():
                f[c] = v
    else:
        with h5netcdf.File(raw, "w") as f:
            f.dimensions = {"time": N}
            for c, v in {"t": np.arange(N, dtype=np.float64), **PLAIN}.items():
                f.create_variable(c, ("time",), "f8")[...] = v
            if reference == "link":
                f.create_variable("wz", ("time",), "f8")[...] = np.full(N, 7.0)
    with h5py.File(raw, "a") as f:
        if reference == "link":
            f["wz" if fmt == "hdf5" else "more"] = h5py.ExternalLink(target, "/wz")
            return raw
        if reference == "storage":
            ds = f.create_dataset("wz", shape=(N,), dtype="<f8", external=[(target, 0, 8 * N)])
        else:
            layout = h5py.VirtualLayout(shape=(N,), dtype="f8")
            layout[:] = h5py.VirtualSource(target, "/wz", shape=(N,))
            ds = f.create_virtual_dataset("wz", layout)
        if fmt == "netcdf":
            ds.dims[0].attach_scale(f["time"])
    return raw


def _ingest_in_a_process(tmp_path: Path, raw: Path, mapping: Path):
    try:
        return subprocess.run([sys.executable, "-m", "spinsail", "ingest", str(raw), "--mapping", str(mapping),
                               "--out", str(tmp_path / "o.parquet")], capture_output=True, text=True, timeout=60,
                              cwd=tmp_path, env={**os.environ, "SPINSAIL_LOG_DIR": str(tmp_path)})
    except subprocess.TimeoutExpired:
        pytest.fail(f"ingest of {raw.name} did not return: it blocked on the file its reference names")


@pytest.mark.parametrize("allow", [False, True], ids=["refused", "allowed"])
@pytest.mark.parametrize("target", TARGETS)
@pytest.mark.parametrize("reference", REFERENCES)
@pytest.mark.parametrize("fmt", ["hdf5", "netcdf"])
def test_a_reference_to_another_file_is_refused_or_its_file_checked(tmp_path, fmt, reference, target, allow):
    named = _target(tmp_path, target, reference)
    raw = _referencing_file(tmp_path, fmt, reference, named)
    mapping = mapping_file(tmp_path / "m.toml", f"""
        [file]
        format = "{fmt}"
        allow_external = {str(allow).lower()}
        [columns]
        t = "t"
        wx = "wx"
        wy = "wy"
        wz = "wz"
        """)
    if target == "fifo":
        result = _ingest_in_a_process(tmp_path, raw, mapping)
        code, lines = result.returncode, result.stderr.strip().splitlines()
    else:
        result = run_cli("ingest", raw, "--mapping", mapping, "--out", tmp_path / "o.parquet")
        code, lines = result.exit_code, result.output.strip().splitlines()
    if allow and target == "regular":
        assert code == 0, lines
        np.testing.assert_array_equal(read_telemetry(tmp_path / "o.parquet")[0]["wz"], np.full(N, 7.0))
        return
    assert code == 2 and len(lines) == 1 and lines[0].startswith("spinsail: error:"), lines
    assert raw.name in lines[0], lines[0]
    if allow:
        assert f"names {named}, which is refused" in lines[0] and "not a regular file" in lines[0], lines[0]
    else:
        assert {"link": "external link", "storage": "external file", "virtual": "virtual dataset"}[reference] \
            in lines[0] and "allow_external = true" in lines[0], lines[0]
    assert not (tmp_path / "o.parquet").exists()


def test_a_reference_to_a_missing_file_is_refused_when_allowed(tmp_path):
    raw = _referencing_file(tmp_path, "hdf5", "virtual", str(tmp_path / "gone.h5"))
    mapping = Mapping(format="hdf5", allow_external=True, columns={"t": "t", "wx": "wx", "wy": "wy", "wz": "wz"})
    with pytest.raises(InputError, match="names the file .*gone.h5.*, which is not found"):
        ingest_file(raw, mapping, tmp_path / "o.parquet")


@pytest.mark.parametrize("fmt", ["delimited", "parquet", "cdf", "ccsds-aem"])
def test_allow_external_applies_to_hdf5_and_netcdf_only(fmt):
    with pytest.raises(InputError, match="allow_external applies to formats hdf5 and netcdf only"):
        Mapping(format=fmt, allow_external=True, columns={"t": "t", "wx": "a", "wy": "b", "wz": "c"})


# ---- sizes the file declares, checked before a value is read -------------------------------------

BOMB_RECORDS = 1 << 27


def _declared_only(path: Path, fmt: str, records: int, extra_shape=()) -> Path:
    """A file whose t, wx, wy, wz declare ``records`` records (and ``extra_shape`` more axes) but hold no data."""
    if fmt == "hdf5":
        with h5py.File(path, "w") as f:
            for c in ("t", "wx", "wy", "wz"):
                f.create_dataset(c, shape=(records, *extra_shape), dtype="f8", chunks=(min(records, 1 << 10), *[1] * len(extra_shape)))
    else:
        with h5netcdf.File(path, "w") as f:
            f.dimensions = {"time": records, **{f"k{i}": n for i, n in enumerate(extra_shape)}}
            for c in ("t", "wx", "wy", "wz"):
                f.create_variable(c, ("time", *[f"k{i}" for i in range(len(extra_shape))]), "f8",
                                  chunks=(min(records, 1 << 10), *[1] * len(extra_shape)))
    return path


@pytest.mark.parametrize("fmt", ["hdf5", "netcdf"])
def test_a_small_file_declaring_2_27_records_is_refused_from_its_shape(tmp_path, fmt):
    from spinsail.ingest import arrays

    raw = _declared_only(tmp_path / "bomb.bin", fmt, BOMB_RECORDS)
    assert raw.stat().st_size < 64 * 1024 < BOMB_RECORDS  # nothing is stored: the size is declared only
    assert BOMB_RECORDS > arrays.MAX_ARRAY_RECORDS
    mapping = Mapping(format=fmt, columns={"t": "t", "wx": "wx", "wy": "wy", "wz": "wz"})
    with pytest.raises(InputError, match=f"bomb.bin: t -> 't': {BOMB_RECORDS} records, more than the"):
        ingest_file(raw, mapping, tmp_path / "o.parquet")


@pytest.mark.parametrize("fmt", ["hdf5", "netcdf"])
def test_a_record_of_a_2d_variable_declaring_more_than_the_byte_limit_is_refused(tmp_path, fmt):
    from spinsail.ingest import arrays

    raw = _declared_only(tmp_path / "wide.bin", fmt, 4, extra_shape=(arrays.MAX_ARRAY_BYTES // 8 + 1,))
    mapping = Mapping(format=fmt, columns={"t": "t[0]", "wx": "wx[0]", "wy": "wy[0]", "wz": "wz[0]"})
    with pytest.raises(InputError, match=r"wide.bin: t -> 't\[0\]': one record of shape .* declares"):
        ingest_file(raw, mapping, tmp_path / "o.parquet")


def _vector_file(path: Path, fmt: str, n: int, m: int, form: str = "netcdf4") -> tuple[Path, Mapping]:
    """A file with t and a (n, m) variable w; the mapping takes wx, wy, wz from components 0, 1, 2."""
    w = np.tile(np.arange(m, dtype=np.float64) * 1e-3, (n, 1))
    t = np.arange(n, dtype=np.float64)
    if fmt == "hdf5":
        with h5py.File(path, "w") as f:
            f["t"], f["w"] = t, w
    elif fmt == "cdf":
        from cdflib.cdfwrite import CDF

        path = path.with_suffix(".cdf")  # cdflib's writer names its file .cdf
        cdf = CDF(str(path), cdf_spec={"Compressed": False}, delete=True)
        epochs = tt2000([2010, 6, 9, 0, 0, 0, 0, 0, 0])[0] + np.arange(n, dtype=np.int64) * 10**9
        cdf.write_var({"Variable": "t", "Data_Type": 33, "Num_Elements": 1, "Rec_Vary": True, "Dim_Sizes": []},
                      var_data=epochs)
        cdf.write_var({"Variable": "w", "Data_Type": 45, "Num_Elements": 1, "Rec_Vary": True, "Dim_Sizes": [m]},
                      var_data=w)
        cdf.close()
    elif form == "netcdf4":
        with h5netcdf.File(path, "w") as f:
            f.dimensions = {"time": n, "k": m}
            f.create_variable("t", ("time",), "f8")[...] = t
            f.create_variable("w", ("time", "k"), "f8")[...] = w
    else:
        from scipy.io import netcdf_file

        with netcdf_file(path, "w") as f:
            f.createDimension("time", n)
            f.createDimension("k", m)
            f.createVariable("t", "d", ("time",))[:] = t
            f.createVariable("w", "d", ("time", "k"))[:] = w
    return path, Mapping(format=fmt, columns={"t": "t", "wx": "w[0]", "wy": "w[1]", "wz": "w[2]"})


VECTOR_FILES = [("hdf5", "hdf5"), ("netcdf", "netcdf4"), ("netcdf", "netcdf3"), ("cdf", "cdf")]


@pytest.mark.parametrize("fmt, form", VECTOR_FILES, ids=[f for _, f in VECTOR_FILES])
def test_mapped_values_declaring_more_bytes_than_the_limit_are_refused_naming_the_largest(tmp_path, monkeypatch,
                                                                                         fmt, form):
    from spinsail.ingest import arrays

    raw, mapping = _vector_file(tmp_path / "v.bin", fmt, N, 3, form)
    declared = 4 * N * 8  # t and three components, float64 (TT2000: int64)
    monkeypatch.setattr(arrays, "MAX_ARRAY_BYTES", declared)
    assert ingest_file(raw, mapping, tmp_path / "o.parquet").rows_kept == N
    monkeypatch.setattr(arrays, "MAX_ARRAY_BYTES", declared - 1)
    monkeypatch.setattr(arrays, "_values", lambda *args: pytest.fail("a value was read"))
    with pytest.raises(InputError) as err:
        ingest_file(raw, mapping, tmp_path / "p.parquet")
    message = str(err.value)
    assert message.startswith(f"{raw}: ") and f"declare {declared} bytes" in message, message
    assert f"the largest is t -> 't', {N} records of 8 bytes" in message, message


@pytest.mark.parametrize("fmt, form", VECTOR_FILES[:3], ids=[f for _, f in VECTOR_FILES[:3]])
def test_one_component_of_a_2d_variable_is_read_without_the_others(tmp_path, fmt, form):
    import tracemalloc

    from spinsail.ingest.arrays import read_array_file

    n, m = 20_000, 64
    raw, mapping = _vector_file(tmp_path / "v.bin", fmt, n, m, form)
    tracemalloc.start()
    try:
        table = read_array_file(raw, mapping)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    np.testing.assert_array_equal(table.fields["wz"], np.full(n, 2e-3))
    whole = n * m * 8
    assert peak < whole / 4, (peak, whole)  # the three components read are 3/64 of the variable


def test_a_cdf_variable_is_held_whole_while_read_so_its_whole_size_is_checked(tmp_path, monkeypatch):
    from spinsail.ingest import arrays

    raw, mapping = _vector_file(tmp_path / "v.cdf", "cdf", N, 64)
    monkeypatch.setattr(arrays, "MAX_ARRAY_BYTES", N * 64 * 8 - 1)  # above the components read, below the variable
    with pytest.raises(InputError, match=r"v.cdf: wx -> 'w\[0\]': the variable of shape \(6, 64\), which cdflib "
                                         "reads whole, declares 3072 bytes"):
        ingest_file(raw, mapping, tmp_path / "o.parquet")


def _compressed_cdf(path: Path, records: int = 5000) -> Path:
    from cdflib.cdfwrite import CDF

    cdf = CDF(str(path), cdf_spec={"Compressed": 6}, delete=True)
    epochs = tt2000([2010, 6, 9, 0, 0, 0, 0, 0, 0])[0] + np.arange(records, dtype=np.int64) * 10**9
    cdf.write_var({"Variable": "Epoch", "Data_Type": 33, "Num_Elements": 1, "Rec_Vary": True, "Dim_Sizes": []},
                  var_data=epochs)
    cdf.write_var({"Variable": "omega", "Data_Type": 45, "Num_Elements": 1, "Rec_Vary": True, "Dim_Sizes": [3]},
                  var_data=np.zeros((records, 3)))
    cdf.close()
    return path


CDF_OMEGA = {"t": "Epoch", "wx": "omega[0]", "wy": "omega[1]", "wz": "omega[2]"}


def test_a_compressed_cdf_that_inflates_beyond_the_size_it_declares_is_refused(tmp_path):
    data = bytearray(_compressed_cdf(tmp_path / "z.cdf").read_bytes())
    declared = int.from_bytes(data[28:36], "big")
    mapping = Mapping(format="cdf", columns=CDF_OMEGA)
    assert ingest_file(tmp_path / "z.cdf", mapping, tmp_path / "o.parquet").rows_kept == 5000
    data[28:36] = (declared // 2).to_bytes(8, "big")  # the header now claims half of what the data inflate to
    (tmp_path / "lie.cdf").write_bytes(data)
    with pytest.raises(InputError, match=f"lie.cdf: a compressed CDF that inflates beyond the {declared // 2} bytes"):
        ingest_file(tmp_path / "lie.cdf", mapping, tmp_path / "p.parquet")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from([0, 0, 0, 1, 7, 255]), max_size=80), st.integers(min_value=1, max_value=9))
def test_the_run_length_size_is_what_cdflib_expands_the_code_to(code, block):
    from cdflib.cdfread import CDF as Reader

    from spinsail.ingest.arrays import _rle_size

    data = bytes(code)
    if data.endswith(b"\0") and (len(data) - len(data.rstrip(b"\0"))) % 2:
        data += b"\x03"  # a marker needs its run length: a complete code
    expected = len(Reader._uncompress_rle(None, data))
    total, carry = 0, 0
    for start in range(0, len(data), block):  # in blocks, the state carried across them
        size, carry = _rle_size(data[start:start + block], carry)
        total += size
    assert total == expected


# ---- damaged files: one line naming the file, never a crash --------------------------------------

def _soft_link_loop(tmp_path):
    raw = write_hdf5(tmp_path / "loop.h5")
    with h5py.File(raw, "a") as f:
        del f["adcs/gz"]
        f["adcs/gz"] = h5py.SoftLink("/adcs/again")
        f["adcs/again"] = h5py.SoftLink("/adcs/gz")
    return raw, "hdf5", "a loop of soft links"


def _netcdf4_with_a_soft_link_loop(tmp_path):
    raw = write_netcdf4(tmp_path / "loop.nc")
    with h5py.File(raw, "a") as f:
        f["one"] = h5py.SoftLink("/two")
        f["two"] = h5py.SoftLink("/one")
    return raw, "netcdf", "cannot be read as NetCDF-4"


def _corrupt_chunk(tmp_path):
    raw = tmp_path / "chunk.h5"
    with h5py.File(raw, "w") as f:
        g = f.create_group("adcs")
        g["time"] = np.arange(N, dtype=np.float64)
        for c, v in _rates().items():
            g.create_dataset(f"g{c[1]}", data=v, chunks=(3,), compression="gzip")
        chunk = g["gx"].id.get_chunk_info(1)
    data = bytearray(raw.read_bytes())
    data[chunk.byte_offset:chunk.byte_offset + chunk.size] = b"\xff" * chunk.size
    raw.write_bytes(data)
    return raw, "hdf5", "cannot be read as HDF5"


def _plain_hdf5_as_netcdf(tmp_path):
    return write_hdf5(tmp_path / "plain.nc"), "netcdf", "cannot be read as NetCDF-4"


def _netcdf3_with_a_flipped_type(tmp_path):
    raw = write_netcdf3(tmp_path / "flip.nc")
    data = bytearray(raw.read_bytes())
    at = data.index(b"\x00\x00\x00\x02WX\x00\x00") + 8 + 8  # name, then one dimension id
    at = data.index(b"\x00\x00\x00\x04", at)  # WX's type, NC_INT, after its attributes
    data[at:at + 4] = b"\x00\x00\x00\x63"  # no NetCDF type
    raw.write_bytes(data)
    return raw, "netcdf", "cannot be read as NetCDF classic"


def _netcdf3_declaring_2_27_records(tmp_path):
    from scipy.io import netcdf_file

    raw = tmp_path / "records.nc"
    with netcdf_file(raw, "w") as f:
        f.createDimension("time", None)
        for c in ("time", "WX", "WY", "WZ"):
            f.createVariable(c, "d", ("time",))[:] = np.arange(float(N))
    data = bytearray(raw.read_bytes())
    data[4:8] = BOMB_RECORDS.to_bytes(4, "big")  # numrecs
    raw.write_bytes(data)
    return raw, "netcdf", "cannot be read as NetCDF classic"


def _truncated_compressed_cdf(tmp_path):
    raw = _compressed_cdf(tmp_path / "cut.cdf")
    raw.write_bytes(raw.read_bytes()[: raw.stat().st_size // 2])
    return raw, "cdf", "cannot be read as CDF"


def _compressed_cdf_pointing_past_its_end(tmp_path):
    raw = _compressed_cdf(tmp_path / "far.cdf")
    data = bytearray(raw.read_bytes())
    data[20:28] = (1 << 62).to_bytes(8, "big")  # the offset of its compression parameters
    raw.write_bytes(data)
    return raw, "cdf", "cannot be read as CDF"


DAMAGED = {"hdf5 soft-link loop": _soft_link_loop, "netcdf4 soft-link loop": _netcdf4_with_a_soft_link_loop,
           "hdf5 corrupt chunk": _corrupt_chunk, "plain hdf5 as netcdf4": _plain_hdf5_as_netcdf,
           "netcdf3 flipped type": _netcdf3_with_a_flipped_type,
           "netcdf3 declaring 2^27 records": _netcdf3_declaring_2_27_records,
           "truncated compressed cdf": _truncated_compressed_cdf,
           "compressed cdf pointing past its end": _compressed_cdf_pointing_past_its_end}
DAMAGED_COLUMNS = {"hdf5": {"t": "adcs/time", "wx": "adcs/gx", "wy": "adcs/gy", "wz": "adcs/gz"},
                   "netcdf": {"t": "time", "wx": "WX", "wy": "WY", "wz": "WZ"}, "cdf": CDF_OMEGA}


@pytest.mark.parametrize("case", DAMAGED)
def test_a_damaged_array_file_exits_2_naming_it(tmp_path, case):
    raw, fmt, needle = DAMAGED[case](tmp_path)
    columns = DAMAGED_COLUMNS[fmt] if case != "plain hdf5 as netcdf4" else DAMAGED_COLUMNS["hdf5"]
    mapping = mapping_file(tmp_path / "m.toml", f'[file]\nformat = "{fmt}"\n[columns]\n'
                           + "".join(f'{k} = "{v}"\n' for k, v in columns.items()))
    one_line_error(run_cli("ingest", raw, "--mapping", mapping, "--out", tmp_path / "o.parquet"), raw.name, needle)
    assert not (tmp_path / "o.parquet").exists()


# ---- CF packing that erases or spoils the values ---------------------------------------------------

@pytest.mark.parametrize("attribute, value", [("scale_factor", 0.0), ("scale_factor", math.nan),
                                              ("scale_factor", math.inf), ("add_offset", -math.inf)])
@pytest.mark.parametrize("fmt", ["hdf5", "netcdf4", "netcdf3"])
def test_packing_attributes_that_erase_or_spoil_the_rates_exit_2_naming_them(tmp_path, fmt, attribute, value):
    if fmt == "hdf5":
        raw = write_hdf5(tmp_path / "p.h5")
        with h5py.File(raw, "a") as f:
            f["adcs/gy"].attrs[attribute] = value
        columns = DAMAGED_COLUMNS["hdf5"]
    else:
        if fmt == "netcdf4":
            raw = write_netcdf4(tmp_path / "p.nc")
            with h5netcdf.File(raw, "a") as f:
                f.variables["WY"].attrs[attribute] = value
        else:
            raw = write_netcdf3(tmp_path / "p.nc", wy_attrs={attribute: value})
        columns = {"t": "time", "wx": "WX", "wy": "WY", "wz": "WZ"}
    mapping = Mapping(format="hdf5" if fmt == "hdf5" else "netcdf", units=DEG_UNITS, columns=columns)
    with pytest.raises(InputError) as err:
        ingest_file(raw, mapping, tmp_path / "o.parquet")
    message = str(err.value)
    assert message.startswith(f"{raw}: wy -> ") and f"its attribute {attribute} is" in message, message
    assert not (tmp_path / "o.parquet").exists()


def test_a_cdf_variable_read_in_blocks_of_records_gives_every_record_once(tmp_path, monkeypatch):
    from spinsail.ingest import arrays

    epochs = tt2000(*[[2010, 6, 9, 0, 0, s, 0, 0, 0] for s in range(N)])
    raw = write_cdf(tmp_path / "a.cdf", epochs)
    monkeypatch.setattr(arrays, "_CDF_BLOCK_BYTES", 2 * 3 * 8)  # two records of omega_body a block
    mapping = Mapping(format="cdf", units=DEG_UNITS,
                      columns={"t": "Epoch", "wx": "omega_body[0]", "wy": "omega_body[1]", "wz": "omega_body[2]"})
    frame, _ = read_telemetry(ingest_file(raw, mapping, tmp_path / "o.parquet").out)
    np.testing.assert_array_equal(frame["t"], np.arange(N))
    np.testing.assert_allclose(frame["wx"], _rates()["wx"] * DEG, rtol=1e-15)


@pytest.mark.parametrize("loop", ["virtual dataset of itself", "two files linking each other"])
def test_a_loop_of_references_ends_with_one_line_when_allowed(tmp_path, loop):
    if loop == "virtual dataset of itself":
        raw = _referencing_file(tmp_path, "hdf5", "virtual", ".")
    else:
        raw = _referencing_file(tmp_path, "hdf5", "link", "other.h5")
        with h5py.File(tmp_path / "other.h5", "w") as f:
            f["wz"] = h5py.ExternalLink("r.h5", "/wz")
    mapping = Mapping(format="hdf5", allow_external=True, columns={"t": "t", "wx": "wx", "wy": "wy", "wz": "wz"})
    with pytest.raises(InputError, match="references reach more than 64 files"):
        ingest_file(raw, mapping, tmp_path / "o.parquet")


@pytest.mark.parametrize("fmt", ["hdf5", "netcdf"])
def test_a_chunk_larger_than_the_byte_limit_is_refused_as_hdf5_inflates_it_whole(tmp_path, monkeypatch, fmt):
    from spinsail.ingest import arrays

    raw = _declared_only(tmp_path / "chunky.bin", fmt, 4096, extra_shape=(16,))  # chunks of 1024 x 1 values
    mapping = Mapping(format=fmt, columns={"t": "t[0]", "wx": "wx[0]", "wy": "wy[1]", "wz": "wz[2]"})
    monkeypatch.setattr(arrays, "MAX_ARRAY_BYTES", 1024 * 8 - 1)  # above every record, below a chunk
    with pytest.raises(InputError, match=r"chunky.bin: t -> 't\[0\]': its chunk of shape \(1024, 1\), which HDF5 "
                                         "inflates whole, declares 8192 bytes"):
        ingest_file(raw, mapping, tmp_path / "o.parquet")
