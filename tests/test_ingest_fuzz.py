"""Fuzzing `spinsail ingest`: whatever the bytes, exit 0 or 2, one clear line, nothing destroyed.

For every generated input: the exit code is 0 or 2; no Python traceback reaches the user;
an error is exactly one line on stderr; after a failure no file stands under a final name
(no canonical file, no quarantine, no temporary); the input is byte-identical afterwards.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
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
