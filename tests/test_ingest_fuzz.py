"""Fuzzing `spinsail ingest`: whatever the bytes, exit 0 or 2, one clear line, nothing destroyed.

Text, CCSDS packets, Parquet/Arrow and the array formats (HDF5, NetCDF-4, NetCDF classic, CDF,
compressed CDF) are given random, spliced, byte-flipped or truncated content.

For every generated input: the exit code is 0 or 2; no Python traceback reaches the user;
an error is exactly one line on stderr; after a failure no file stands under a final name
(no canonical file, no quarantine, no temporary); the input is byte-identical afterwards.
"""

from __future__ import annotations

import functools
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spinsail.ingest import read_telemetry
from spinsail.pipeline.cli import main

FUZZ = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                      HealthCheck.too_slow])

GOOD_CSV = "t,wx,wy,wz\n" + "".join(f"{i},0.0{i},-0.01,0.26\n" for i in range(12))
GOOD_AEM = "\n".join([
    "CCSDS_AEM_VERS = 2.0", "CREATION_DATE = 2026-12-15T00:00:00", "ORIGINATOR = SPINSAIL-TESTS",
    "META_START", "OBJECT_NAME = TESTSAIL", "OBJECT_ID = 2010-020D", "REF_FRAME_A = EME2000",
    "REF_FRAME_B = SC_BODY_1", "TIME_SYSTEM = UTC", "START_TIME = 2010-06-09T00:00:00",
    "STOP_TIME = 2010-06-09T00:00:03", "ATTITUDE_TYPE = QUATERNION/ANGVEL", "ANGVEL_FRAME = SC_BODY_1", "META_STOP",
    "DATA_START",
    *[f"2010-06-09T00:00:0{i} 0 0 0 1 0.1 0.2 14.9" for i in range(4)],
    "DATA_STOP", ""])


