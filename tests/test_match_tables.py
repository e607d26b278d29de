"""Matching peaks to FMM modes, the paper-shaped tables, and the golden-table check."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from spinsail.pipeline.campaign.campaign import load_campaign
from spinsail.pipeline.compare.check import compare_tables
from spinsail.pipeline.compare.match import UNMATCHED, assign_modes, model_rows, peak_rows
from spinsail.pipeline.compare.tables import TABLE_COLUMNS, to_csv_text, to_markdown

PAPER_MODES = {"B0": 0.884, "B1": 1.50, "B2": 1.99}
IKAROS = load_campaign(Path(__file__).resolve().parents[1] / "data" / "ikaros" / "campaign.toml")
DEPLOYMENT, REORIENTATION = IKAROS.event("deployment"), IKAROS.event("reorientation")
SPIN_HZ = {"deployment": 0.0417, "reorientation": 0.0247}  # the paper's spin rates (Table 4's corrected)


def _published_peaks(event):
    return [r for r in event.references if r.source != "fmm"]


def test_published_table4_normalisation_is_the_corrected_one():
    # The paper prints 0.198 etc., a factor of ten off; f / f_spin must hold for the campaign's values.
    for event in (DEPLOYMENT, REORIENTATION):
        for r in _published_peaks(event):
            assert abs(r.f_hz / SPIN_HZ[event.name] - r.f_norm) < 0.006, r


def test_paper_flight_and_mpm_peaks_match_the_modes_the_paper_names():
    for event in (DEPLOYMENT, REORIENTATION):
        refs = _published_peaks(event)
        a = assign_modes(np.array([r.f_norm for r in refs]), PAPER_MODES)
        assert list(a.labels) == [r.mode for r in refs]
        assert np.all(np.abs(a.deviation_pct) < 5.5)  # flight 1.58 vs B1 1.50 is the widest, 5.3 %


def test_peak_far_from_every_mode_is_unmatched():
    a = assign_modes(np.array([0.5, 1.2, 3.0]), PAPER_MODES, tolerance=0.05)
    assert list(a.labels) == [UNMATCHED] * 3
    assert np.isnan(a.deviation_pct).all()
    assert a.chosen == {"B0": None, "B1": None, "B2": None}


def test_nearest_mode_wins_and_deviation_is_signed():
    a = assign_modes(np.array([0.878, 1.58]), PAPER_MODES, tolerance=0.06)
    assert list(a.labels) == ["B0", "B1"]
    np.testing.assert_allclose(a.deviation_pct, [100 * (0.878 - 0.884) / 0.884, 100 * (1.58 - 1.5) / 1.5])


def test_strategy_picks_the_closest_or_the_highest_of_the_peaks_of_one_mode():
    # Two peaks near B1: a weak one right on it and a strong one 3 % away.
    f = np.array([1.50, 1.545, 0.88])
    amp = np.array([1e-5, 1e-3, 5e-4])
    nearest = assign_modes(f, PAPER_MODES, amplitude=amp, strategy="nearest")
    highest = assign_modes(f, PAPER_MODES, amplitude=amp, strategy="highest")
    assert list(nearest.labels) == list(highest.labels) == ["B1", "B1", "B0"]
    assert nearest.chosen == {"B0": 2, "B1": 0, "B2": None}
    assert highest.chosen == {"B0": 2, "B1": 1, "B2": None}
    assert highest.mode_f_norm(f)["B1"] == 1.545
    with pytest.raises(ValueError, match="amplitude"):
        assign_modes(f, PAPER_MODES, strategy="highest")


def _peaks(f_hz, spin):
    f_hz = np.asarray(f_hz, dtype=float)
    return pd.DataFrame({"rank": np.arange(1, f_hz.size + 1), "f_hz": f_hz, "f_norm": f_hz / spin,
                         "amplitude": 1e-3 / np.arange(1, f_hz.size + 1), "prominence": 1e-4,
                         "f_unc_hz": 1e-5})


def _table4(f_hz):
    spin = SPIN_HZ["reorientation"]
    rows = peak_rows("reorientation", "surrogate", _peaks(f_hz, spin), spin, PAPER_MODES,
                     REORIENTATION.references, 2)
    return pd.concat([rows, model_rows("reorientation", PAPER_MODES, spin, REORIENTATION.references)],
                     ignore_index=True)


def test_table_rows_compare_with_the_papers_peak_of_the_same_mode():
    table = _table4([0.0490, 0.0390, 0.0218])
    assert list(table.columns) == list(TABLE_COLUMNS)
    first = table.iloc[0]
    assert first["mode"] == "B2" and first["paper_f_hz"] == 0.0488
    np.testing.assert_allclose(first["dev_from_paper_pct"], 100 * (0.0490 - 0.0488) / 0.0488)
    assert len(table) == 2 + 3  # two peaks asked for, three FMM modes
    # an MPM run whose highest peak is B2 is compared with the paper's MPM B2 (its second peak)
    spin = SPIN_HZ["reorientation"]
    mpm = peak_rows("reorientation", "mpm", _peaks([0.0490, 0.0372], spin), spin, PAPER_MODES,
                    REORIENTATION.references, 2)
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
    assert any("source=surrogate, mode=B1" in str(d) for d in diffs)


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
    assert "table4_reorientation.csv [event=reorientation, source=surrogate, mode=B1] f_hz" in bad.output
    missing = CliRunner().invoke(main, ["check", "--tables", str(tmp_path / "none"), "--golden", str(golden)])
    assert missing.exit_code == 2


def _mpm_table(b1_f_hz: float, b2_f_hz: float, amps=(2.0e-3, 1.999e-3)) -> pd.DataFrame:
    """A reorientation table whose MPM rows are two near-equal peaks (B2 higher, B1 a hair lower)."""
    spin = SPIN_HZ["reorientation"]
    peaks = pd.DataFrame({"f_hz": [b2_f_hz, b1_f_hz], "f_norm": np.array([b2_f_hz, b1_f_hz]) / spin,
                          "amplitude": list(amps), "prominence": 1e-4, "f_unc_hz": 6e-6})
    peaks = peaks.sort_values("amplitude", ascending=False, ignore_index=True)
    peaks.insert(0, "rank", [1, 2])
    rows = peak_rows("reorientation", "mpm", peaks, spin, PAPER_MODES, REORIENTATION.references, 2)
    frame = pd.concat([rows, model_rows("reorientation", PAPER_MODES, spin, REORIENTATION.references)],
                      ignore_index=True)
    return pd.read_csv(pd.io.common.StringIO(to_csv_text(frame)))


def _ensemble(sigma_b1_norm: float, sigma_b2_norm: float) -> pd.DataFrame:
    return pd.DataFrame({"event": "reorientation", "mode": ["B1", "B2"], "n": 8, "members": 8,
                         "f_norm_mean": [1.50, 1.97], "f_norm_std": [sigma_b1_norm, sigma_b2_norm],
                         "f_hz_mean": np.nan, "f_hz_std": np.nan, "amplitude_mean": [2e-3, 2e-3],
                         "amplitude_std": [1e-3, 2e-4], "f_norm_nominal": [1.50, 1.97]})


def test_golden_check_passes_rounding_and_rank_swaps_and_fails_a_five_sigma_shift(tmp_path):
    from spinsail.pipeline.compare.check import derive_tolerances

    spin = SPIN_HZ["reorientation"]
    b1, b2 = 1.50 * spin, 1.97 * spin
    golden = _mpm_table(b1, b2)
    path = tmp_path / "table4_reorientation.csv"
    golden.to_csv(path, index=False)
    sigma_b1 = 0.009  # the spread three summation orders gave the reorientation's MPM B1
    tol = derive_tolerances([path], {"reorientation": _ensemble(sigma_b1, 0.001)})
    rules = {(r.table, r.event, r.source, r.mode, r.column): (r.kind, r.tolerance) for r in tol.itertuples()}
    assert rules[("table4_reorientation.csv", "reorientation", "mpm", "B1", "f_norm")][1] == pytest.approx(
        3 * sigma_b1 / 1.50)
    # rounding-level change of both frequencies, and the near-equal peaks swap ranks: passes
    swapped = _mpm_table(b1 * (1 + 1e-12), b2 * (1 - 1e-12), amps=(1.999e-3, 2.0e-3))
    assert list(swapped.loc[swapped["source"] == "mpm", "mode"]) == ["B1", "B2"]  # B1 is now rank 1
    assert compare_tables(golden, swapped, path.name, rules) == []
    # B1 moved by one sigma of its ensemble: still the same physics
    assert compare_tables(golden, _mpm_table(b1 * (1 + sigma_b1 / 1.50), b2), path.name, rules) == []
    # B1 moved by five sigma: fails, naming the row by its mode
    moved = compare_tables(golden, _mpm_table(b1 * (1 + 5 * sigma_b1 / 1.50), b2), path.name, rules)
    assert {d.column for d in moved} >= {"f_hz", "f_norm"}
    assert all("source=mpm, mode=B1" in str(d) for d in moved)
    # without the ensemble's tolerances the same one-sigma move is far beyond the defaults
    assert compare_tables(golden, _mpm_table(b1 * (1 + sigma_b1 / 1.50), b2), path.name, {})


def test_golden_ensemble_tables_move_within_their_standard_errors_and_fail_beyond(tmp_path):
    """A summation-order change moves every member, so an ensemble's mean moves by about one
    standard error: that passes; five standard errors fail; a spread may move by its own error."""
    from spinsail.pipeline.compare.check import derive_tolerances, load_tolerances

    sigma = 0.008
    golden = _ensemble(sigma, 0.001)
    tol = derive_tolerances([], {"reorientation": golden})
    tol.to_csv(tmp_path / "tolerances.csv", index=False)
    rules = load_tolerances(tmp_path / "tolerances.csv")  # read back: the rows' empty source is ""
    name = "ensemble_reorientation.csv"
    se = sigma / math.sqrt(8)

    def moved(**changes) -> pd.DataFrame:
        frame = golden.copy()
        for col, (mode, value) in changes.items():
            frame.loc[frame["mode"] == mode, col] = value
        return frame

    assert compare_tables(golden, moved(f_norm_mean=("B1", 1.50 + se)), name, rules) == []
    assert compare_tables(golden, moved(f_norm_std=("B1", 1.5 * sigma)), name, rules) == []
    assert compare_tables(golden, moved(f_norm_nominal=("B1", 1.50 + 2 * sigma)), name, rules) == []
    shifted = compare_tables(golden, moved(f_norm_mean=("B1", 1.50 + 5 * se)), name, rules)
    assert [(d.column, d.row) for d in shifted] == [("f_norm_mean", "event=reorientation, mode=B1")]
    assert compare_tables(golden, moved(f_norm_mean=("B1", 1.50 + se)), name, {})  # the default is far tighter


def test_a_spread_may_move_by_its_own_error_as_a_factor_and_fails_far_beyond():
    """An 8-member standard deviation is known to a factor exp(3 / sqrt(14)) = 2.2 at three of
    its own relative errors: halving passes, a tenth fails (a relative tolerance of 1 or more
    could never fail for a positive spread)."""
    from spinsail.pipeline.compare.check import derive_tolerances

    sigma = 0.008
    golden = _ensemble(sigma, 0.001)
    tol = derive_tolerances([], {"reorientation": golden})
    rules = {(r.table, r.event, r.source, r.mode, r.column): (r.kind, r.tolerance) for r in tol.itertuples()}
    name = "ensemble_reorientation.csv"
    kind, factor = rules[(name, "reorientation", "", "B1", "f_norm_std")]
    assert kind == "factor" and factor == pytest.approx(math.exp(3 / math.sqrt(14)))

    def with_std(value):
        frame = golden.copy()
        frame.loc[frame["mode"] == "B1", "f_norm_std"] = value
        return frame

    assert compare_tables(golden, with_std(sigma / 2), name, rules) == []
    assert [d.column for d in compare_tables(golden, with_std(sigma / 10), name, rules)] == ["f_norm_std"]
    assert [d.column for d in compare_tables(golden, with_std(sigma * 10), name, rules)] == ["f_norm_std"]


def test_a_value_that_differs_between_floating_point_environments_gets_three_times_its_difference(tmp_path):
    """The regression gate's tolerances come from the scatter measured across environments: a
    value that moved by d between two environments may move by 3 d; one that did not move keeps
    its tolerance; an uncertainty that moved by a factor r may move by r cubed."""
    from spinsail.pipeline.compare.check import cross_environment_scatter, derive_tolerances, widen_for_scatter

    spin = SPIN_HZ["reorientation"]
    b1, b2 = 1.50 * spin, 1.97 * spin
    golden = _mpm_table(b1, b2)
    path = tmp_path / "table4_reorientation.csv"
    golden.to_csv(path, index=False)
    tol = derive_tolerances([path], {})
    other = golden.copy()
    mpm_b1 = (other["source"] == "mpm") & (other["mode"] == "B1")
    other.loc[mpm_b1, "f_norm"] *= 1 + 2e-4  # beyond the default 1e-4
    other.loc[mpm_b1, "f_unc_hz"] = golden.loc[mpm_b1, "f_unc_hz"] * 2.4  # beyond the default factor 2
    other.loc[mpm_b1, "amplitude"] = golden.loc[mpm_b1, "amplitude"] * 2.0  # a weak peak's height
    scatter = cross_environment_scatter({path.name: golden}, {path.name: other})
    assert set(scatter["column"]) == {"f_norm", "f_unc_hz", "amplitude"}
    wide = widen_for_scatter(tol, scatter, "test")
    rules = {(r.table, r.event, r.source, r.mode, r.column): (r.kind, r.tolerance) for r in wide.itertuples()}
    assert rules[(path.name, "reorientation", "mpm", "B1", "f_norm")][1] == pytest.approx(3 * 2e-4 / (1 + 2e-4))
    assert rules[(path.name, "reorientation", "mpm", "B1", "f_unc_hz")] == ("factor", pytest.approx(2.4 ** 3))
    # 3 x a relative move of 0.5 would pass anything: the ratio is held instead, 2 cubed
    assert rules[(path.name, "reorientation", "mpm", "B1", "amplitude")] == ("factor", pytest.approx(8.0))
    assert not any(k[3] == "B2" for k in rules)  # nothing moved there: the defaults stand
    # the other environment's tables now pass; a move five times the scatter does not
    assert compare_tables(golden, other, path.name, rules) == []
    beyond = golden.copy()
    beyond.loc[mpm_b1, "f_norm"] *= 1 + 1e-3
    beyond.loc[mpm_b1, "amplitude"] *= 10
    assert [d.column for d in compare_tables(golden, beyond, path.name, rules)] == ["f_norm", "amplitude"]
