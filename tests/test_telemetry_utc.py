"""Canonical telemetry carries UTC timestamps beside t where its epoch is known, and units astropy reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import spinsail
from spinsail.core.telemetry import make_metadata, read_telemetry, write_telemetry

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
