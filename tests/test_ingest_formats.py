"""Telemetry formats (index time, CCSDS AEM), encodings, leap seconds, the quarantine contract and
the never-destroy rules of ingest."""

from __future__ import annotations

import math
import os
import sys
import textwrap
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomli_w
from click.testing import CliRunner

from spinsail.core.atomic import refuse_overwrite_of_inputs
from spinsail.core.errors import InputError
from spinsail.ingest import Mapping, ingest_file, quarantine_path, read_telemetry
from spinsail.ingest import raw_to_canonical
from spinsail.pipeline.analysis import peaks
from spinsail.pipeline.analysis import spectrum
from spinsail.pipeline.analysis import windows
from spinsail.pipeline.cli import main

DEG = math.pi / 180.0


def run_cli(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text).lstrip("\n"), encoding="utf-8")
    return path


def one_line_error(result, *needles: str) -> str:
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("spinsail: error:"), result.output
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# ---- time from the sample index ----------------------------------------------------------------


def _adcs_export(path: Path, n: int, period_s: float, f_hz: float, amp_counts: float, spin_counts: int) -> None:
    """A bench export like a small satellite's ADCS: three integer channels in mrad/s, no time column."""
    k = np.arange(n)
    wx = np.round(amp_counts * np.sin(2 * np.pi * f_hz * k * period_s)).astype(int)
    wy = np.round(0.5 * amp_counts * np.cos(2 * np.pi * f_hz * k * period_s)).astype(int)
    wz = np.full(n, spin_counts)
    body = "\n".join(f"{a},{b},{c}" for a, b, c in zip(wx, wy, wz))
    path.write_text("Channel 1,Channel 2,Channel 3\n" + body + "\n", encoding="utf-8")


def test_index_timed_counts_ingest_in_one_command_and_the_spectrum_shows_the_programmed_mode(tmp_path):
    period, f_mode, n = 0.25, 0.37, 4096
    raw = tmp_path / "adcs.csv"
    _adcs_export(raw, n, period, f_mode, amp_counts=20.0, spin_counts=260)
    mapping = write(tmp_path / "adcs.toml", """
        [columns]
        wx = "Channel 1"
        wy = "Channel 2"
        wz = "Channel 3"
        [scale]
        wx = 0.001
        wy = 0.001
        wz = 0.001
    """)
    out = tmp_path / "adcs.parquet"
    r = run_cli("ingest", raw, "--mapping", mapping, "--time-format", "index", "--sample-period-s", period,
                "--out", out)
    assert r.exit_code == 0, r.output
    frame, meta = read_telemetry(out)
    np.testing.assert_array_equal(frame["t"], np.arange(n) * period)
    np.testing.assert_allclose(frame["wz"], 0.26, rtol=1e-15)
    assert meta["sample_period_s"] == period
    assert meta["time_source"]["gaps_detectable"] is False and "gaps cannot be detected" in meta["notes"]

    w = windows.make_window(frame["t"].to_numpy(), frame["wx"].to_numpy(), frame["wy"].to_numpy(),
                            frame["wz"].to_numpy(), 0.0, n * period, period)
    f, spec, info = spectrum.amplitude_spectrum(w.rates["wx"], period)
    found = peaks.find_spectral_peaks(f, np.abs(spec), info.bin_hz, info.resolution_hz, info.noise_spread_s,
                                   phase=np.angle(spec), taper=info.taper, f_min_hz=5 * info.resolution_hz)
    top = int(np.argmax(found["amplitude"]))
    assert abs(found["f_hz"][top] - f_mode) < info.resolution_hz
    # 20 counts of 1 mrad/s: the amplitude in rad/s, within the rounding of the counts.
    assert found["amplitude"][top] == pytest.approx(0.020, rel=0.02)


def test_index_time_from_the_mapping_with_start_and_epoch_counts_every_data_row(tmp_path):
    raw = write(tmp_path / "g.csv", """
        a,b,c
        1,2,3
        1,x,3
        # a comment line is not a sample
        1,2,3
    """)
    mapping = write(tmp_path / "m.toml", """
        [file]
        comment = "#"
        [columns]
        wx = "a"
        wy = "b"
        wz = "c"
        [time]
        format = "index"
        period_s = 0.5
        start_s = 10.0
        epoch_utc = "2010-06-09T00:00:00Z"
    """)
    r = run_cli("ingest", raw, "--mapping", mapping, "--out", tmp_path / "o.parquet")
    assert r.exit_code == 0, r.output
    frame, meta = read_telemetry(tmp_path / "o.parquet")
    # The garbled row still takes its slot: the next row is two periods on.
    np.testing.assert_array_equal(frame["t"], [10.0, 11.0])
    assert meta["epoch_utc"] == "2010-06-09T00:00:00Z"
    q = pd.read_parquet(quarantine_path(tmp_path / "o.parquet"))
    assert q["t"].tolist() == [10.5]


@pytest.mark.parametrize("options, needle", [
    ([], "needs a positive, finite sample period"),
    (["--sample-period-s", "nan"], "'--sample-period-s': 'nan' is not a finite number"),
    (["--sample-period-s", "-1"], "'--sample-period-s'"),
    (["--sample-period-s", "1", "--start-s", "inf"], "'--start-s': 'inf' is not a finite number"),
])
def test_index_time_without_a_good_period_exits_2(tmp_path, options, needle):
    raw = write(tmp_path / "g.csv", "a,b,c\n1,2,3\n")
    one_line_error(run_cli("ingest", raw, "--time-format", "index", "--col", "wx=a", "--col", "wy=b",
                           "--col", "wz=c", *options, "--out", tmp_path / "o.parquet"), needle)


