"""Every product says how it was made (software, day, machine, preset), and that never makes it stale."""

from __future__ import annotations

import datetime
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from spinsail.core import products, provenance
from spinsail.core.telemetry import make_metadata, write_telemetry
from spinsail.pipeline.orchestration.runner import Runner, Stage, why_stale


def _telemetry(path: Path) -> Path:
    t = np.arange(0.0, 100.0, 1.0)
    frame = pd.DataFrame({"t": t, "wx": 1e-3 * np.sin(0.3 * t), "wy": 1e-3 * np.cos(0.3 * t),
                          "wz": np.full_like(t, 0.15)})
    write_telemetry(frame, make_metadata(frame, source="surrogate", spacecraft="demo", epoch_utc=None), path)
    return path


def _metadata(path: Path) -> dict:
    return json.loads(pq.read_schema(path).metadata[products.METADATA_KEY])


def test_a_parquet_product_carries_versions_day_machine_and_preset(tmp_path):
    with provenance.run_preset("ci"):
        block = _metadata(_telemetry(tmp_path / "t.parquet"))["provenance"]
    assert set(block["libraries"]) == {"numpy", "scipy", "numba", "pyarrow"}
    assert block["libraries"]["numpy"] == np.__version__
    assert block["spinsail"] and block["machine"]["platform"] and block["machine"]["cpu"]
    assert block["preset"] == "ci"
    assert block["run_date_utc"] == datetime.datetime.now(datetime.timezone.utc).date().isoformat()
    assert _metadata(_telemetry(tmp_path / "u.parquet"))["provenance"]["preset"] is None  # outside a run


def test_a_peaks_json_carries_the_block_and_other_json_products_do_not(tmp_path):
    products.write_json(tmp_path / "p.json", {"product": "peaks", "peaks": []}, kind="peaks")
    products.write_json(tmp_path / "r.json", {"run_id": 1}, kind="sweep result")
    assert "provenance" in json.loads((tmp_path / "p.json").read_text())
    assert "provenance" not in json.loads((tmp_path / "r.json").read_text())


def test_a_product_written_on_another_day_has_the_same_content_digest(tmp_path, monkeypatch):
    first = _telemetry(tmp_path / "a.parquet")
    later = provenance.provenance(today=datetime.date(2031, 1, 2))
    monkeypatch.setattr(products, "provenance", lambda: later)
    second = _telemetry(tmp_path / "b.parquet")
    assert first.read_bytes() != second.read_bytes()
    assert products.content_digest(first) == products.content_digest(second)
    frame = pd.read_parquet(second)
    frame.loc[3, "wx"] = 0.5
    write_telemetry(frame, make_metadata(frame, source="surrogate", spacecraft="demo", epoch_utc=None), second)
    assert products.content_digest(first) != products.content_digest(second)


def copy_rows(source: Path, dest: Path) -> None:
    """A stage function for the tests: ``dest`` holds the rows of the telemetry ``source``."""
    dest.write_text(str(len(pd.read_parquet(source))), encoding="utf-8")


def test_an_input_rewritten_on_another_day_leaves_its_reader_up_to_date(tmp_path, monkeypatch):
    source = _telemetry(tmp_path / "t.parquet")
    stage = Stage("rows", "rows", copy_rows, {"source": source, "dest": tmp_path / "rows.txt"}, (source,),
                  (tmp_path / "rows.txt",), {})
    Runner().run([stage], workers=1)
    assert why_stale(stage) is None
    later = provenance.provenance(today=datetime.date(2031, 1, 2))
    monkeypatch.setattr(products, "provenance", lambda: later)
    _telemetry(source)
    assert json.loads(pq.read_schema(source).metadata[b"spinsail"])["provenance"]["run_date_utc"] == "2031-01-02"
    assert why_stale(stage) is None


def test_the_runner_records_its_preset_in_the_products_it_makes(tmp_path):
    stage = Stage("telemetry", "telemetry", _telemetry, {"path": tmp_path / "t.parquet"}, (),
                  (tmp_path / "t.parquet",), {})
    Runner(preset="ci").run([stage], workers=1)
    assert _metadata(tmp_path / "t.parquet")["provenance"]["preset"] == "ci"
