"""The one writer and reader per product format (spinsail.core.products): the bytes they write.

Every product that moved onto these writers must come out byte for byte as before: the
golden tables are rewritten through them and compared with the committed files, and
representative products are compared with the formatting code they replaced (kept here,
verbatim, as the reference).
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from spinsail.core import products, telemetry
from spinsail.core.errors import InputError
from spinsail.core.provenance import provenance
from spinsail.pipeline.analysis import chain
from spinsail.pipeline.analysis.events import Event, load_catalogue, render_catalogue, write_catalogue
from spinsail.pipeline.compare import fmmtables, tables, verdict
from spinsail.sim import fmm

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = sorted((ROOT / "outputs" / "golden").glob("*/"))


# ---- the formatting the writers replaced (reference) ---------------------------------------------

def old_fmm_csv_text(rows):
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def old_render_catalogue(events, header):
    lines = [f"# {line}" for line in header.splitlines()]
    for e in events:
        lines += ["", "[[event]]", f'name = "{e.name}"', f'kind = "{e.kind}"']
        lines.append(f'utc = "{e.utc}"' if e.t_s is None else f"t = {e.t_s!r}")
        lines += [f"window_start_s = {e.window_start_s!r}", f"window_duration_s = {e.window_duration_s!r}",
                  f'axis = "{e.axis}"']
        if e.telemetry:
            lines.append(f'telemetry = "{e.telemetry}"')
    return "\n".join(lines) + "\n"


def _peaks() -> tuple[pd.DataFrame, dict]:
    table = pd.DataFrame({"rank": [1, 2, 3], "f_hz": [0.0371000553412, 0.06254647531, 1.0 / 3.0],
                          "f_norm": [0.889595707411, 1.4997572219, 7.99], "amplitude": [4.2e-3, 1.2e-4, 9.4e-5],
                          "prominence": [4.1e-3, 1.1e-4, 9.0e-5], "f_unc_hz": [1.27e-7, math.nan, 3.76e-6]})
    units = {"rank": "1 (1 = highest)", "f_hz": "Hz", "f_norm": "1 (f / f_spin)", "amplitude": "rad/s",
             "prominence": "rad/s", "f_unc_hz": "Hz (1 sigma)"}
    doc = products.json_safe({"product": "peaks", "source": "surrogate", "notes": None, "spectrum_file": "s.parquet",
                              "axis": "wx", "method": "fft", "spin_rate_hz": 0.0417044001, "resolution_hz": 1e-4,
                              "event": None, "columns": units, "peaks": table.to_dict(orient="records"),
                              "modes": None})
    return table, doc


# ---- golden tables through the writers -------------------------------------------------------------

def test_both_golden_sets_are_compared():
    assert [p.name for p in GOLDEN] == ["ci", "full"]


@pytest.mark.parametrize("golden", GOLDEN, ids=lambda p: p.name)
def test_table2_written_now_is_the_golden_file(tmp_path, golden):
    csv_path, md_path = fmmtables.write_table2(fmm.fit_table2(), tmp_path)
    assert csv_path.read_bytes() == (golden / "table2_fmm.csv").read_bytes()
    assert md_path.read_text(encoding="utf-8").startswith("# Table 2 reproduced by the FMM\n")


@pytest.mark.parametrize("golden", GOLDEN, ids=lambda p: p.name)
def test_golden_comparison_tables_read_and_written_again_are_unchanged(tmp_path, golden):
    for name in ("table3_deployment", "table4_reorientation"):
        frame, _ = tables.read_table(golden / f"{name}.csv")
        csv_path, md_path = tables.write_table(frame, tmp_path / name, "caption")
        assert csv_path.read_bytes() == (golden / f"{name}.csv").read_bytes(), name
        assert md_path.read_text(encoding="utf-8").splitlines()[0] == "caption"
        assert tables.read_table(csv_path)[1] == "caption"


@pytest.mark.parametrize("golden", GOLDEN, ids=lambda p: p.name)
def test_golden_ensemble_and_tolerance_tables_written_again_are_unchanged(tmp_path, golden):
    for name in ("ensemble_deployment.csv", "ensemble_reorientation.csv"):
        text = (golden / name).read_text(encoding="utf-8")
        frame = products.read_csv(golden / name, kind="an ensemble table", hint="")
        out = products.write_csv(tmp_path / name, frame, header_comment=text.splitlines()[0].removeprefix("# "))
        assert out.read_bytes() == (golden / name).read_bytes(), name
    frame = products.read_csv(golden / "tolerances.csv", kind="a tolerances table", hint="")
    out = products.write_csv(tmp_path / "tolerances.csv", frame, float_format="%.6g")
    assert out.read_bytes() == (golden / "tolerances.csv").read_bytes()


# ---- products against the formatting they replaced --------------------------------------------------

def test_peaks_csv_and_json_are_written_as_before(tmp_path):
    table, doc = _peaks()
    old_csv = (f"# spinsail peaks of wx (SURROGATE telemetry (simulated, not measured), source surrogate), "
               f"spin {doc['spin_rate_hz']:.6g} Hz\n"
               "# units: " + ", ".join(f"{k} [{v}]" for k, v in doc["columns"].items()) + "\n"
               + table.to_csv(index=False, float_format="%.9g", lineterminator="\n"))
    assert chain.write_peaks(table, doc, tmp_path / "p.csv").read_text(encoding="utf-8") == old_csv
    # as before, with the provenance block beside the other keys
    old_json = json.dumps({**doc, "provenance": provenance()}, indent=2, sort_keys=True) + "\n"
    assert chain.write_peaks(table, doc, tmp_path / "p.json").read_text(encoding="utf-8") == old_json
    frame, back = chain.read_peaks(tmp_path / "p.json")
    assert {k: v for k, v in back.items() if k != "provenance"} == doc and list(frame["rank"]) == [1, 2, 3]


def test_verdict_csv_is_written_as_before():
    frame = pd.DataFrame({c: [np.nan, np.nan] for c in verdict.VERDICT_COLUMNS})
    frame["telemetry_source"] = ["surrogate", "surrogate"]
    frame["mode"] = ["B0", "B1"]
    frame["telemetry_f_norm"] = [0.889595707411, 1.4997572219]
    for c in verdict.VERDICT_COLUMNS:
        if c.endswith("_verdict"):
            frame[c] = ["consistent", "no peak"]
    old = ("# spinsail verdict per mode; telemetry: SURROGATE telemetry (simulated, not measured) (source surrogate); "
           "telemetry_*: its peaks; paper_flight_f_norm: the paper's published flight values\n"
           + frame[list(verdict.VERDICT_COLUMNS)].to_csv(index=False, float_format="%.10g", lineterminator="\n"))
    assert verdict.to_csv_text(frame) == old


@pytest.mark.parametrize("spin_hz", [None, 0.04])
def test_fmm_mode_sweep_with_unstable_rows_is_written_as_before(tmp_path, spin_hz):
    rows = fmmtables.mode_sweep(1.39, 15.15, 12, spin_hz) + fmmtables.mode_sweep(0.5, 0.2, 3, spin_hz)
    assert any(r["b0_over_fspin"] is None for r in rows)  # the unstable rows: empty cells
    old = old_fmm_csv_text([{k: ("" if v is None else v) for k, v in r.items()} for r in rows])
    assert fmmtables.write_mode_sweep(rows, tmp_path / "fmm_sweep.csv").read_text(encoding="utf-8") == old


def test_catalogues_are_written_as_before(tmp_path):
    events = load_catalogue(ROOT / "data" / "ikaros" / "events.toml")
    events.append(Event(name="detected_1", kind="other", utc=None, t_s=6120.5, window_start_s=-60.0,
                        window_duration_s=3600.0, axis="wy", telemetry=None))
    header = "Events detected by spinsail events detect in t.parquet (source surrogate).\nWindow: start offset."
    for chosen in (events, []):
        path = write_catalogue(tmp_path / "cat.toml", chosen, header)
        assert path.read_text(encoding="utf-8") == old_render_catalogue(chosen, header)
        assert render_catalogue(chosen, header) == old_render_catalogue(chosen, header)
    assert [e.name for e in load_catalogue(write_catalogue(tmp_path / "c.toml", events, header))] == \
        [e.name for e in events]


# ---- the writers' and readers' own rules ------------------------------------------------------------

def test_csv_lines_end_with_newline_and_comments_come_first(tmp_path):
    frame = pd.DataFrame({"a": [1.0, math.nan], "b": ["x", "y, z"]})
    text = products.write_csv(tmp_path / "t.csv", frame, header_comment="one\ntwo").read_bytes()
    assert text == b'# one\n# two\na,b\n1,x\n,"y, z"\n'
    exact = products.csv_text(pd.DataFrame({"a": [0.1, 1.0 / 3.0]}), float_format=products.exact_float)
    assert exact == "a\n0.1\n0.3333333333333333\n"


def test_json_writer_refuses_nan_and_a_document_of_another_product(tmp_path):
    with pytest.raises(ValueError, match="cannot be written as JSON"):
        products.write_json(tmp_path / "p.json", {"x": math.nan}, kind="peaks")
    with pytest.raises(ValueError, match="'window' product"):
        products.write_json(tmp_path / "p.json", {"product": "window"}, kind="peaks")
    assert not (tmp_path / "p.json").exists()
    out = products.write_json(tmp_path / "r.json", {"b": math.nan, "a": 1}, kind="sweep result", indent=1,
                              sort_keys=False, allow_nan=True, final_newline=False)
    assert out.read_text(encoding="utf-8") == '{\n "b": NaN,\n "a": 1\n}'


@pytest.mark.parametrize("content, message", [
    (b"\xff\xfe{}", "not UTF-8 JSON"),
    (b"{not json", "is not JSON"),
    (b'{"product": "window"}', "not a peaks file (window)"),
    (b"[1, 2]", "not a peaks file (not a JSON object)"),
])
def test_json_reader_is_strict(tmp_path, content, message):
    path = tmp_path / "p.json"
    path.write_bytes(content)
    with pytest.raises(InputError, match=re.escape(message)):
        products.read_json(path, kind="peaks", hint="make it again", product="peaks")


def test_csv_and_markdown_readers_are_strict(tmp_path):
    with pytest.raises(InputError, match="no such product file"):
        products.read_csv(tmp_path / "none.csv", kind="a table", hint="h")
    path = tmp_path / "t.csv"
    path.write_text("a,b\n1,NA\n", encoding="utf-8")
    with pytest.raises(InputError, match="not a table \\(no column 'c'\\); make it"):
        products.read_csv(path, kind="a table", hint="make it", columns=("a", "c"))
    assert products.read_csv(path, kind="a table", hint="", missing="empty")["b"].tolist() == ["NA"]
    assert products.read_csv(path, kind="a table", hint="", missing="none")["a"].tolist() == ["1"]
    assert math.isnan(products.read_csv(path, kind="a table", hint="")["b"].iloc[0])
    with pytest.raises(ValueError, match="ends with a newline"):
        products.write_markdown(tmp_path / "t.md", "no newline")
    (tmp_path / "bad.md").write_bytes(b"\xff\xfe")
    with pytest.raises(InputError, match="cannot be read as a caption"):
        products.read_markdown(tmp_path / "bad.md", kind="a caption", hint="h")


def test_toml_writer_reads_back_through_the_strict_reader(tmp_path):
    from spinsail.core.tomlfile import read_toml

    doc = {"sail": {"name": 'quote " and \\ backslash', "radius_m": 7.07}, "event": [{"t": 1.5}, {"t": 2.0}]}
    path = products.write_toml(tmp_path / "c.toml", doc, header_comment="made here")
    assert path.read_text(encoding="utf-8").startswith("# made here\n\n")
    assert read_toml(path, "config") == doc


def test_json_writer_reproduces_the_campaign_stamps_layout(tmp_path):
    """The campaign runner's stamps (one key a line, sorted, a final newline) can move onto write_json as they are."""
    key = {"version": 1, "kind": "window", "code": "ab" * 32, "params": {"start_s": 6120.0, "axis": "wx"},
           "inputs": [["tel.parquet", "cd" * 32]]}
    old = json.dumps(key, indent=1, sort_keys=True) + "\n"
    assert products.write_json(tmp_path / ".w.stamp.json", key, kind="stamp", indent=1).read_text() == old