def test_a_sample_period_without_index_time_exits_2(tmp_path):
    raw = write(tmp_path / "g.csv", "t,wx,wy,wz\n0,0,0,0.1\n")
    one_line_error(run_cli("ingest", raw, "--sample-period-s", "0.5", "--out", tmp_path / "o.parquet"),
                   "apply to time format index only")


# ---- CCSDS AEM -------------------------------------------------------------------------------------


def _states(n: int, t0: float = 0.0, dt: float = 0.5, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = t0 + dt * np.arange(n)
    rates = np.column_stack([rng.normal(0, 0.2, n), rng.normal(0, 0.2, n), 14.9 + rng.normal(0, 0.01, n)])
    return t, rates


def _utc(seconds: float, day: str = "2010-06-09") -> str:
    stamp = pd.Timestamp(day, tz="UTC") + pd.Timedelta(seconds=seconds)
    return stamp.strftime("%Y-%m-%dT%H:%M:%S.%f")


def _kvn_v2(segments: list[dict]) -> str:
    out = ["CCSDS_AEM_VERS = 2.0", "COMMENT made by the spinsail tests", "CREATION_DATE = 2026-12-15T00:00:00",
           "ORIGINATOR = SPINSAIL-TESTS", ""]
    for seg in segments:
        t, rates = seg["t"], seg["rates"]
        kind = seg.get("type", "QUATERNION/ANGVEL")
        meta = {"OBJECT_NAME": "TESTSAIL", "OBJECT_ID": "2010-020D", "REF_FRAME_A": "EME2000",
                "REF_FRAME_B": "SC_BODY_1", "TIME_SYSTEM": seg.get("time_system", "UTC"),
                "START_TIME": _utc(t[0]), "STOP_TIME": _utc(t[-1]), "ATTITUDE_TYPE": kind,
                "ANGVEL_FRAME": seg.get("frame", "SC_BODY_1")}
        meta.update(seg.get("meta", {}))
        out += ["META_START", *[f"{k} = {v}" for k, v in meta.items() if v is not None], "META_STOP", "",
                "DATA_START"]
        for ti, (a, b, c) in zip(t, rates.tolist()):
            attitude = "0.0 0.0 0.38268343 0.92387953" if kind.startswith("QUATERNION") else "10.0 20.0 30.0"
            out.append(f"{_utc(ti)} {attitude} {a!r} {b!r} {c!r}")
        out += ["DATA_STOP", ""]
    return "\n".join(out) + "\n"


def _xml_v2(t: np.ndarray, rates: np.ndarray) -> str:
    states = "".join(
        f"<attitudeState><quaternionAngVel><EPOCH>{_utc(ti)}</EPOCH>"
        f"<quaternion><Q1>0</Q1><Q2>0</Q2><Q3>0.38268343</Q3><QC>0.92387953</QC></quaternion>"
        f"<angVel><ANGVEL_X units=\"deg/s\">{a!r}</ANGVEL_X><ANGVEL_Y>{b!r}</ANGVEL_Y><ANGVEL_Z>{c!r}</ANGVEL_Z>"
        f"</angVel></quaternionAngVel></attitudeState>\n"
        for ti, (a, b, c) in zip(t, rates.tolist()))
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<aem id="CCSDS_AEM_VERS" version="2.0">
<header><CREATION_DATE>2026-12-15T00:00:00</CREATION_DATE><ORIGINATOR>SPINSAIL-TESTS</ORIGINATOR></header>
<body><segment>
<metadata><OBJECT_NAME>TESTSAIL</OBJECT_NAME><OBJECT_ID>2010-020D</OBJECT_ID><REF_FRAME_A>EME2000</REF_FRAME_A>
<REF_FRAME_B>SC_BODY_1</REF_FRAME_B><TIME_SYSTEM>UTC</TIME_SYSTEM><START_TIME>{_utc(t[0])}</START_TIME>
<STOP_TIME>{_utc(t[-1])}</STOP_TIME><ATTITUDE_TYPE>QUATERNION/ANGVEL</ATTITUDE_TYPE>
<ANGVEL_FRAME>SC_BODY_1</ANGVEL_FRAME></metadata>
<data>
{states}</data>
</segment></body>
</aem>
"""


def test_aem_kvn_two_segments_rates_converted_and_metadata_kept(tmp_path):
    t1, r1 = _states(20)
    t2, r2 = _states(10, t0=20.0, seed=4)
    raw = tmp_path / "att.aem"
    raw.write_text(_kvn_v2([{"t": t1, "rates": r1}, {"t": t2, "rates": r2, "type": "EULER_ANGLE/ANGVEL",
                                                     "meta": {"EULER_ROT_SEQ": "ZXZ"}}]))
    r = run_cli("ingest", raw, "--format", "ccsds-aem", "--out", tmp_path / "o.parquet")
    assert r.exit_code == 0, r.output
    frame, meta = read_telemetry(tmp_path / "o.parquet")
    np.testing.assert_allclose(frame["t"], np.r_[t1, t2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(frame[["wx", "wy", "wz"]].to_numpy(), np.vstack([r1, r2]) * DEG, rtol=1e-15)
    assert meta["epoch_utc"] == "2010-06-09T00:00:00Z"
    segs = meta["aem"]["segments"]
    assert [s["attitude_type"] for s in segs] == ["QUATERNION/ANGVEL", "EULER_ANGLE/ANGVEL"]
    assert all(s["ref_frame_a"] == "EME2000" and s["angvel_frame"] == "SC_BODY_1" and s["time_system"] == "UTC"
               for s in segs)
    assert [s["states"] for s in segs] == [20, 10]


def test_aem_xml_gives_the_same_rates_as_kvn(tmp_path):
    t, rates = _states(15)
    (tmp_path / "a.aem").write_text(_kvn_v2([{"t": t, "rates": rates}]))
    (tmp_path / "a.xml").write_text(_xml_v2(t, rates))
    for name in ("a.aem", "a.xml"):
        ingest_file(tmp_path / name, Mapping(format="ccsds-aem"), tmp_path / f"{name}.parquet")
    kvn, _ = read_telemetry(tmp_path / "a.aem.parquet")
    xml, meta = read_telemetry(tmp_path / "a.xml.parquet")
    pd.testing.assert_frame_equal(kvn, xml)
    np.testing.assert_allclose(xml["wy"], rates[:, 1] * DEG, rtol=1e-15)
    assert meta["aem"]["segments"][0]["ref_frame_b"] == "SC_BODY_1"


def test_aem_rejects_carry_their_line_or_element(tmp_path):
    t, rates = _states(6)
    rates[2, 0] = 900.0  # deg/s: beyond the 10 rad/s limit
    (tmp_path / "a.aem").write_text(_kvn_v2([{"t": t, "rates": rates}]))
    (tmp_path / "a.xml").write_text(_xml_v2(t, rates))
    q_kvn = pd.read_parquet(ingest_file(tmp_path / "a.aem", Mapping(format="ccsds-aem"),
                                        tmp_path / "k.parquet").quarantine)
    q_xml = pd.read_parquet(ingest_file(tmp_path / "a.xml", Mapping(format="ccsds-aem"),
                                        tmp_path / "x.parquet").quarantine)
    lines = (tmp_path / "a.aem").read_text().splitlines()
    assert q_kvn["raw_text"].iloc[0] == lines[q_kvn["raw_row"].iloc[0] - 1] and "900.0" in q_kvn["raw_text"].iloc[0]
    assert q_xml["raw_row"].tolist() == [3]
    text = q_xml["raw_text"].iloc[0]
    assert text.startswith("<attitudeState>") and "<ANGVEL_X units=\"deg/s\">900.0</ANGVEL_X>" in text


@pytest.mark.parametrize("system, first", [
    # 2010: TAI - UTC = 34 s, so TAI 00:00:34 is UTC midnight; TT = TAI + 32.184 s; GPS = TAI - 19 s.
    ("TAI", "00:00:34"), ("TT", "00:01:06.184"), ("GPS", "00:00:15"),
])
def test_aem_v1_rates_in_tai_tt_gps_give_the_utc_epoch(tmp_path, system, first):
    second = str(pd.Timestamp(f"2010-06-09T{first}") + pd.Timedelta(seconds=1.5)).split(" ")[1]
    lines = ["CCSDS_AEM_VERS = 1.0", "CREATION_DATE = 2026-12-15T00:00:00", "ORIGINATOR = SPINSAIL-TESTS",
             "META_START", "OBJECT_NAME = TESTSAIL", "OBJECT_ID = 2010-020D", "REF_FRAME_A = EME2000",
             "REF_FRAME_B = SC_BODY_1", "ATTITUDE_DIR = A2B", f"TIME_SYSTEM = {system}",
             f"START_TIME = 2010-160T{first}", "STOP_TIME = 2010-160T00:02:00", "ATTITUDE_TYPE = QUATERNION/RATE",
             "QUATERNION_TYPE = LAST", "RATE_FRAME = REF_FRAME_B", "META_STOP", "DATA_START",
             f"2010-160T{first} 0 0 0 1 1.0 2.0 15.0", f"2010-160T{second} 0 0 0 1 1.0 2.0 15.0", "DATA_STOP"]
    raw = tmp_path / "v1.aem"
    raw.write_text("\n".join(lines) + "\n")
    ingest_file(raw, Mapping(format="ccsds-aem"), tmp_path / "o.parquet")
    frame, meta = read_telemetry(tmp_path / "o.parquet")
    assert meta["epoch_utc"] == "2010-06-09T00:00:00Z"  # day 160 of 2010 is 9 June
    np.testing.assert_allclose(frame["t"], [0.0, 1.5], atol=1e-9)
    np.testing.assert_allclose(frame["wz"], 15.0 * DEG, rtol=1e-15)


def _xml_v1(rates: list[float], rate_frame: str = "REF_FRAME_B") -> str:
    x, y, z = rates
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<aem id="CCSDS_AEM_VERS" version="1.0">
<header><CREATION_DATE>2026-12-15T00:00:00</CREATION_DATE><ORIGINATOR>SPINSAIL-TESTS</ORIGINATOR></header>
<body><segment><metadata>
<OBJECT_NAME>TESTSAIL</OBJECT_NAME><OBJECT_ID>2010-020D</OBJECT_ID><REF_FRAME_A>EME2000</REF_FRAME_A>
<REF_FRAME_B>SC_BODY_2</REF_FRAME_B><ATTITUDE_DIR>A2B</ATTITUDE_DIR><TIME_SYSTEM>UTC</TIME_SYSTEM>
<START_TIME>2010-06-09T00:00:00</START_TIME><STOP_TIME>2010-06-09T00:00:00</STOP_TIME>
<ATTITUDE_TYPE>QUATERNION/RATE</ATTITUDE_TYPE><QUATERNION_TYPE>LAST</QUATERNION_TYPE>
<RATE_FRAME>{rate_frame}</RATE_FRAME></metadata>
<data><attitudeState><quaternionEulerRate><EPOCH>2010-06-09T00:00:00</EPOCH>
<quaternion><Q1>0</Q1><Q2>0</Q2><Q3>0</Q3><QC>1</QC></quaternion>
<rotationRates><rotation1 rate="Y_RATE" units="deg/s">{y!r}</rotation1><rotation2 rate="X_RATE">{x!r}</rotation2>
<rotation3 rate="Z_RATE">{z!r}</rotation3></rotationRates></quaternionEulerRate></attitudeState></data>
</segment></body></aem>
"""


def test_aem_v1_xml_rates_by_their_axis_names(tmp_path):
    (tmp_path / "v1.xml").write_text(_xml_v1([0.25, -1.5, 14.75]))
    ingest_file(tmp_path / "v1.xml", Mapping(format="ccsds-aem"), tmp_path / "o.parquet")
    frame, meta = read_telemetry(tmp_path / "o.parquet")
    np.testing.assert_allclose(frame[["wx", "wy", "wz"]].to_numpy()[0], np.array([0.25, -1.5, 14.75]) * DEG,
                               rtol=1e-15)
    assert meta["aem"]["version"] == "1.0" and meta["aem"]["segments"][0]["rate_frame"] == "REF_FRAME_B"
    (tmp_path / "a.xml").write_text(_xml_v1([0.25, -1.5, 14.75], rate_frame="REF_FRAME_A"))
    one_line_error(run_cli("ingest", tmp_path / "a.xml", "--format", "ccsds-aem", "--out", tmp_path / "a.parquet"),
                   "segment 1", "'EME2000'", "not a spacecraft body frame")


def test_aem_refuses_mapping_keys_the_message_defines(tmp_path):
    t, rates = _states(3)
    (tmp_path / "a.aem").write_text(_kvn_v2([{"t": t, "rates": rates}]))
    one_line_error(run_cli("ingest", tmp_path / "a.aem", "--format", "ccsds-aem", "--rate-unit", "rad/s",
                           "--unit", "wz=rpm", "--out", tmp_path / "o.parquet"), "[units]/--unit", "ccsds-aem")
    one_line_error(run_cli("ingest", tmp_path / "a.aem", "--format", "ccsds-aem", "--epoch-utc",
                           "2010-06-09T00:00:00Z", "--out", tmp_path / "o.parquet"), "epoch_utc", "ccsds-aem")


def test_aem_utc_epochs_across_a_leap_second_count_it(tmp_path):
    t = np.array([0.0, 1.0])
    text = _kvn_v2([{"t": t, "rates": np.ones((2, 3))}])
    text = text.replace(_utc(0.0), "2016-12-31T23:59:59.5").replace(_utc(1.0), "2017-01-01T00:00:00.5")
    (tmp_path / "leap.aem").write_text(text)
    ingest_file(tmp_path / "leap.aem", Mapping(format="ccsds-aem"), tmp_path / "o.parquet")
    frame, _ = read_telemetry(tmp_path / "o.parquet")
    np.testing.assert_allclose(frame["t"], [0.0, 2.0], atol=1e-9)  # 23:59:60 lies between


@pytest.mark.parametrize("change, needles", [
    ({"type": "QUATERNION"}, ["segment 1", "carries no angular velocity"]),
    ({"type": "QUATERNION/DERIVATIVE"}, ["segment 1", "carries no angular velocity"]),
    ({"frame": "EME2000"}, ["segment 1", "'EME2000'", "not a spacecraft body frame"]),
    ({"frame": None}, ["segment 1", "no ANGVEL_FRAME"]),
    ({"time_system": "MET"}, ["segment 1", "TIME_SYSTEM 'MET'"]),
])
def test_aem_segments_without_body_rates_are_refused_naming_the_segment(tmp_path, change, needles):
    t, rates = _states(4)
    seg = {"t": t, "rates": rates, **change}  # refused at its META_STOP, before any data line
    raw = tmp_path / "bad.aem"
    raw.write_text(_kvn_v2([{"t": t, "rates": rates}, seg]).replace("segment 2", "x"))
    out = tmp_path / "o.parquet"
    line = one_line_error(run_cli("ingest", raw, "--format", "ccsds-aem", "--out", out))
    needles = [n.replace("segment 1", "segment 2") for n in needles]
    assert all(n in line for n in needles), line
    assert not out.exists()


def _good_kvn() -> str:
    t, rates = _states(4)
    return _kvn_v2([{"t": t, "rates": rates}])


@pytest.mark.parametrize("mangle, needles", [
    (lambda s: s.replace("0.92387953 ", "", 1), ["line 19", "segment 1", "7 fields"]),
    (lambda s: s.replace("0.92387953 ", "0.9x ", 1), ["line 19", "'0.9x' is not a number"]),
    (lambda s: s.replace("META_STOP", "", 1).replace("DATA_START", "", 1), ["line 19", "is not KEYWORD = value"]),
    (lambda s: s[: s.index("DATA_STOP")], ["segment 1", "ends before its DATA_STOP"]),
    (lambda s: s.replace("TIME_SYSTEM", "TIME_SISTEM"), ["line 11", "unknown keyword TIME_SISTEM"]),
    (lambda s: s.replace("CCSDS_AEM_VERS = 2.0", "CCSDS_AEM_VERS = 3.0"), ["line 1", "'3.0'"]),
    (lambda s: s.replace("2010-06-09T00:00:01.500000 ", "2010-06-09T25:00:01 "), ["segment 1", "row 22", "not a valid"]),
    (lambda s: s.replace("OBJECT_ID = 2010-020D\n", ""), ["segment 1", "lacks OBJECT_ID"]),
    (lambda s: s.replace("STOP_TIME = 2010-06-09T00:00:01.500000", "STOP_TIME = 2010-06-09T00:00:01"),
     ["segment 1", "row 22", "outside the segment's START_TIME..STOP_TIME"]),
    (lambda s: s.replace("START_TIME = 2010-06-09T00:00:00.000000", "START_TIME = soon"),
     ["segment 1", "START_TIME 'soon' is not a valid UTC time"]),
])
def test_malformed_kvn_exits_2_naming_the_line_or_segment(tmp_path, mangle, needles):
    raw = tmp_path / "m.aem"
    raw.write_text(mangle(_good_kvn()))
    one_line_error(run_cli("ingest", raw, "--format", "ccsds-aem", "--out", tmp_path / "o.parquet"), *needles)


@pytest.mark.parametrize("mangle, needles", [
    (lambda s: s.replace("<ANGVEL_Z>", "<ANGVEL_W>", 1).replace("</ANGVEL_Z>", "</ANGVEL_W>", 1),
     ["not a valid CCSDS AEM XML", "ANGVEL_W"]),
    (lambda s: s.replace("<ANGVEL_Y>", "<ANGVEL_Y>z", 2), ["segment 1, attitude state 1", "is not a number"]),
    (lambda s: s.replace("</segment>", ""), ["line 14, column 2", "not well-formed XML (mismatched tag)"]),
    (lambda s: s.replace("SC_BODY_1</ANGVEL_FRAME>", "EME2000</ANGVEL_FRAME>"), ["segment 1", "not a spacecraft body"]),
    (lambda s: s.replace("<aem ", '<!DOCTYPE aem [<!ENTITY x SYSTEM "file:///etc/hostname">]>\n<aem ')
     .replace("TESTSAIL", "&x;"), ["line 2", "<!DOCTYPE declaration"]),
])
def test_malformed_xml_exits_2_on_one_line(tmp_path, mangle, needles):
    t, rates = _states(3)
    raw = tmp_path / "m.xml"
    raw.write_text(mangle(_xml_v2(t, rates)))
    one_line_error(run_cli("ingest", raw, "--format", "ccsds-aem", "--out", tmp_path / "o.parquet"), *needles)


# ---- encodings, NUL bytes, long lines, memory ---------------------------------------------------------


def test_utf8_with_bom_is_read(tmp_path):
    raw = tmp_path / "bom.csv"
    raw.write_bytes("t,wx,wy,wz\n0,0.1,0,0\n\n1,0.1,0,0\n".encode("utf-8-sig"))  # blank line: row-level parser too
    (tmp_path / "bom2.csv").write_bytes("t,wx,wy,wz\n0,0.1,0,0\n1,0.1,0,0\n".encode("utf-8-sig"))
    for name in ("bom.csv", "bom2.csv"):
        r = run_cli("ingest", tmp_path / name, "--out", tmp_path / f"{name}.parquet")
        assert r.exit_code == 0, r.output
        frame, _ = read_telemetry(tmp_path / f"{name}.parquet")
        np.testing.assert_array_equal(frame["t"], [0.0, 1.0])


@pytest.mark.parametrize("encoding, needle", [
    ("utf-16", "UTF-16 (little-endian)"), ("utf-16-be", "UTF-16 (big-endian) text without a byte-order mark"),
    ("utf-32", "UTF-32"), ("latin-1", "byte 0xe9 on line 2 is not UTF-8"),
])
def test_other_encodings_are_refused_naming_the_encoding(tmp_path, encoding, needle):
    raw = tmp_path / "e.csv"
    raw.write_bytes("t,wx,wy,wz\n0,0.1,0,0 # é\n".encode(encoding))
    before = raw.read_bytes()
    one_line_error(run_cli("ingest", raw, "--out", tmp_path / "o.parquet"), "e.csv", needle)
    assert raw.read_bytes() == before and not (tmp_path / "o.parquet").exists()


def test_a_sparse_file_of_nul_bytes_is_refused_without_reading_it_whole(tmp_path):
    raw = tmp_path / "hole.csv"
    with raw.open("wb") as fh:
        fh.write(b"t,wx,wy,wz\n")
        fh.truncate(1 << 30)  # 1 GiB, almost all a hole: no disk used
    tracemalloc.start()
    try:
        with pytest.raises(InputError, match="NUL byte at offset 11 .line 2."):
            ingest_file(raw, Mapping(), tmp_path / "o.parquet")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 << 20


def test_a_line_beyond_the_limit_is_refused(tmp_path):
    from spinsail.ingest.readers import MAX_LINE_BYTES

    raw = tmp_path / "long.csv"
    raw.write_text("t,wx,wy,wz\n0,0,0,0\n1,0,0," + "1" * (MAX_LINE_BYTES + 1) + "\n")
    one_line_error(run_cli("ingest", raw, "--out", tmp_path / "o.parquet"), "line 3", str(MAX_LINE_BYTES))


def test_many_blank_lines_cost_memory_by_real_rows_only(tmp_path):
    raw = tmp_path / "sparse.csv"
    with raw.open("w") as fh:
        fh.write("t,wx,wy,wz\n0,0.1,0,0\n")
        fh.write("\n" * 600_000)  # a record held per blank line would pass the bound below
        fh.write("1,0.1,0,0\n")
    tracemalloc.start()
    try:
        result = ingest_file(raw, Mapping(), tmp_path / "o.parquet")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert result.rows_read == 2
    frame, _ = read_telemetry(tmp_path / "o.parquet")
    np.testing.assert_array_equal(frame["t"], [0.0, 1.0])
    assert peak < 64 << 20


# ---- UTC leap seconds ----------------------------------------------------------------------------------


def test_a_utc_leap_second_is_valid_and_elapsed_time_counts_it(tmp_path):
    raw = write(tmp_path / "leap.csv", """
        utc,wx,wy,wz
        2016-12-31T23:59:59Z,0,0,0.26
        2016-12-31T23:59:60Z,0,0,0.26
        2016-12-31T23:59:60.5Z,0,0,0.26
        2017-01-01T00:00:00Z,0,0,0.26
        2017-01-01T00:00:01Z,0,0,0.26
        2016-06-30T23:59:60Z,0,0,0.26
    """)
    mapping = Mapping(columns={"t": "utc", "wx": "wx", "wy": "wy", "wz": "wz"}, time_format="iso8601")
    result = ingest_file(raw, mapping, tmp_path / "o.parquet")
    frame, meta = read_telemetry(tmp_path / "o.parquet")
    # The 2016-06-30 row is a 23:59:60 on a day without a leap second (one came at the end of 2016-12-31).
    np.testing.assert_allclose(frame["t"], [0.0, 1.0, 1.5, 2.0, 3.0], rtol=0, atol=1e-9)
    assert meta["epoch_utc"] == "2016-12-31T23:59:59Z"
    q = pd.read_parquet(result.quarantine)
    assert q["raw_row"].tolist() == [7] and "not ISO 8601 UTC" in q["reason"].iloc[0]


def test_an_epoch_inside_a_leap_second(tmp_path):
    raw = write(tmp_path / "g.csv", "t,wx,wy,wz\n0,0,0,0.26\n1,0,0,0.26\n")
    r = run_cli("ingest", raw, "--epoch-utc", "2016-12-31T23:59:60Z", "--out", tmp_path / "o.parquet")
    assert r.exit_code == 0, r.output
    assert read_telemetry(tmp_path / "o.parquet")[1]["epoch_utc"] == "2016-12-31T23:59:60Z"
    one_line_error(run_cli("ingest", raw, "--epoch-utc", "2016-12-30T23:59:60Z", "--out", tmp_path / "p.parquet"),
                   "epoch", "not an ISO 8601 UTC time")


# ---- the quarantine contract -----------------------------------------------------------------------------


@pytest.mark.parametrize("lead", ["", "\n\n", "# export\n\n# of the gyro\n"])
@pytest.mark.parametrize("middle_blank", [False, True])
def test_raw_row_is_the_physical_line_and_raw_text_the_line(tmp_path, lead, middle_blank):
    rows = [f"{i},0.1,0.2,0.3" for i in range(300)]
    rows[198] = "198,50.0,0.2,0.3"  # beyond the rate limit: parses, so the fast parser meets it
    rows[250] = "250,nan,0.2,0.3"
    body = "\n".join(rows[:100]) + ("\n\n" if middle_blank else "\n") + "\n".join(rows[100:]) + "\n"
    raw = tmp_path / "g.csv"
    raw.write_text(lead + "t,wx,wy,wz\n" + body)
    lines = raw.read_text().split("\n")
    result = ingest_file(raw, Mapping(comment="#"), tmp_path / "o.parquet")
    q = pd.read_parquet(result.quarantine)
    assert len(q) == 2
    for row, text in zip(q["raw_row"], q["raw_text"]):
        assert lines[row - 1] == text
    assert sorted(q["raw_text"]) == sorted([rows[198], rows[250]])


def test_packet_rejects_carry_the_packet_bytes(tmp_path):
    import ccsdspy

    fields = [ccsdspy.PacketField(name=n, data_type=d, bit_length=b)
              for n, d, b in (("clock", "uint", 32), ("gx", "int", 16), ("gy", "int", 16), ("gz", "int", 16))]
    data = {"clock": np.arange(4, dtype=np.uint32), "gx": np.array([0, 0, 30000, 0], dtype=np.int16),
            "gy": np.zeros(4, dtype=np.int16), "gz": np.zeros(4, dtype=np.int16)}
    ccsdspy.FixedLength(fields).to_file(str(tmp_path / "p.bin"), pkt_type=0, apid=5, sec_header_flag=0, seq_flag=3,
                                        data=data)
    from spinsail.ingest.mapping import CcsdsField

    mapping = Mapping(format="ccsds", columns={"t": "clock", "wx": "gx", "wy": "gy", "wz": "gz"},
                      scale={"wx": 0.001}, ccsds_fields=tuple(CcsdsField(f.name, f.data_type, f.bit_length)
                                                               for f in fields))
    result = ingest_file(tmp_path / "p.bin", mapping, tmp_path / "o.parquet")
    q = pd.read_parquet(result.quarantine)
    blob = (tmp_path / "p.bin").read_bytes()
    assert q["raw_row"].tolist() == [2]
    assert q["raw_text"].iloc[0] == blob[2 * 16:3 * 16].hex()


def test_parquet_rejects_carry_the_row_as_json(tmp_path):
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"time": [0.0, 1.0, 2.0], "x": [0.1, 99.0, 0.1], "y": [0.0] * 3, "z": [0.2] * 3}),
                   tmp_path / "in.parquet")
    mapping = Mapping(format="parquet", columns={"t": "time", "wx": "x", "wy": "y", "wz": "z"})
    q = pd.read_parquet(ingest_file(tmp_path / "in.parquet", mapping, tmp_path / "o.parquet").quarantine)
    assert q["raw_row"].tolist() == [1]
    assert json.loads(q["raw_text"].iloc[0]) == {"time": 1.0, "x": 99.0, "y": 0.0, "z": 0.2}


