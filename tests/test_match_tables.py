"""Matching peaks to FMM modes, the paper-shaped tables, and the golden-table check."""

from __future__ import annotations

import numpy as np
import pandas as pd

from spinsail.pipeline.check import compare_tables
from spinsail.pipeline.match import UNMATCHED, assign_modes
from spinsail.pipeline.published import DEPLOYMENT, REORIENTATION
from spinsail.pipeline.tables import TABLE_COLUMNS, fmm_rows, peak_rows, to_csv_text, to_markdown

PAPER_MODES = {"B0": 0.884, "B1": 1.50, "B2": 1.99}


def test_published_table4_normalisation_is_the_corrected_one():
    # docs/model.md section 4: the printed 0.198 etc. are a factor of ten off; f / f_spin must hold.
    for event in (DEPLOYMENT, REORIENTATION):
        for p in event.peaks:
            assert abs(p.f_hz / event.spin_rate_hz - p.f_norm) < 0.006, p


def test_paper_flight_and_mpm_peaks_match_the_modes_the_paper_names():
    for event in (DEPLOYMENT, REORIENTATION):
        f = np.array([p.f_norm for p in event.peaks])
        labels, dev = assign_modes(f, PAPER_MODES)
        assert list(labels) == [p.mode for p in event.peaks]
        assert np.all(np.abs(dev) < 5.5)  # flight 1.58 vs B1 1.50 is the widest, 5.3 %


def test_peak_far_from_every_mode_is_unmatched():
    labels, dev = assign_modes(np.array([0.5, 1.2, 3.0]), PAPER_MODES, tolerance=0.05)
    assert list(labels) == [UNMATCHED] * 3
    assert np.isnan(dev).all()


def test_nearest_mode_wins_and_deviation_is_signed():
    labels, dev = assign_modes(np.array([0.878, 1.58]), PAPER_MODES, tolerance=0.06)
    assert list(labels) == ["B0", "B1"]
    np.testing.assert_allclose(dev, [100 * (0.878 - 0.884) / 0.884, 100 * (1.58 - 1.5) / 1.5])


def _peaks(f_hz, spin):
    f_hz = np.asarray(f_hz, dtype=float)
    return pd.DataFrame({"rank": np.arange(1, f_hz.size + 1), "f_hz": f_hz, "f_norm": f_hz / spin,
                         "amplitude": 1e-3 / np.arange(1, f_hz.size + 1), "prominence": 1e-4,
                         "f_unc_hz": 1e-5})


def _table4(f_hz):
    spin = REORIENTATION.spin_rate_hz
    rows = peak_rows("reorientation", "surrogate", _peaks(f_hz, spin), spin, PAPER_MODES, REORIENTATION, 2)
    return pd.concat([rows, fmm_rows("reorientation", PAPER_MODES, spin, PAPER_MODES)], ignore_index=True)


def test_table_rows_compare_with_the_papers_peak_of_the_same_mode():
    table = _table4([0.0490, 0.0390, 0.0218])
    assert list(table.columns) == list(TABLE_COLUMNS)
    first = table.iloc[0]
    assert first["mode"] == "B2" and first["paper_f_hz"] == 0.0488
    np.testing.assert_allclose(first["dev_from_paper_pct"], 100 * (0.0490 - 0.0488) / 0.0488)
    assert len(table) == 2 + 3  # two peaks asked for, three FMM modes
    # an MPM run whose highest peak is B2 is compared with the paper's MPM B2 (its second peak)
    spin = REORIENTATION.spin_rate_hz
    mpm = peak_rows("reorientation", "mpm", _peaks([0.0490, 0.0372], spin), spin, PAPER_MODES, REORIENTATION, 2)
    assert list(mpm["mode"]) == ["B2", "B1"] and list(mpm["paper_f_hz"]) == [0.0469, 0.0371]
    md = to_markdown(table, "Table 4 (SURROGATE telemetry)")
    assert md.startswith("Table 4 (SURROGATE telemetry)") and "| f_hz [Hz] |" in md


def test_check_passes_on_identical_tables_and_fails_on_a_moved_peak():
    golden = pd.read_csv(pd.io.common.StringIO(to_csv_text(_table4([0.0490, 0.0390]))))
    same = pd.read_csv(pd.io.common.StringIO(to_csv_text(_table4([0.0490, 0.0390]))))
    assert compare_tables(golden, same, "t4") == []
    moved = pd.read_csv(pd.io.common.StringIO(to_csv_text(_table4([0.0490, 0.0392]))))
    diffs = compare_tables(golden, moved, "t4")
    cols = {d.column for d in diffs}
    assert "f_hz" in cols and "f_norm" in cols
    assert any("rank=2" in str(d) for d in diffs)


def test_check_reports_a_peak_that_changes_mode_as_missing_and_new_rows():
    golden = pd.read_csv(pd.io.common.StringIO(to_csv_text(_table4([0.0490, 0.0390]))))
    relabelled = pd.read_csv(pd.io.common.StringIO(to_csv_text(_table4([0.0490, 0.0300]))))
    kinds = {d.new for d in compare_tables(golden, relabelled, "t4")}
    assert {"missing", "new row"} <= kinds


def test_spinsail_check_exits_1_with_a_readable_diff_on_a_perturbed_table(tmp_path):
    from click.testing import CliRunner

    from spinsail.pipeline.cli import main

    golden, new = tmp_path / "golden", tmp_path / "new"
    golden.mkdir()
    new.mkdir()
    (golden / "table4_reorientation.csv").write_text(to_csv_text(_table4([0.0490, 0.0390])))
    (new / "table4_reorientation.csv").write_text(to_csv_text(_table4([0.0490, 0.0390])))
    ok = CliRunner().invoke(main, ["check", "--tables", str(new), "--golden", str(golden)])
    assert ok.exit_code == 0, ok.output
    assert "all golden values reproduced" in ok.output
    (new / "table4_reorientation.csv").write_text(to_csv_text(_table4([0.0490, 0.0393])))
    bad = CliRunner().invoke(main, ["check", "--tables", str(new), "--golden", str(golden)])
    assert bad.exit_code == 1
    assert "table4_reorientation.csv [event=reorientation, source=surrogate, rank=2, mode=B1] f_hz" in bad.output
    missing = CliRunner().invoke(main, ["check", "--tables", str(tmp_path / "none"), "--golden", str(golden)])
    assert missing.exit_code == 2
