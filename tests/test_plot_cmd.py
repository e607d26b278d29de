"""`spinsail plot FILE`: a quick look at every kind of product, and a clear refusal of the rest."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from spinsail.core.products import write_parquet
from spinsail.pipeline.cli import main
from spinsail.pipeline.report.quicklook import KINDS
from spinsail.sim import surrogate
from spinsail.sim.mpm.stage import DIAGNOSTICS_COLUMNS, DIAGNOSTICS_PRODUCT


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """One file of every kind spinsail plot draws, made by the commands a user runs."""
    d = tmp_path_factory.mktemp("plot")
    t = np.arange(4000) * 0.5
    wx = 0.01 * np.sin(2 * np.pi * 0.11 * t)
    flag = ((t > 100) & (t < 103)).astype(int)
    (d / "g.csv").write_text("t,wx,wy,wz,thruster_flag\n" + "".join(
        f"{a!r},{b!r},{c!r},0.26,{f}\n" for a, b, c, f in zip(t.tolist(), wx.tolist(), (0.5 * wx).tolist(), flag)))
    files = {"telemetry": d / "tel.parquet", "window": d / "win.parquet", "spectrum": d / "spec.parquet",
             "peaks": d / "peaks.json", "mpm diagnostics": d / "run.diag.parquet"}
    assert run("ingest", d / "g.csv", "--out", files["telemetry"]).exit_code == 0
    assert run("window", files["telemetry"], "--start-s", 200, "--duration-s", 1500, "--out", files["window"]).exit_code == 0
    assert run("spectrum", files["window"], "--out", files["spectrum"]).exit_code == 0
    assert run("peaks", files["spectrum"], "--out", files["peaks"]).exit_code == 0
    diag = pd.DataFrame({name: np.linspace(0.0, 1.0, 5) for name in DIAGNOSTICS_COLUMNS})
    write_parquet(diag, {"product": DIAGNOSTICS_PRODUCT, "status": "complete"}, files["mpm diagnostics"],
                  DIAGNOSTICS_COLUMNS)
    long = surrogate.write_long_record(d / "long.parquet", surrogate.LongRecordSpec(duration_s=40_000.0))
    assert run("track", long, "--out-dir", d / "tracks").exit_code == 0
    files["tracks"] = d / "tracks" / "long.tracks.parquet"
    return files


@pytest.mark.parametrize("kind", list(KINDS))
def test_every_kind_of_product_is_drawn_and_named_in_the_json(made, kind, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = run("plot", made[kind], "--json")
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    assert doc["kind"] == kind
    png = tmp_path / doc["plot"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.parent == tmp_path  # the default: the current folder, not beside the input


def test_plot_refuses_what_it_cannot_draw_naming_the_file(made, tmp_path):
    quarantine = made["telemetry"].with_name("tel.quarantine.parquet")
    res = run("plot", quarantine, "--out", tmp_path / "q.png")
    assert res.exit_code == 2 and "quarantine" in res.output and "spinsail plot does not draw" in res.output
    assert not (tmp_path / "q.png").exists()
    res = run("plot", made["spectrum"], "--out", tmp_path / "q.parquet")
    assert res.exit_code == 2 and "give a .png file" in res.output
    res = run("plot", tmp_path / "none.parquet")
    assert res.exit_code == 2 and "none.parquet" in res.output