def test_a_mapped_column_named_twice_in_the_header_is_refused(tmp_path):
    raw = write(tmp_path / "g.csv", "t,wx,wx,wy,wz\n0,0.1,0.2,0,0.1\n")
    one_line_error(run_cli("ingest", raw, "--out", tmp_path / "o.parquet"), "'wx' more than once")


def test_an_unknown_canonical_name_in_col_is_refused(tmp_path):
    raw = write(tmp_path / "g.csv", "t,wx,wy,wz\n0,0.1,0,0.1\n")
    one_line_error(run_cli("ingest", raw, "--col", "foo=wx", "--out", tmp_path / "o.parquet"),
                   "--col foo=wx", "not a canonical column")


def test_a_16_bit_float_packet_field_is_refused(tmp_path):
    from spinsail.ingest.mapping import CcsdsField

    (tmp_path / "p.bin").write_bytes(bytes(6 + 8))
    mapping = Mapping(format="ccsds", columns={"t": "c", "wx": "x", "wy": "y", "wz": "z"},
                      ccsds_fields=(CcsdsField("c", "uint", 16), CcsdsField("x", "float", 16),
                                    CcsdsField("y", "int", 16), CcsdsField("z", "int", 16)))
    with pytest.raises(InputError, match="'x' is a 16-bit float"):
        ingest_file(tmp_path / "p.bin", mapping, tmp_path / "o.parquet")


