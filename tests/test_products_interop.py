"""spinsail's Parquet products read back by DuckDB and polars: the same numbers and the same units."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd
import polars as pl
import pytest
from click.testing import CliRunner

from spinsail.ingest import read_telemetry
from spinsail.pipeline.analysis.chain import read_spectrum, read_window
from spinsail.pipeline.campaign import sweep
from spinsail.pipeline.cli import main


def run_cli(*args):
    r = CliRunner().invoke(main, [str(a) for a in args])
    assert r.exit_code == 0, r.output
    return r


@pytest.fixture(scope="module")
def products(tmp_path_factory) -> dict[str, Path]:
    """Canonical telemetry, a window and a spectrum made by the CLI from a programmed signal."""
    folder = tmp_path_factory.mktemp("products")
    t = np.arange(2400) * 0.5
    wx = 0.01 * np.sin(2 * np.pi * 0.11 * t)
    wy = 0.004 * np.cos(2 * np.pi * 0.11 * t)
    raw = folder / "g.csv"
    raw.write_text("t,wx,wy,wz\n" + "".join(f"{a!r},{b!r},{c!r},0.26\n" for a, b, c in zip(t.tolist(), wx.tolist(), wy.tolist())))
    run_cli("ingest", raw, "--out", folder / "tel.parquet")
    run_cli("window", folder / "tel.parquet", "--start-s", 100, "--duration-s", 1000, "--out", folder / "win.parquet")
    run_cli("spectrum", folder / "win.parquet", "--out", folder / "spec.parquet")
    return {"telemetry": folder / "tel.parquet", "window": folder / "win.parquet", "spectrum": folder / "spec.parquet"}


def _duckdb_frame(path: Path) -> pd.DataFrame:
    return duckdb.sql(f"SELECT * FROM read_parquet('{path}')").df()


def _duckdb_meta(path: Path) -> dict:
    rows = duckdb.sql(f"SELECT key, value FROM parquet_kv_metadata('{path}')").fetchall()
    return json.loads({bytes(k): bytes(v) for k, v in rows}[b"spinsail"])


def _polars_meta(path: Path) -> dict:
    return json.loads(pl.read_parquet_metadata(path)["spinsail"])


def _assert_same(expected: pd.DataFrame, got: pd.DataFrame) -> None:
    assert list(got.columns) == list(expected.columns)
    for c in expected.columns:
        np.testing.assert_array_equal(np.asarray(got[c]), expected[c].to_numpy())


def test_canonical_telemetry_reads_the_same_in_duckdb_and_polars(products):
    frame, meta = read_telemetry(products["telemetry"])
    _assert_same(frame, _duckdb_frame(products["telemetry"]))
    _assert_same(frame, pl.read_parquet(products["telemetry"]).to_pandas())
    for other in (_duckdb_meta(products["telemetry"]), _polars_meta(products["telemetry"])):
        assert other["columns"] == meta["columns"] == {"t": "s", "wx": "rad/s", "wy": "rad/s", "wz": "rad/s"}
        assert other["rows_kept"] == len(frame)


@pytest.mark.parametrize("product, reader", [("window", read_window), ("spectrum", read_spectrum)])
def test_window_and_spectrum_read_the_same_in_duckdb_and_polars(products, product, reader):
    frame, meta = reader(products[product])
    _assert_same(frame, _duckdb_frame(products[product]))
    _assert_same(frame, pl.read_parquet(products[product]).to_pandas())
    for other in (_duckdb_meta(products[product]), _polars_meta(products[product])):
        assert other["columns"] == meta["columns"]
        assert other["product"] == product
    if product == "spectrum":
        assert meta["columns"]["f_hz"] == "Hz" and meta["columns"]["amp_wx"] == "rad/s"
        # The same peak found through SQL as through spinsail: the programmed 0.11 Hz.
        top = duckdb.sql(f"SELECT f_hz FROM read_parquet('{products[product]}') ORDER BY amp_wx DESC LIMIT 1").fetchall()[0]
        assert top[0] == frame["f_hz"].to_numpy()[np.argmax(frame["amp_wx"].to_numpy())]
        assert abs(top[0] - 0.11) < meta["resolution_hz"]


def test_sweep_hive_partitions_read_the_same_in_duckdb_and_polars(tmp_path):
    # Two runs laid out as `spinsail sweep` lays them, by the sweep module's own writer.
    runs = {}
    for k, radius in enumerate((1.6, 2.0)):
        rid = hashlib.sha256(f"run{k}".encode()).hexdigest()[: sweep.RUN_ID_LENGTH]
        t = np.arange(50) * 0.1
        frame = pd.DataFrame({"t": t, "wx": np.sin(t + k), "wy": np.cos(t), "wz": np.full(50, 0.2 + k)})
        units = {"t": "s", "wx": "rad/s", "wy": "rad/s", "wz": "rad/s", "sail.attachment_radius_m": "m"}
        sweep._write_table(frame, {"sail.attachment_radius_m": radius}, units,
                           sweep.partition_path(tmp_path, "runs", rid))
        runs[rid] = frame.assign(**{"sail.attachment_radius_m": radius})
    pattern = f"{tmp_path}/runs/*/part.parquet"
    # run_id is a hex hash: declared a string, or a reader might take an all-digit one for a number.
    got_duck = duckdb.sql(f"SELECT * FROM read_parquet('{pattern}', hive_partitioning = true, "
                          "hive_types = {'run_id': VARCHAR}) ORDER BY run_id, t").df()
    got_polars = pl.read_parquet(pattern, hive_partitioning=True, hive_schema={"run_id": pl.String}).to_pandas()
    got_polars = got_polars.sort_values(["run_id", "t"], kind="stable").reset_index(drop=True)
    expected = pd.concat([f.assign(run_id=rid) for rid, f in sorted(runs.items())], ignore_index=True)
    for got in (got_duck, got_polars):
        assert set(got.columns) == set(expected.columns)
        for c in expected.columns:
            np.testing.assert_array_equal(np.asarray(got[c]), expected[c].to_numpy())
    for rid in runs:
        part = sweep.partition_path(tmp_path, "runs", rid)
        assert _duckdb_meta(part)["columns"] == _polars_meta(part)["columns"]
        assert _polars_meta(part)["columns"]["wx"] == "rad/s"
        assert _polars_meta(part)["columns"]["sail.attachment_radius_m"] == "m"


@pytest.mark.parametrize("product", ["telemetry", "window", "spectrum"])
def test_astropy_reads_every_unit_spinsail_records(products, product):
    import astropy.units as u
    from astropy.table import QTable

    from spinsail.core.astropy_meta import astropy_unit
    from spinsail.core.products import read_metadata

    units = read_metadata(products[product], product, "")["columns"]
    table = QTable.read(products[product])
    assert sorted(table.colnames) == sorted(units)
    for name, unit in units.items():
        as_unit = astropy_unit(unit)
        got = getattr(table[name], "unit", None)
        assert (got == u.Unit(as_unit)) if as_unit else got in (None, u.dimensionless_unscaled), (name, unit, got)


def test_astropy_reads_utc_as_a_time_and_mpm_diagnostics_with_their_units(tmp_path):
    import astropy.units as u
    from astropy.table import QTable
    from astropy.time import Time

    from spinsail.core.products import write_parquet
    from spinsail.core.telemetry import make_metadata, write_telemetry
    from spinsail.sim.mpm.stage import DIAGNOSTICS_COLUMNS

    t = np.arange(5.0)
    utc = (pd.Timestamp("2020-01-01T00:00:00Z") + pd.to_timedelta(t, unit="s")).astype("datetime64[ns, UTC]")
    frame = pd.DataFrame({"t": t, "utc": utc, "wx": t, "wy": t, "wz": t})
    write_telemetry(frame, make_metadata(frame, source="flight", spacecraft="x", epoch_utc="2020-01-01T00:00:00Z"),
                    tmp_path / "tel.parquet")
    table = QTable.read(tmp_path / "tel.parquet")
    assert isinstance(table["utc"], Time) and table["utc"].scale == "utc"
    np.testing.assert_allclose((table["utc"] - Time("2020-01-01T00:00:00", scale="utc")).to_value(u.s), t, atol=1e-9)
    diag = pd.DataFrame({name: np.zeros(2) for name in DIAGNOSTICS_COLUMNS})
    write_parquet(diag, {"product": "mpm diagnostics"}, tmp_path / "d.parquet", DIAGNOSTICS_COLUMNS)
    assert QTable.read(tmp_path / "d.parquet")["t"].unit == u.s


def test_every_unit_of_the_product_schemas_is_one_astropy_reads():
    from spinsail.core import schemas
    from spinsail.core.astropy_meta import astropy_unit
    from spinsail.pipeline.campaign.ensemble_table import ENSEMBLE_COLUMNS
    from spinsail.pipeline.compare.verdict import VERDICT_COLUMNS
    from spinsail.sim.mpm.stage import DIAGNOSTICS_UNITS

    units = {*schemas.TELEMETRY_UNITS.values(), *(u for _, u in schemas.WINDOW_COLUMNS.values()),
             *(u for m in ("fft", "welch") for _, u in schemas.spectrum_columns(m).values()),
             *schemas.peak_units("amplitude", True, True).values(), *schemas.peak_units("psd", True).values(),
             *schemas.MATCH_COLUMNS.values(), *DIAGNOSTICS_UNITS.values(),
             *(v if isinstance(v, str) else v[-1] for v in ENSEMBLE_COLUMNS.values()),
             *(v if isinstance(v, str) else v[-1] for v in VERDICT_COLUMNS.values())}
    for unit in sorted(units):
        astropy_unit(unit)  # raises on a unit astropy would not read
    assert astropy_unit("(rad/s)^2/Hz") == "rad2 / (Hz s2)" and astropy_unit("Hz (1 sigma)") == "Hz"
    assert astropy_unit("1 (damping ratio)") is None and astropy_unit("f/f_spin") is None
