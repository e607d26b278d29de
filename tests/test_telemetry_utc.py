"""Canonical telemetry carries UTC timestamps beside t where its epoch is known, and units astropy reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import spinsail
from spinsail.core.telemetry import make_metadata, read_telemetry, write_telemetry
from spinsail.ingest import Mapping

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def surrogate(tmp_path_factory):
    folder = tmp_path_factory.mktemp("utc")
    mapping = spinsail.load_mapping(ROOT / "data/ikaros/surrogate_deployment.mapping.toml")
    return spinsail.ingest_file(ROOT / "data/ikaros/surrogate_deployment.csv", mapping, folder / "tel.parquet").out


def test_utc_column_is_the_epoch_plus_t(surrogate):
    frame, meta = read_telemetry(surrogate, utc=True)
    assert list(frame.columns[:2]) == ["t", "utc"]
    expected = pd.Timestamp(meta["epoch_utc"]) + pd.to_timedelta(frame["t"], unit="s")
    assert (frame["utc"] == expected).all()
    assert str(pq.read_schema(surrogate).field("utc").type) == "timestamp[ns, tz=UTC]"


def test_spinsail_reader_leaves_utc_out_by_default(surrogate):
    frame, _ = read_telemetry(surrogate)
    assert "utc" not in frame.columns and frame.dtypes.eq(np.float64).all()


def test_no_utc_column_without_an_epoch(tmp_path):
    t = np.arange(100.0)
    frame = pd.DataFrame({"t": t, "wx": np.zeros(100), "wy": np.zeros(100), "wz": np.full(100, 0.25)})
    meta = make_metadata(frame, source="mpm", spacecraft="demo", epoch_utc=None)
    write_telemetry(frame, meta, tmp_path / "mpm.parquet")
    assert "utc" not in pq.read_schema(tmp_path / "mpm.parquet").names
    assert read_telemetry(tmp_path / "mpm.parquet")[0].equals(frame)


def test_astropy_reads_the_units_of_canonical_telemetry(surrogate):
    import astropy.units as u
    from astropy.table import QTable

    table = QTable.read(surrogate)
    assert table["t"].unit == u.s
    for axis in ("wx", "wy", "wz"):
        assert table[axis].unit == u.rad / u.s
    assert str(table["utc"][0]).startswith("2010-06-09T06:00:00")


def test_utc_counts_the_leap_seconds_since_the_epoch():
    from spinsail.ingest.timescales import utc_stamps

    # 2016-12-31 ended with a leap second: 2 s of elapsed time from 23:59:59 reach 00:00:00 only.
    stamps = utc_stamps(np.array([0.0, 1.0, 2.0]), "2016-12-31T23:59:59Z")
    assert [str(s) for s in stamps] == ["2016-12-31 23:59:59+00:00", "2017-01-01 00:00:00+00:00",
                                        "2017-01-01 00:00:00+00:00"]
    assert str(utc_stamps(np.array([0.5]), "2016-12-31T23:59:60Z")[0]) == "2017-01-01 00:00:00.500000+00:00"


# ---- instants a nanosecond timestamp cannot hold --------------------------------------------------
#
# Every place where ingest turns a file's times into UTC instants, given times past 2262 (or an
# epoch near it): the ingest is refused naming the file and the row or record, never written with a
# utc column wrapped around int64 to 1677. The same input with times in range is ingested, so that
# each case fails for its times, not for something else.

LATE_EPOCH = "2262-04-09T00:00:00Z"  # a day before the end of the range: rows two days on are beyond it


def _csv(tmp_path, late, *options):
    raw = tmp_path / "t.csv"
    raw.write_text("t,wx,wy,wz\n0,0,0,0.2\n1,0,0,0.2\n200000,0,0,0.2\n")
    return raw, ["--epoch-utc", LATE_EPOCH if late else "2010-06-09T00:00:00Z", *options]


def _iso_text(tmp_path, late):
    raw = tmp_path / "iso.csv"
    raw.write_text(f"t,wx,wy,wz\n2010-06-09T00:00:00Z,0,0,0.2\n{3000 if late else 2010}-06-09T00:00:01Z,0,0,0.2\n")
    return raw, ["--time-format", "iso8601"]


def _index(tmp_path, late):
    raw = tmp_path / "i.csv"
    raw.write_text("wx,wy,wz\n0,0,0.2\n0,0,0.2\n0,0,0.2\n")
    return raw, ["--time-format", "index", "--sample-period-s", "100000",
                 "--epoch-utc", LATE_EPOCH if late else "2010-06-09T00:00:00Z"]


def _parquet_timestamps(tmp_path, late):
    import datetime

    import pyarrow as pa

    year = 3000 if late else 2010
    stamps = pa.array([datetime.datetime(2010, 1, 1), datetime.datetime(year, 1, 1, 0, 0, 1)],
                      pa.timestamp("us", tz="UTC"))
    pq.write_table(pa.table({"t": stamps, "wx": [0.0, 0.0], "wy": [0.0, 0.0], "wz": [0.2, 0.2]}), tmp_path / "t.parquet")
    return tmp_path / "t.parquet", ["--format", "parquet", "--time-format", "iso8601"]


def _cf(tmp_path, late, kind):
    t = np.array([0.0, 1.0, 2e5 if late else 2.0])  # days since 1970: 2e5 days is in the year 2517
    units = "days since 1970-01-01"
    raw = tmp_path / ("t.h5" if kind == "hdf5" else "t.nc")
    if kind == "hdf5":
        import h5py

        with h5py.File(raw, "w") as f:
            f["t"] = t
            f["t"].attrs["units"] = units
            for c in ("wx", "wy", "wz"):
                f[c] = np.zeros(3)
    elif kind == "netcdf4":
        import h5netcdf

        with h5netcdf.File(raw, "w") as f:
            f.dimensions = {"time": 3}
            for c, v in (("t", t), ("wx", np.zeros(3)), ("wy", np.zeros(3)), ("wz", np.zeros(3))):
                f.create_variable(c, ("time",), "f8")[...] = v
            f.variables["t"].attrs["units"] = units
    else:
        from scipy.io import netcdf_file

        with netcdf_file(raw, "w") as f:
            f.createDimension("time", 3)
            for c, v in (("t", t), ("wx", np.zeros(3)), ("wy", np.zeros(3)), ("wz", np.zeros(3))):
                f.createVariable(c, "d", ("time",))[:] = v
            f.variables["t"].units = units
    return raw, ["--format", "hdf5" if kind == "hdf5" else "netcdf"]


def _cdf(tmp_path, late, epoch_type):
    import cdflib
    from cdflib.cdfwrite import CDF

    if epoch_type == 33:  # TT2000 near the int64 limit (the fill value is its minimum)
        last = np.iinfo(np.int64).max - 10 if late else 10**9
        epochs = np.array([0, 10**9 // 2, last], dtype=np.int64)
    else:  # CDF_EPOCH, ms since year 0
        epochs = np.asarray(cdflib.cdfepoch.compute_epoch([[2010, 6, 9, 0, 0, 0, 0], [2010, 6, 9, 0, 0, 1, 0],
                                                           [3000 if late else 2010, 6, 9, 0, 0, 2, 0]]))
    cdf = CDF(str(tmp_path / "t.cdf"), cdf_spec={"Compressed": False}, delete=True)
    cdf.write_var({"Variable": "t", "Data_Type": epoch_type, "Num_Elements": 1, "Rec_Vary": True, "Dim_Sizes": []},
                  var_data=epochs)
    cdf.write_var({"Variable": "w", "Data_Type": 45, "Num_Elements": 1, "Rec_Vary": True, "Dim_Sizes": [3]},
                  var_data=np.zeros((3, 3)))
    cdf.close()
    mapping = tmp_path / "m.toml"
    mapping.write_text('[file]\nformat = "cdf"\n[columns]\nt = "t"\nwx = "w[0]"\nwy = "w[1]"\nwz = "w[2]"\n')
    return tmp_path / "t.cdf", ["--mapping", mapping]


def _aem(tmp_path, late):
    day = "2262-04-11" if late else "2010-06-09"  # the last day datetime64[ns] holds: beyond the range's margin
    lines = ["CCSDS_AEM_VERS = 2.0", "CREATION_DATE = 2026-12-15T00:00:00", "ORIGINATOR = T", "META_START",
             "OBJECT_NAME = T", "OBJECT_ID = 2010-020D", "REF_FRAME_A = EME2000", "REF_FRAME_B = SC_BODY_1",
             "TIME_SYSTEM = GPS", f"START_TIME = {day}T00:00:00", f"STOP_TIME = {day}T00:00:03",
             "ATTITUDE_TYPE = QUATERNION/ANGVEL", "ANGVEL_FRAME = SC_BODY_1", "META_STOP", "DATA_START",
             *[f"{day}T00:00:0{i} 0 0 0 1 0.1 0.2 14.9" for i in range(4)], "DATA_STOP", ""]
    (tmp_path / "t.aem").write_text("\n".join(lines))
    return tmp_path / "t.aem", ["--format", "ccsds-aem"]


OUT_OF_RANGE = {
    "csv seconds + epoch_utc": (_csv, ["row 4, column t"]),
    "index time + epoch_utc": (_index, ["row 4, column t"]),
    "csv ISO 8601 tags": (_iso_text, ["row 3, column t", "'3000-06-09T00:00:01Z'"]),
    "parquet timestamp[us]": (_parquet_timestamps, ["row 1, column 't'"]),
    "hdf5 CF units": (lambda p, late: _cf(p, late, "hdf5"), ["record 2", "days since 1970-01-01"]),
    "netcdf4 CF units": (lambda p, late: _cf(p, late, "netcdf4"), ["record 2", "days since 1970-01-01"]),
    "netcdf3 CF units": (lambda p, late: _cf(p, late, "netcdf3"), ["record 2", "days since 1970-01-01"]),
    "cdf TT2000": (lambda p, late: _cdf(p, late, 33), ["record 2", "CDF_TIME_TT2000"]),
    "cdf CDF_EPOCH": (lambda p, late: _cdf(p, late, 31), ["record 2", "CDF_EPOCH"]),
    "aem GPS": (_aem, ["START_TIME '2262-04-11T00:00:00'"]),
}


@pytest.mark.parametrize("case", OUT_OF_RANGE)
def test_times_beyond_what_a_timestamp_holds_are_refused_naming_the_row(tmp_path, case):
    from click.testing import CliRunner

    from spinsail.pipeline.cli import main

    build, needles = OUT_OF_RANGE[case]
    for late in (False, True):
        raw, options = build(tmp_path, late)
        out = tmp_path / f"o{int(late)}.parquet"
        result = CliRunner().invoke(main, ["ingest", str(raw), "--out", str(out), *map(str, options)])
        if not late:
            assert result.exit_code == 0, result.output
            continue
        lines = result.output.strip().splitlines()
        assert result.exit_code == 2 and len(lines) == 1 and lines[0].startswith("spinsail: error:"), result.output
        for needle in (raw.name, "outside 1677-09-22 to 2262-04-10", *needles):
            assert needle in lines[0], lines[0]
        assert not out.exists()


def test_utc_stamps_refuse_an_instant_past_the_range_rather_than_wrap():
    from spinsail.ingest.timescales import utc_stamps

    assert str(utc_stamps(np.array([0.0]), LATE_EPOCH)[0]).startswith("2262-04-09")
    with pytest.raises(ValueError, match="outside 1677-09-22 to 2262-04-10"):
        utc_stamps(np.array([0.0, 3 * 86400.0]), LATE_EPOCH)


@pytest.mark.parametrize("epoch", ["1600-01-01T00:00:00Z", "2262-04-11T00:00:00Z", "3000-01-01T00:00:00Z"])
def test_an_epoch_utc_beyond_the_range_is_refused_as_such(epoch):
    with pytest.raises(spinsail.InputError, match=f"epoch_utc '{epoch}' is outside 1677-09-22 to 2262-04-10"):
        Mapping(epoch_utc=epoch)