# ---- never destroy the input; the pair as one unit ----------------------------------------------------


@pytest.mark.parametrize("how", ["same", "symlink", "hardlink", "relative"])
def test_an_output_that_is_the_input_is_refused(tmp_path, how, monkeypatch):
    raw = write(tmp_path / "same.csv", "t,wx,wy,wz\n0,0,0,0.1\n")
    before = raw.read_bytes()
    out = tmp_path / "out.parquet"
    if how == "same":
        out = raw
    elif how == "symlink":
        out.symlink_to(raw)
    elif how == "hardlink":
        os.link(raw, out)
    else:
        monkeypatch.chdir(tmp_path)
        out = Path("..") / tmp_path.name / "same.csv"
    one_line_error(run_cli("ingest", raw, "--out", out), "is the input file", "choose another output")
    assert raw.read_bytes() == before


def test_an_output_that_is_the_mapping_file_is_refused(tmp_path):
    raw = write(tmp_path / "g.csv", "t,wx,wy,wz\n0,0,0,0.1\n")
    mapping = write(tmp_path / "m.toml", "[dataset]\nsource = \"flight\"\n")
    before = mapping.read_bytes()
    one_line_error(run_cli("ingest", raw, "--mapping", mapping, "--out", mapping), "is the input file", "m.toml")
    assert mapping.read_bytes() == before