def test_html_writer_writes_a_whole_page_only(tmp_path):
    page = "<!DOCTYPE html>\n<html><body>é</body></html>\n"
    assert products.write_html(tmp_path / "r.html", page).read_bytes() == page.encode("utf-8")
    with pytest.raises(ValueError, match="DOCTYPE"):
        products.write_html(tmp_path / "part.html", "<p>a fragment</p>")


@pytest.mark.parametrize("where", ["spinsail metadata", "pandas metadata", "a column's unit"])
def test_parquet_metadata_that_is_not_utf8_is_named_with_its_file(tmp_path, where):
    import pyarrow as pa
    import pyarrow.parquet as pq

    frame = pd.DataFrame({"t": np.arange(4.0), "wx": np.zeros(4), "wy": np.zeros(4), "wz": np.full(4, 0.2)})
    meta = telemetry.make_metadata(frame, source="mpm", spacecraft="demo", epoch_utc=None)
    good = telemetry.write_telemetry(frame, meta, tmp_path / "good.parquet")
    table = pq.read_table(good)
    schema_meta = dict(table.schema.metadata)
    if where == "a column's unit":
        fields = [f.with_metadata({b"unit": b"\xff"}) if f.name == "wx" else f for f in table.schema]
        table = pa.table(table.columns, schema=pa.schema(fields, metadata=schema_meta))
        read = products.column_units
    else:
        key = b"spinsail" if where == "spinsail metadata" else b"pandas"
        table = table.replace_schema_metadata({**schema_meta, key: b"\xff" + schema_meta.get(key, b"{}")})
        read = telemetry.read_telemetry
    pq.write_table(table, tmp_path / "bad.parquet")
    with pytest.raises(InputError) as err:
        read(tmp_path / "bad.parquet")
    assert str(err.value).startswith(f"{tmp_path / 'bad.parquet'}: ") and "UTF-8" in str(err.value), err.value