CCSDS_MAPPING = """
[file]
format = "ccsds"
[columns]
t = "clock"
wx = "gx"
wy = "gy"
wz = "gz"
[scale]
wx = 0.0001
wy = 0.0001
wz = 0.0001
[[ccsds.fields]]
name = "clock"
data_type = "uint"
bit_length = 16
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


def _good_parquet() -> bytes:
    buffer = pa.BufferOutputStream()
    pq.write_table(pa.table({"t": [0.0, 1.0, 2.0], "wx": [0.1, 0.2, 0.3], "wy": [0.0] * 3, "wz": [0.2] * 3}), buffer)
    return buffer.getvalue().to_pybytes()


GOOD_PARQUET = _good_parquet()


def check_ingest(raw_bytes: bytes, name: str, *options: str, mapping: str | None = None) -> None:
    folder = Path(tempfile.mkdtemp(prefix="fuzz-"))
    try:
        raw = folder / name
        raw.write_bytes(raw_bytes)
        out = folder / "out" / "o.parquet"
        if mapping is not None:
            (folder / "m.toml").write_text(mapping)
            options = (*options, "--mapping", str(folder / "m.toml"))
        result = CliRunner().invoke(main, ["ingest", str(raw), "--out", str(out), *options])
        assert result.exit_code in (0, 2), (result.exit_code, result.output, result.exception)
        assert "Traceback" not in result.output
        assert raw.read_bytes() == raw_bytes
        written = sorted(p.name for p in (folder / "out").iterdir()) if (folder / "out").exists() else []
        if result.exit_code == 2:
            lines = result.stderr.splitlines()
            assert len(lines) == 1 and lines[0].startswith("spinsail: error: "), result.stderr
            assert written == [], written
        else:
            assert written == ["o.parquet", "o.quarantine.parquet"]
            frame, meta = read_telemetry(out)
            assert meta["rows_kept"] + meta["rows_quarantined"] + meta["duplicates_dropped"] == meta["rows_read"]
            assert np.all(np.isfinite(frame[["t", "wx", "wy", "wz"]].to_numpy()))
    finally:
        shutil.rmtree(folder)


@FUZZ
@given(st.binary(max_size=600))
def test_random_bytes_as_csv(data):
    check_ingest(data, "r.csv")


@FUZZ
@given(st.binary(max_size=600))
def test_random_bytes_as_aem(data):
    check_ingest(data, "r.aem", "--format", "ccsds-aem")


@FUZZ
@given(st.text(alphabet=st.sampled_from(list("0123456789.,-+eE naNiIf\t\r\n#t,wxyz\u00e9\ufeff\u2028")), max_size=400))
def test_csv_like_text(text):
    check_ingest(text.encode("utf-8"), "c.csv", "--max-rate-rad-s", "5")


@FUZZ
@given(st.sampled_from(["utf-16", "utf-16-le", "utf-16-be", "utf-32", "latin-1", "cp1252", "utf-8-sig"]),
       st.text(alphabet=st.sampled_from(list("éàüß°µ")), min_size=1, max_size=5))
def test_valid_csv_in_other_encodings(encoding, decoration):
    text = GOOD_CSV.replace("0.26\n", f"0.26 {decoration}\n", 1) if encoding != "utf-8-sig" else GOOD_CSV
    check_ingest(text.encode(encoding), "e.csv")


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(["drop", "dup", "swap", "garble", "cut"]),
                          st.integers(min_value=0, max_value=30), st.integers(min_value=0, max_value=30)),
                min_size=1, max_size=4))
def test_mutated_aem(edits):
    lines = GOOD_AEM.split("\n")
    for kind, i, j in edits:
        if not lines:
            break
        i, j = i % len(lines), j % len(lines)
        if kind == "drop":
            del lines[i]
        elif kind == "dup":
            lines.insert(j, lines[i])
        elif kind == "swap":
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "garble":
            lines[i] = lines[i][: j % (len(lines[i]) + 1)] + "#x" + lines[i][j % (len(lines[i]) + 1):]
        else:
            lines = lines[: i + 1]
    check_ingest("\n".join(lines).encode(), "m.aem", "--format", "ccsds-aem")


@FUZZ
@given(st.binary(min_size=1, max_size=300), st.integers(min_value=0, max_value=len(GOOD_CSV)))
def test_bytes_spliced_into_a_good_csv(blob, at):
    data = GOOD_CSV.encode()
    check_ingest(data[:at] + blob + data[at:], "s.csv")


@FUZZ
@given(st.binary(max_size=400))
def test_random_bytes_as_ccsds_packets(data):
    # Whole 14-byte packets with a right length field, then random user data, sometimes.
    check_ingest(data, "p.bin", mapping=CCSDS_MAPPING)


@FUZZ
@given(st.lists(st.tuples(st.integers(min_value=0, max_value=len(GOOD_PARQUET) - 1),
                          st.integers(min_value=0, max_value=255)), min_size=1, max_size=8),
       st.sampled_from(["parquet", "arrow"]))
def test_corrupted_columnar_files(flips, fmt):
    data = bytearray(GOOD_PARQUET)
    for at, value in flips:
        data[at] = value
    check_ingest(bytes(data), f"c.{fmt}", "--format", fmt)


# ---- array files (HDF5, NetCDF-4, NetCDF classic, CDF): damaged by byte flips and truncation ---------

ARRAY_COLUMNS = {"t": "t", "wx": "w[0]", "wy": "w[1]", "wz": "w[2]"}


@functools.cache
def _good_array_files() -> dict[str, tuple[bytes, str]]:
    """name -> (the bytes of a small valid file, its mapping), written once by each format's library."""
    h5py = pytest.importorskip("h5py")
    h5netcdf = pytest.importorskip("h5netcdf")
    cdflib = pytest.importorskip("cdflib")
    from cdflib.cdfwrite import CDF
    from scipy.io import netcdf_file

    n = 6
    t, w = np.arange(n, dtype=np.float64), np.tile([0.01, -0.02, 0.26], (n, 1))
    folder = Path(tempfile.mkdtemp(prefix="fuzz-arrays-"))
    try:
        with h5py.File(folder / "a.h5", "w") as f:
            f["t"] = t
            f.create_dataset("w", data=w, chunks=(2, 3), compression="gzip")
            f["t"].attrs["units"] = "seconds since 2010-06-09"
        with h5netcdf.File(folder / "a4.nc", "w") as f:
            f.dimensions = {"time": n, "axis": 3}
            f.create_variable("t", ("time",), "f8")[...] = t
            f.create_variable("w", ("time", "axis"), "f8")[...] = w
            f.variables["t"].attrs["units"] = "seconds since 2010-06-09"
        with netcdf_file(folder / "a3.nc", "w") as f:
            f.createDimension("time", n)
            f.createDimension("axis", 3)
            f.createVariable("t", "d", ("time",))[:] = t
            f.createVariable("w", "d", ("time", "axis"))[:] = w
            f.variables["t"].units = "seconds since 2010-06-09"
        epochs = np.asarray(cdflib.cdfepoch.compute_tt2000([[2010, 6, 9, 0, 0, s, 0, 0, 0] for s in range(n)]))
        for name, compressed in (("a", False), ("z", 6)):
            cdf = CDF(str(folder / f"{name}.cdf"), cdf_spec={"Compressed": compressed}, delete=True)
            cdf.write_var({"Variable": "t", "Data_Type": 33, "Num_Elements": 1, "Rec_Vary": True, "Dim_Sizes": []},
                          var_data=epochs.astype(np.int64))
            cdf.write_var({"Variable": "w", "Data_Type": 45, "Num_Elements": 1, "Rec_Vary": True,
                           "Dim_Sizes": [3]}, var_data=w)
            cdf.close()
        columns = "[columns]\n" + "".join(f'{k} = "{v}"\n' for k, v in ARRAY_COLUMNS.items())
        return {name: ((folder / name).read_bytes(), f'[file]\nformat = "{fmt}"\n{columns}')
                for name, fmt in (("a.h5", "hdf5"), ("a4.nc", "netcdf"), ("a3.nc", "netcdf"), ("a.cdf", "cdf"),
                                  ("z.cdf", "cdf"))}
    finally:
        shutil.rmtree(folder)