@pytest.mark.parametrize("make, needle", [
    (lambda p: p.mkdir(), "is a folder"),
    (lambda p: p.symlink_to(p), "a loop of symlinks"),
    (lambda p: p.symlink_to(p.with_name("gone")), "dangling"),
    (lambda p: os.mkfifo(p), "not a regular file"),
])
def test_raw_paths_that_are_not_files_say_what_they_are(tmp_path, make, needle):
    raw = tmp_path / "raw.csv"
    make(raw)
    one_line_error(run_cli("ingest", raw, "--out", tmp_path / "o.parquet"), "raw.csv", needle)


def test_an_output_folder_that_cannot_be_made_exits_2(tmp_path):
    raw = write(tmp_path / "g.csv", "t,wx,wy,wz\n0,0,0,0.1\n")
    (tmp_path / "file").write_text("x")
    one_line_error(run_cli("ingest", raw, "--out", tmp_path / "file" / "o.parquet"), "cannot be written")
    one_line_error(run_cli("ingest", raw, "--out", tmp_path), "is a folder")


def test_a_quarantine_path_that_is_the_input_is_refused(tmp_path):
    raw = write(tmp_path / "x.quarantine.parquet", "t,wx,wy,wz\n0,0,0,0.1\n")
    before = raw.read_bytes()
    with pytest.raises(InputError, match="is the input file"):
        ingest_file(raw, Mapping(), tmp_path / "x.parquet")
    assert raw.read_bytes() == before


