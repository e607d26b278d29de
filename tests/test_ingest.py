"""The ingest stage: every reader, every unit, every bad input, and lossless accounting."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.feather as feather
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spinsail.ingest import InputError, Mapping, ingest_file, load_mapping, quarantine_path, read_telemetry
from spinsail.core.atomic import atomic_path
from spinsail.core.telemetry import make_metadata, write_telemetry
from spinsail.pipeline.cli import main

DEG = math.pi / 180.0


def run_cli(*args: str):
    return CliRunner().invoke(main, [str(a) for a in args])


def write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text).lstrip("\n"), encoding="utf-8")
    return path


# ---- readers and units --------------------------------------------------------------------


def test_comma_csv_with_header_in_deg_per_s(tmp_path):
    raw = write(tmp_path / "g.csv", """
        time,gx,gy,gz
        0,1.0,2.0,15.0
        1,-1.0,0.5,15.0
        2,0.0,0.0,15.0
    """)
    r = run_cli("ingest", raw, "--col", "t=time", "--col", "wx=gx", "--col", "wy=gy", "--col", "wz=gz",
                "--rate-unit", "deg/s", "--out", tmp_path / "g.parquet")
    assert r.exit_code == 0, r.output
    frame, meta = read_telemetry(tmp_path / "g.parquet")
    np.testing.assert_array_equal(frame["t"], [0.0, 1.0, 2.0])
    np.testing.assert_allclose(frame["wx"], np.array([1.0, -1.0, 0.0]) * DEG, rtol=0, atol=0)
    np.testing.assert_allclose(frame["wz"], 15.0 * DEG)
    assert meta["columns"] == {"t": "s", "wx": "rad/s", "wy": "rad/s", "wz": "rad/s"}
    assert meta["rows_read"] == 3 and meta["rows_kept"] == 3 and meta["rows_quarantined"] == 0


def test_rpm_spin_axis_converted_to_rad_per_s(tmp_path):
    raw = write(tmp_path / "g.tsv", "t\twx\twy\twz\n0\t0\t0\t2.5\n1\t0\t0\t2.5\n")
    r = run_cli("ingest", raw, "--delimiter", "tab", "--unit", "wz=rpm", "--out", tmp_path / "o.parquet")
    assert r.exit_code == 0, r.output
    frame, _ = read_telemetry(tmp_path / "o.parquet")
    # 2.5 rpm = 2.5 * 2 pi / 60 rad/s
    np.testing.assert_allclose(frame["wz"], 2.5 * 2 * math.pi / 60)
    np.testing.assert_array_equal(frame["wx"], 0.0)


def test_whitespace_without_header_by_index(tmp_path):
    raw = write(tmp_path / "g.txt", "0.0   0.1  0.2   0.3\n1.0 0.1\t0.2 0.3\n")
    r = run_cli("ingest", raw, "--delimiter", "whitespace", "--no-header",
                "--col", "t=0", "--col", "wx=1", "--col", "wy=2", "--col", "wz=3", "--out", tmp_path / "o.parquet")
    assert r.exit_code == 0, r.output
    frame, _ = read_telemetry(tmp_path / "o.parquet")
    np.testing.assert_array_equal(frame.to_numpy(), [[0.0, 0.1, 0.2, 0.3], [1.0, 0.1, 0.2, 0.3]])


def test_iso8601_time_tags_relative_to_epoch(tmp_path):
    raw = write(tmp_path / "g.csv", """
        utc,wx,wy,wz
        2010-06-09T00:00:00Z,0,0,0.26
        2010-06-09T00:00:01.5Z,0,0,0.26
        2010-06-09T00:00:03Z,0,0,0.26
    """)
    mapping = Mapping(columns={"t": "utc", "wx": "wx", "wy": "wy", "wz": "wz"}, time_format="iso8601",
                      epoch_utc="2010-06-08T23:59:00Z")
    ingest_file(raw, mapping, tmp_path / "o.parquet")
    frame, meta = read_telemetry(tmp_path / "o.parquet")
    np.testing.assert_array_equal(frame["t"], [60.0, 61.5, 63.0])
    assert meta["epoch_utc"] == "2010-06-08T23:59:00Z"


def test_iso8601_default_epoch_is_first_sample_and_naive_tags_are_utc(tmp_path):
    # Naive and offset tags take the row-level path; both mean UTC instants.
    raw = write(tmp_path / "g.csv", """
        utc,wx,wy,wz
        2010-06-09T01:00:02+01:00,0,0,0.26
        2010-06-09T00:00:00,0,0,0.26
        2010-06-09T00:00:01Z,0,0,0.26
    """)
    mapping = Mapping(columns={"t": "utc", "wx": "wx", "wy": "wy", "wz": "wz"}, time_format="iso8601")
    ingest_file(raw, mapping, tmp_path / "o.parquet")
    frame, meta = read_telemetry(tmp_path / "o.parquet")
    np.testing.assert_array_equal(frame["t"], [0.0, 1.0, 2.0])
    assert meta["epoch_utc"] == "2010-06-09T00:00:00Z"


def test_spacecraft_clock_counts_with_scale_and_epoch(tmp_path):
    raw = write(tmp_path / "g.csv", "ti,wx,wy,wz\n1000,0,0,0.1\n1032,0,0,0.1\n1064,0,0,0.1\n")
    mapping_file = write(tmp_path / "m.toml", """
        [columns]
        t = "ti"
        wx = "wx"
        wy = "wy"
        wz = "wz"
        [time]
        format = "counts"
        scale_s = 0.03125
        offset_counts = 1000
        epoch_utc = "2010-06-09T00:00:00Z"
    """)
    r = run_cli("ingest", raw, "--mapping", mapping_file, "--out", tmp_path / "o.parquet")
    assert r.exit_code == 0, r.output
    frame, meta = read_telemetry(tmp_path / "o.parquet")
    np.testing.assert_array_equal(frame["t"], [0.0, 1.0, 2.0])
    assert meta["epoch_utc"] == "2010-06-09T00:00:00Z"


def test_toml_mapping_with_comment_lines_and_extra_channel(tmp_path):
    raw = write(tmp_path / "g.csv", """
        # downlink export, surrogate
        met,a,b,c,thr
        0,1,2,3,0
        # a comment in the middle
        1,1,2,3,1
    """)
    mapping_file = write(tmp_path / "m.toml", """
        [file]
        comment = "#"
        [columns]
        t = "met"
        wx = "a"
        wy = "b"
        wz = "c"
        [units]
        wx = "deg/s"
        wy = "deg/s"
        wz = "deg/s"
        [dataset]
        source = "surrogate"
        spacecraft = "IKAROS"
        [extra.thruster_flag]
        column = "thr"
        unit = "1"
    """)
    mapping = load_mapping(mapping_file)
    result = ingest_file(raw, mapping, tmp_path / "o.parquet")
    frame, meta = read_telemetry(tmp_path / "o.parquet")
    assert list(frame.columns) == ["t", "wx", "wy", "wz", "thruster_flag"]
    np.testing.assert_array_equal(frame["thruster_flag"], [0.0, 1.0])
    assert meta["source"] == "surrogate" and meta["columns"]["thruster_flag"] == "1"
    assert result.rows_read == 2  # comment lines are not records


def test_fast_and_row_level_parsers_agree(tmp_path):
    rng = np.random.default_rng(1)
    t = np.arange(500, dtype=float)
    w = rng.normal(size=(500, 3))
    body = "".join(f"{a!r},{b!r},{c!r},{d!r}\n" for a, (b, c, d) in zip(t.tolist(), w.tolist()))
    clean = write(tmp_path / "clean.csv", "t,wx,wy,wz\n" + body)
    # A blank line forces the row-level parser; the data are the same.
    careful = write(tmp_path / "careful.csv", "t,wx,wy,wz\n\n" + body)
    ingest_file(clean, Mapping(), tmp_path / "a.parquet")
    ingest_file(careful, Mapping(), tmp_path / "b.parquet")
    a, _ = read_telemetry(tmp_path / "a.parquet")
    b, _ = read_telemetry(tmp_path / "b.parquet")
    pd.testing.assert_frame_equal(a, b)
    np.testing.assert_array_equal(a[["wx", "wy", "wz"]].to_numpy(), w)


def _ccsds_definition_toml() -> str:
    return """
        [file]
        format = "ccsds"
        [columns]
        t = "clock"
        wx = "gx"
        wy = "gy"
        wz = "gz"
        [time]
        format = "counts"
        scale_s = 0.5
        [units]
        wx = "deg/s"
        wy = "deg/s"
        wz = "deg/s"
        [scale]
        wx = 0.001
        wy = 0.001
        wz = 0.001
        [[ccsds.fields]]
        name = "clock"
        data_type = "uint"
        bit_length = 32
        [[ccsds.fields]]
        name = "gx"
        data_type = "int"
        bit_length = 16
        [[ccsds.fields]]
        name = "gy"
        data_type = "int"
        bit_length = 16
        [[ccsds.fields]]
        name = "gz"
        data_type = "int"
        bit_length = 16
    """


def _write_packets(path: Path, n: int) -> dict[str, np.ndarray]:
    import ccsdspy

    data = {
        "clock": np.arange(n, dtype=np.uint32) * 2,
        "gx": np.arange(n, dtype=np.int16) - 5,
        "gy": np.full(n, 250, dtype=np.int16),
        "gz": np.full(n, 15000, dtype=np.int16),
    }
    definition = ccsdspy.FixedLength([
        ccsdspy.PacketField(name="clock", data_type="uint", bit_length=32),
        ccsdspy.PacketField(name="gx", data_type="int", bit_length=16),
        ccsdspy.PacketField(name="gy", data_type="int", bit_length=16),
        ccsdspy.PacketField(name="gz", data_type="int", bit_length=16),
    ])
    definition.to_file(str(path), pkt_type=0, apid=100, sec_header_flag=0, seq_flag=3, data=data)
    return data


def test_ccsds_fixed_length_packets_decoded_by_ccsdspy(tmp_path):
    data = _write_packets(tmp_path / "gyro.bin", 10)
    mapping_file = write(tmp_path / "m.toml", _ccsds_definition_toml())
    r = run_cli("ingest", tmp_path / "gyro.bin", "--mapping", mapping_file, "--out", tmp_path / "o.parquet")
    assert r.exit_code == 0, r.output
    frame, _ = read_telemetry(tmp_path / "o.parquet")
    np.testing.assert_array_equal(frame["t"], data["clock"] * 0.5)
    np.testing.assert_allclose(frame["wx"], data["gx"] * 0.001 * DEG, rtol=1e-15)
    np.testing.assert_allclose(frame["wz"], 15.0 * DEG, rtol=1e-15)


def test_ccsds_truncated_file_is_rejected_with_packet_arithmetic(tmp_path):
    _write_packets(tmp_path / "gyro.bin", 10)
    blob = (tmp_path / "gyro.bin").read_bytes()
    (tmp_path / "gyro.bin").write_bytes(blob[:-3])
    mapping_file = write(tmp_path / "m.toml", _ccsds_definition_toml())
    r = run_cli("ingest", tmp_path / "gyro.bin", "--mapping", mapping_file, "--out", tmp_path / "o.parquet")
    assert r.exit_code == 2
    assert "not a whole number of 16-byte packets" in r.output
    assert not (tmp_path / "o.parquet").exists()


@pytest.mark.parametrize("fmt", ["parquet", "arrow"])
def test_columnar_input_with_mapping(tmp_path, fmt):
    table = pa.table({"time_s": [0.0, 1.0, 2.0], "x": [0.1, 0.2, 0.3], "y": [0.0, 0.0, 0.0],
                      "z": np.array([25, 25, 25], dtype=np.int32)})
    path = tmp_path / f"in.{fmt}"
    pq.write_table(table, path) if fmt == "parquet" else feather.write_feather(table, path)
    mapping = Mapping(format=fmt, columns={"t": "time_s", "wx": "x", "wy": "y", "wz": "z"},
                      units={"wx": "rad/s", "wy": "rad/s", "wz": "rpm"})
    ingest_file(path, mapping, tmp_path / "o.parquet")
    frame, _ = read_telemetry(tmp_path / "o.parquet")
    np.testing.assert_array_equal(frame["wx"], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(frame["wz"], 25 * 2 * math.pi / 60)


# ---- cleaning --------------------------------------------------------------------------


def test_every_rejection_reason_is_quarantined_and_counts_balance(tmp_path):
    raw = write(tmp_path / "g.csv", """
        t,wx,wy,wz
        3,0.1,0.2,0.3
        0,0.1,0.2,0.3
        1,abc,0.2,0.3
        2,nan,0.2,0.3
        4,50,0.2,0.3
        5,0.1,0.2
        6,0.1,0.2,0.3
        6,0.1,0.2,0.3
        7,0.1,0.2,0.3
        7,0.1,0.2,0.4
    """)
    result = ingest_file(raw, Mapping(), tmp_path / "o.parquet")
    frame, meta = read_telemetry(tmp_path / "o.parquet")
    np.testing.assert_array_equal(frame["t"], [0.0, 3.0, 6.0])  # sorted, exact duplicate kept once
    q = pd.read_parquet(quarantine_path(tmp_path / "o.parquet"))
    reasons = dict(zip(q["raw_row"], q["reason"]))
    assert "not a number" in reasons[4]
    assert "non-finite wx" in reasons[5]
    assert "beyond the physical limit" in reasons[6]
    assert "has 3 fields" in reasons[7]
    assert "conflicting duplicate" in reasons[10] and "conflicting duplicate" in reasons[11]
    assert q.loc[q["raw_row"] == 4, "raw_text"].iloc[0] == "1,abc,0.2,0.3"
    assert (meta["rows_read"], meta["rows_kept"], meta["rows_quarantined"], meta["duplicates_dropped"]) == (10, 3, 6, 1)
    assert result.rows_kept + result.rows_quarantined + result.duplicates_dropped == result.rows_read


def test_rate_limit_is_configurable(tmp_path):
    raw = write(tmp_path / "g.csv", "t,wx,wy,wz\n0,0.5,0,0\n1,2.0,0,0\n")
    r = run_cli("ingest", raw, "--max-rate-rad-s", "1.0", "--out", tmp_path / "o.parquet", "--json")
    assert r.exit_code == 0, r.output
    assert '"rows_quarantined": 1' in r.output


def test_gaps_recorded_in_metadata(tmp_path):
    t = np.r_[np.arange(0, 100.0), np.arange(130.0, 200.0)]
    body = "".join(f"{x},0,0,0.26\n" for x in t)
    raw = write(tmp_path / "g.csv", "t,wx,wy,wz\n" + body)
    ingest_file(raw, Mapping(), tmp_path / "o.parquet")
    _, meta = read_telemetry(tmp_path / "o.parquet")
    assert meta["sample_period_s"] == 1.0
    assert meta["gaps"] == [[99.0, 130.0]]


def test_ingesting_twice_gives_identical_files(tmp_path):
    raw = write(tmp_path / "g.csv", "t,wx,wy,wz\n0,0.1,0,0\n1,x,0,0\n2,0.1,0,0\n")
    ingest_file(raw, Mapping(), tmp_path / "a.parquet")
    ingest_file(raw, Mapping(), tmp_path / "b.parquet")
    assert (tmp_path / "a.parquet").read_bytes() == (tmp_path / "b.parquet").read_bytes()
    assert quarantine_path(tmp_path / "a.parquet").read_bytes() == quarantine_path(tmp_path / "b.parquet").read_bytes()


# ---- bad input, as a user would type it --------------------------------------------------


def _one_line_error(result, *needles: str) -> None:
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("spinsail: error:"), result.output
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_missing_file_exits_2(tmp_path):
    _one_line_error(run_cli("ingest", tmp_path / "nope.csv"), "nope.csv", "no such telemetry file")


def test_empty_file_exits_2(tmp_path):
    (tmp_path / "e.csv").write_text("")
    _one_line_error(run_cli("ingest", tmp_path / "e.csv", "--out", tmp_path / "o.parquet"), "e.csv", "empty")


def test_header_only_file_exits_2(tmp_path):
    (tmp_path / "h.csv").write_text("t,wx,wy,wz\n")
    _one_line_error(run_cli("ingest", tmp_path / "h.csv", "--out", tmp_path / "o.parquet"), "h.csv", "no data rows")


def test_no_time_column_exits_2(tmp_path):
    raw = write(tmp_path / "g.csv", "time,wx,wy,wz\n0,0,0,0\n")
    _one_line_error(run_cli("ingest", raw, "--out", tmp_path / "o.parquet"), "g.csv", "no time column 't'", "time, wx, wy, wz")


def test_unknown_unit_exits_2(tmp_path):
    raw = write(tmp_path / "g.csv", "t,wx,wy,wz\n0,0,0,0\n")
    _one_line_error(run_cli("ingest", raw, "--unit", "wx=furlong/s", "--out", tmp_path / "o.parquet"),
                    "unknown unit 'furlong/s' for wx", "deg/s")


def test_mapping_naming_absent_columns_exits_2(tmp_path):
    raw = write(tmp_path / "g.csv", "t,wx,wy,wz\n0,0,0,0\n")
    mapping_file = write(tmp_path / "m.toml", '[columns]\nt = "t"\nwx = "gyro_x"\nwy = "wy"\nwz = "wz"\n')
    _one_line_error(run_cli("ingest", raw, "--mapping", mapping_file, "--out", tmp_path / "o.parquet"),
                    "g.csv", "wx->'gyro_x'")


def test_all_rows_bad_exits_2_and_writes_no_output(tmp_path):
    raw = write(tmp_path / "g.csv", "t,wx,wy,wz\n0,a,0,0\n1,b,0,0\n")
    out = tmp_path / "o.parquet"
    _one_line_error(run_cli("ingest", raw, "--out", out), "all 2 rows were rejected", "row 2", "not a number")
    # A failed ingest writes nothing under a final name, the quarantine included.
    assert not out.exists() and not quarantine_path(out).exists()
    assert list(tmp_path.iterdir()) == [raw]


def test_bad_mapping_toml_exits_2(tmp_path):
    raw = write(tmp_path / "g.csv", "t,wx,wy,wz\n0,0,0,0\n")
    mapping_file = write(tmp_path / "m.toml", "[columns\n")
    _one_line_error(run_cli("ingest", raw, "--mapping", mapping_file), "m.toml", "not valid TOML")


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    dest = tmp_path / "x.parquet"
    dest.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(dest) as tmp:
            tmp.write_text("half")
            raise RuntimeError("disk full")
    assert dest.read_text() == "old"
    assert list(tmp_path.iterdir()) == [dest]


def test_canonical_reader_rejects_non_increasing_time(tmp_path):
    frame = pd.DataFrame({"t": [0.0, 1.0, 2.0], "wx": [0.0] * 3, "wy": [0.0] * 3, "wz": [0.1] * 3})
    meta = make_metadata(frame, source="flight", spacecraft="IKAROS", epoch_utc=None)
    write_telemetry(frame, meta, tmp_path / "ok.parquet")
    bad = pa.table({"t": [0.0, 2.0, 1.0], "wx": [0.0] * 3, "wy": [0.0] * 3, "wz": [0.1] * 3})
    schema_meta = pq.read_schema(tmp_path / "ok.parquet").metadata
    pq.write_table(bad.replace_schema_metadata(schema_meta), tmp_path / "bad.parquet")
    with pytest.raises(InputError, match="not strictly increasing at row 2"):
        read_telemetry(tmp_path / "bad.parquet")
    pq.write_table(bad, tmp_path / "plain.parquet")
    with pytest.raises(InputError, match="no 'spinsail' metadata"):
        read_telemetry(tmp_path / "plain.parquet")


# ---- the property: whatever is corrupted, nothing is lost ---------------------------------

CORRUPTIONS = ("garble", "nan", "too_fast", "short_row", "exact_dup", "conflict_dup")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    n=st.integers(min_value=1, max_value=40),
    seed=st.integers(min_value=0, max_value=2**32 - 1),
    corrupt=st.lists(st.tuples(st.integers(min_value=0, max_value=39), st.sampled_from(CORRUPTIONS)), max_size=25),
)
def test_counts_balance_and_good_rows_survive_unchanged(tmp_path, n, seed, corrupt):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.5, 1.5, size=n)).tolist()
    w = rng.uniform(-1.0, 1.0, size=(n, 3)).tolist()  # plain floats: repr() round-trips exactly

    def line(ti, wx, wy, wz):
        return f"{ti!r},{wx!r},{wy!r},{wz!r}"

    # Every record as (text, its good value or None when it is corrupt).
    records = [(line(t[i], *w[i]), (t[i], *w[i])) for i in range(n)]
    for i, kind in corrupt:
        if i >= n:
            continue
        ti, wx, wy, wz = t[i], *w[i]
        if kind == "exact_dup":
            records.append(records[i])
        elif kind == "conflict_dup":
            records.append((line(ti, wx + 0.5, wy, wz), (ti, wx + 0.5, wy, wz)))
        else:
            bad = {"garble": f"{ti!r},x{wx!r},{wy!r},{wz!r}", "nan": f"{ti!r},nan,{wy!r},{wz!r}",
                   "too_fast": f"{ti!r},{wx!r},99.0,{wz!r}", "short_row": f"{ti!r},{wx!r}"}[kind]
            records[i] = (bad, None)
    order = rng.permutation(len(records))
    raw = tmp_path / f"p{seed}_{n}.csv"
    raw.write_text("t,wx,wy,wz\n" + "\n".join(records[k][0] for k in order) + "\n")

    # What must survive: at each time, the good records if they all agree (once), none if they conflict.
    by_time: dict[float, set] = {}
    for _, value in records:
        if value is not None:
            by_time.setdefault(value[0], set()).add(value)
    survivors = sorted(next(iter(v)) for v in by_time.values() if len(v) == 1)

    out = tmp_path / f"p{seed}_{n}.parquet"
    try:
        result = ingest_file(raw, Mapping(max_rate_rad_s=10.0), out)
    except InputError as exc:
        assert "all" in str(exc) and not survivors
        return
    frame, meta = read_telemetry(out)
    assert meta["rows_kept"] + meta["rows_quarantined"] + meta["duplicates_dropped"] == meta["rows_read"]
    assert meta["rows_read"] == len(records) == result.rows_read
    expected = pd.DataFrame(survivors, columns=["t", "wx", "wy", "wz"], dtype=np.float64)
    pd.testing.assert_frame_equal(frame, expected, check_exact=True)