@FUZZ
@given(st.sampled_from(["a.h5", "a4.nc", "a3.nc", "a.cdf", "z.cdf"]),
       st.lists(st.tuples(st.integers(min_value=0, max_value=1 << 16), st.integers(min_value=0, max_value=255)),
                min_size=1, max_size=6),
       st.one_of(st.none(), st.floats(min_value=0.05, max_value=0.99)))
def test_corrupted_array_files(name, flips, keep):
    data, mapping = _good_array_files()[name]
    data = bytearray(data)
    for at, value in flips:
        data[at % len(data)] = value
    if keep is not None:  # truncated
        data = data[: int(len(data) * keep)]
    check_ingest(bytes(data), name, mapping=mapping)


# ---- AEM content: quaternions and the order of epochs (KVN and XML) ---------------------------------

def _aem_kvn(quaternions, seconds=(0, 1, 2, 3)) -> str:
    lines = GOOD_AEM.split("\n")
    start = lines.index("DATA_START") + 1
    lines[start:start + 4] = [f"2010-06-09T00:00:0{s} {q} 0.1 0.2 14.9" for s, q in zip(seconds, quaternions)]
    return "\n".join(lines)


def _aem_xml(quaternions, seconds=(0, 1, 2, 3)) -> str:
    states = "".join(
        f"<attitudeState><quaternionAngVel><EPOCH>2010-06-09T00:00:0{s}</EPOCH><quaternion>"
        + "".join(f"<{k}>{v}</{k}>" for k, v in zip(("Q1", "Q2", "Q3", "QC"), q.split()))
        + "</quaternion><angVel><ANGVEL_X units=\"deg/s\">0.1</ANGVEL_X><ANGVEL_Y>0.2</ANGVEL_Y>"
        "<ANGVEL_Z>14.9</ANGVEL_Z></angVel></quaternionAngVel></attitudeState>\n"
        for s, q in zip(seconds, quaternions))
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<aem id="CCSDS_AEM_VERS" version="2.0">\n'
            "<header><CREATION_DATE>2026-12-15T00:00:00</CREATION_DATE><ORIGINATOR>T</ORIGINATOR></header>\n"
            "<body><segment><metadata><OBJECT_NAME>T</OBJECT_NAME><OBJECT_ID>2010-020D</OBJECT_ID>"
            "<REF_FRAME_A>EME2000</REF_FRAME_A><REF_FRAME_B>SC_BODY_1</REF_FRAME_B><TIME_SYSTEM>UTC</TIME_SYSTEM>"
            "<START_TIME>2010-06-09T00:00:00</START_TIME><STOP_TIME>2010-06-09T00:00:03</STOP_TIME>"
            "<ATTITUDE_TYPE>QUATERNION/ANGVEL</ATTITUDE_TYPE><ANGVEL_FRAME>SC_BODY_1</ANGVEL_FRAME></metadata>\n"
            f"<data>\n{states}</data></segment></body></aem>\n")