def test_refuse_overwrite_of_inputs_passes_new_and_distinct_files(tmp_path):
    a = write(tmp_path / "a.txt", "a")
    b = write(tmp_path / "b.txt", "a")  # same bytes, another file
    refuse_overwrite_of_inputs(tmp_path / "new.txt", a)
    refuse_overwrite_of_inputs([b, tmp_path / "new.txt"], a)
    with pytest.raises(InputError, match="--spectrum"):
        refuse_overwrite_of_inputs([b, a], a, option="--spectrum")


def test_a_failed_reingest_leaves_the_previous_pair_intact(tmp_path, monkeypatch):
    good = write(tmp_path / "good.csv", "t,wx,wy,wz\n0,0.1,0,0\n1,x,0,0\n2,0.1,0,0\n")
    out = tmp_path / "o.parquet"
    ingest_file(good, Mapping(), out)
    pair = (out.read_bytes(), quarantine_path(out).read_bytes())
    # All rows bad: refused, nothing replaced.
    bad = write(tmp_path / "bad.csv", "t,wx,wy,wz\n0,a,0,0\n1,b,0,0\n")
    with pytest.raises(InputError, match="all 2 rows"):
        ingest_file(bad, Mapping(), out)
    assert (out.read_bytes(), quarantine_path(out).read_bytes()) == pair
    # The quarantine's write fails after the canonical file was written to its temporary.
    other = write(tmp_path / "other.csv", "t,wx,wy,wz\n0,0.2,0,0\n1,0.2,0,0\n")

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(raw_to_canonical, "_write_quarantine", broken)
    with pytest.raises(InputError, match="cannot be written .disk full.; nothing was written"):
        ingest_file(other, Mapping(), out)
    assert (out.read_bytes(), quarantine_path(out).read_bytes()) == pair
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "good.csv", "o.parquet",
                                                          "o.quarantine.parquet", "other.csv"]