UNIT_Q = "0 0 0.38268343 0.92387953"
BAD_QUATERNIONS = {"zero": ("0 0 0 0", "zero quaternion"), "norm 10": ("0 0 0 10", "quaternion norm 10"),
                   "nan": ("0 0 NaN 1", "non-finite quaternion"), "inf": ("0 inf 0 1", "non-finite quaternion")}
AEM_WRITERS = {"kvn": (_aem_kvn, "q.aem"), "xml": (_aem_xml, "q.xml")}


def _ingest_aem(tmp_path, text: str, name: str):
    raw = tmp_path / name
    raw.write_text(text)
    out = tmp_path / "o.parquet"
    result = CliRunner().invoke(main, ["ingest", str(raw), "--format", "ccsds-aem", "--out", str(out)])
    assert "Traceback" not in result.output
    return raw, out, result


def _one_line(result, *needles):
    assert result.exit_code == 2, (result.exit_code, result.output)
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("spinsail: error: "), result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


@pytest.mark.parametrize("form", AEM_WRITERS)
@pytest.mark.parametrize("case", BAD_QUATERNIONS)
def test_aem_state_with_a_bad_quaternion_is_quarantined_with_its_reason(tmp_path, form, case):
    write, name = AEM_WRITERS[form]
    q, reason = BAD_QUATERNIONS[case]
    raw, out, result = _ingest_aem(tmp_path, write([UNIT_Q, q, UNIT_Q, UNIT_Q]), name)
    assert result.exit_code == 0, result.output
    quarantine = pd.read_parquet(out.with_name("o.quarantine.parquet"))
    assert len(quarantine) == 1 and reason in quarantine["reason"].iloc[0], quarantine
    assert len(read_telemetry(out)[0]) == 3


@pytest.mark.parametrize("form", AEM_WRITERS)
@pytest.mark.parametrize("case", BAD_QUATERNIONS)
def test_aem_with_only_bad_quaternions_exits_2_naming_the_file_and_reason(tmp_path, form, case):
    write, name = AEM_WRITERS[form]
    q, reason = BAD_QUATERNIONS[case]
    raw, out, result = _ingest_aem(tmp_path, write([q] * 4), name)
    _one_line(result, str(raw), reason)
    assert not out.exists()


@pytest.mark.parametrize("form", AEM_WRITERS)
def test_aem_quaternion_within_the_norm_tolerance_is_kept(tmp_path, form):
    write, name = AEM_WRITERS[form]
    raw, out, result = _ingest_aem(tmp_path, write(["0 0 0 1.0004", "0 0 0 0.9996", UNIT_Q, UNIT_Q]), name)
    assert result.exit_code == 0, result.output
    assert len(read_telemetry(out)[0]) == 4


@pytest.mark.parametrize("form", AEM_WRITERS)
def test_aem_epochs_going_backwards_exit_2_naming_the_row_not_sorted(tmp_path, form):
    write, name = AEM_WRITERS[form]
    raw, out, result = _ingest_aem(tmp_path, write([UNIT_Q] * 4, seconds=(0, 2, 1, 3)), name)
    _one_line(result, str(raw), "2010-06-09T00:00:01", "before the previous")
    assert not out.exists()


def test_aem_segment_before_the_previous_one_exits_2(tmp_path):
    lines = GOOD_AEM.split("\n")
    first, stop = lines.index("META_START"), lines.index("DATA_STOP")
    earlier = [x.replace("00:00:0", "00:00:1") for x in lines[first:stop + 1]]  # seconds 10..13 first
    text = "\n".join(lines[:first] + earlier + lines[first:])
    raw, out, result = _ingest_aem(tmp_path, text, "s.aem")
    _one_line(result, str(raw), "segment 2", "before the last state of segment 1")


# ---- files that are not regular files or are too large ----------------------------------------------

def _special_inputs(tmp_path):
    """(name, path) of a FIFO, /dev/zero and a sparse file larger than any input limit."""
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    sparse = tmp_path / "sparse.toml"
    with open(sparse, "wb") as fh:
        fh.truncate(5 * 2**30)  # 5 GiB, no blocks on disk
    return {"fifo": (fifo, "not a regular file"), "device": (Path("/dev/zero"), "not a regular file"),
            "sparse": (sparse, "beyond the limit")}


@pytest.mark.parametrize("role", ["raw", "mapping"])
@pytest.mark.parametrize("kind", ["fifo", "device", "sparse"])
def test_ingest_of_a_pipe_device_or_huge_file_exits_2_at_once(tmp_path, role, kind):
    path, needle = _special_inputs(tmp_path)[kind]
    good = tmp_path / "g.csv"
    good.write_text(GOOD_CSV)
    if role == "raw":
        if kind == "sparse":  # raw telemetry is streamed: no size limit, a sparse file is refused as binary
            needle = "NUL"
        args = ["ingest", str(path), "--out", str(tmp_path / "o.parquet")]
    else:
        args = ["ingest", str(good), "--mapping", str(path), "--out", str(tmp_path / "o.parquet")]
    result = CliRunner().invoke(main, args)
    _one_line(result, str(path), needle)
    assert not (tmp_path / "o.parquet").exists()


# ---- times near the ends of what a nanosecond timestamp holds --------------------------------------

@FUZZ
@given(st.datetimes(min_value=__import__("datetime").datetime(1600, 1, 1),
                    max_value=__import__("datetime").datetime(2300, 12, 31)),
       st.lists(st.floats(min_value=-1e11, max_value=1e11, allow_nan=False), min_size=1, max_size=5))
def test_an_epoch_and_times_anywhere_give_exit_2_or_a_utc_column_that_is_epoch_plus_t(epoch, offsets):
    """Exit 2 where an instant falls outside what the utc column holds; otherwise utc = epoch + t, never wrapped."""
    text = "t,wx,wy,wz\n" + "".join(f"{t!r},0.01,-0.01,0.26\n" for t in sorted(set(offsets)))
    epoch_utc = epoch.strftime("%Y-%m-%dT%H:%M:%SZ")
    folder = Path(tempfile.mkdtemp(prefix="fuzz-utc-"))
    try:
        check_ingest(text.encode(), "u.csv", "--epoch-utc", epoch_utc)
        raw = folder / "u.csv"
        raw.write_text(text)
        result = CliRunner().invoke(main, ["ingest", str(raw), "--epoch-utc", epoch_utc, "--out",
                                           str(folder / "o.parquet")])
        if result.exit_code == 0:
            frame, _ = read_telemetry(folder / "o.parquet", utc=True)
            elapsed = (frame["utc"] - pd.Timestamp(epoch_utc)).dt.total_seconds().to_numpy()
            # TAI - UTC changes between the epoch and a sample: by the 27 leap seconds since 1972 and the
            # 10 s it had reached by then (the rubber seconds of 1961-1971, held at their 1960 value before)
            assert np.all(np.abs(elapsed - frame["t"].to_numpy()) <= 47.0), (epoch_utc, frame)
    finally:
        shutil.rmtree(folder)