def test_aem_xml_without_the_aem_xml_extra_names_it(tmp_path, monkeypatch):
    # ccsds-ndm (GPL-3.0) is the optional extra aem-xml: without it, one line saying how to install it.
    t, rates = _states(6)
    (tmp_path / "a.xml").write_text(_xml_v2(t, rates))
    (tmp_path / "a.aem").write_text(_kvn_v2([{"t": t, "rates": rates}]))
    for name in [m for m in list(sys.modules) if m == "ccsds_ndm" or m.startswith("ccsds_ndm.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "ccsds_ndm", None)  # `import ccsds_ndm` raises ImportError
    result = run_cli("ingest", tmp_path / "a.xml", "--format", "ccsds-aem", "--out", tmp_path / "x.parquet")
    one_line_error(result, "a.xml", "ccsds-ndm", "pip install 'spinsail[aem-xml]'")
    assert not (tmp_path / "x.parquet").exists()
    # KVN needs no extra
    ingest_file(tmp_path / "a.aem", Mapping(format="ccsds-aem"), tmp_path / "k.parquet")


# ---- delimiters ------------------------------------------------------------------------------------


@pytest.mark.parametrize("delimiter, sep", [(";", ";"), ("|", "|"), ("§", "§"), ("tab", "\t"), ("comma", ","),
                                            ("space", "  ")])
def test_any_one_character_delimiter_reads_the_export(tmp_path, delimiter, sep):
    rows = [("t", "wx", "wy", "wz"), ("0", "0.1", "0", "0.26"), ("1", "x", "0", "0.26"), ("2", "0.3", "0", "0.26")]
    raw = tmp_path / "g.txt"
    raw.write_text("\n".join(sep.join(r) for r in rows) + "\n", encoding="utf-8")
    mapping = write(tmp_path / "m.toml", f"[file]\ndelimiter = {delimiter!r}\n".replace("'", '"'))
    result = run_cli("ingest", raw, "--mapping", mapping, "--out", tmp_path / "o.parquet")
    assert result.exit_code == 0, result.output
    frame, _ = read_telemetry(tmp_path / "o.parquet")
    np.testing.assert_array_equal(frame["wx"], [0.1, 0.3])
    q = pd.read_parquet(quarantine_path(tmp_path / "o.parquet"))
    assert q["raw_row"].tolist() == [3] and "not a number" in q["reason"].iloc[0]
    # the command line takes the same
    result = run_cli("ingest", raw, "--delimiter", delimiter, "--out", tmp_path / "c.parquet")
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize("value, needle", [('""', "is empty"), ('";;"', "2 characters long"),
                                           ('"\\n"', "line break"), ("'\"'", "quote character"),
                                           ('"5"', "part of numbers"), ('"\\u0001"', "control character"),
                                           ("1", "expected a string")])
def test_a_delimiter_that_cannot_separate_fields_exits_2_naming_the_key(tmp_path, value, needle):
    raw = write(tmp_path / "g.csv", "t,wx,wy,wz\n0,0,0,0.2\n")
    mapping = write(tmp_path / "m.toml", f"[file]\ndelimiter = {value}\n")
    line = one_line_error(run_cli("ingest", raw, "--mapping", mapping, "--out", tmp_path / "o.parquet"),
                          "m.toml", "file.delimiter", needle, "tab, space")
    assert 'give one character (e.g. ";"' in line
    one_line_error(run_cli("ingest", raw, "--delimiter", ";;", "--out", tmp_path / "o.parquet"),
                   "--delimiter", "2 characters long")


@pytest.mark.parametrize("value", ["", ";;", "\n", '"', "5", "\x01"])
def test_the_option_and_the_mapping_judge_a_delimiter_alike(tmp_path, value):
    raw = write(tmp_path / "g.csv", "t,wx,wy,wz\n0,0,0,0.2\n1,0,0,0.2\n")
    mapping = tmp_path / "m.toml"
    mapping.write_text(tomli_w.dumps({"file": {"delimiter": value}}), encoding="utf-8")
    by_mapping = run_cli("ingest", raw, "--mapping", mapping, "--out", tmp_path / "m.parquet")
    by_option = run_cli("ingest", raw, "--delimiter", value, "--out", tmp_path / "o.parquet")
    said = [one_line_error(r, where).split(where, 1)[1] for r, where in ((by_mapping, "file.delimiter"),
                                                                        (by_option, "--delimiter"))]
    assert said[0] == said[1]


def test_a_delimiter_that_is_the_comment_marker_or_splits_iso_time_is_refused(tmp_path):
    raw = write(tmp_path / "g.csv", "t,wx,wy,wz\n0,0,0,0.2\n")
    mapping = write(tmp_path / "m.toml", '[file]\ndelimiter = ";"\ncomment = ";"\n')
    one_line_error(run_cli("ingest", raw, "--mapping", mapping, "--out", tmp_path / "o.parquet"),
                   "m.toml", "comment marker")
    one_line_error(run_cli("ingest", raw, "--delimiter", ":", "--time-format", "iso8601",
                           "--out", tmp_path / "o.parquet"), "ISO 8601")
