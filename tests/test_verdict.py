"""The verdict per event and mode: the rule of docs/validation.md applied to comparison tables.

The event tables here are built by the pipeline's own match stage from peaks placed at known
offsets from KESTREL's FMM modes, so each expected verdict follows from the offset, the
peaks' sigma and the rule, not from the code under test.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from spinsail.core.errors import InputError
from spinsail.pipeline.compare import match
from spinsail.pipeline.compare import verdict
from spinsail.sim import fmm
from spinsail.sim.config import load_config

KESTREL = Path(__file__).resolve().parent / "data" / "kestrel" / "kestrel.toml"
SPIN_HZ = 0.08
TOL = 0.02


@pytest.fixture(scope="module")
def modes():
    craft = load_config(KESTREL)
    return (fmm.mode_dict(fmm.craft_modes(craft), "kestrel"),
            fmm.mode_dict(fmm.craft_modes(craft, exact=True), "kestrel exact"))


def peaks(f_norm, f_unc_norm=2e-4, amplitude=None) -> pd.DataFrame:
    """A peaks table as the peaks stage writes it, at the given normalised frequencies (ranked as given)."""
    f = np.asarray(f_norm, dtype=float)
    amp = np.linspace(1.0, 0.5, f.size) if amplitude is None else np.asarray(amplitude, dtype=float)
    return pd.DataFrame({"rank": np.arange(1, f.size + 1), "f_hz": f * SPIN_HZ, "f_norm": f,
                         "f_unc_hz": np.full(f.size, f_unc_norm * SPIN_HZ), "amplitude": amp})


def table(modes, telemetry, mpm=None, references=(), strategy="nearest"):
    sources = [match.PeakSource("surrogate", telemetry, SPIN_HZ)]
    if mpm is not None:
        sources.append(match.PeakSource("mpm", mpm, SPIN_HZ))
    return match.event_table("ev", sources, modes, references, n_peaks=4, strategy=strategy)


def test_the_rule_consistent_within_tolerance_or_three_sigma_and_inconsistent_beyond_both():
    f_t = 1.5
    # within the tolerance: consistent whatever the sigmas
    assert verdict.compare(f_t * 1.015, 0.0, f_t, 1e-6, TOL).verdict == verdict.CONSISTENT
    # beyond the tolerance, inside 3 sigma combined (telemetry 0.01, model 0.02: sigma_c = 0.0224)
    c = verdict.compare(f_t + 0.06, 0.02, f_t, 0.01, TOL)
    assert c.verdict == verdict.CONSISTENT
    assert c.dev_sigma == pytest.approx(0.06 / math.hypot(0.01, 0.02))
    assert c.dev_pct == pytest.approx(100 * 0.06 / f_t)
    # beyond both
    assert verdict.compare(f_t + 0.08, 0.02, f_t, 0.01, TOL).verdict == verdict.INCONSISTENT
    # beyond the tolerance with a model spread unknown: a spread might explain it
    assert verdict.compare(f_t + 0.08, math.nan, f_t, 0.01, TOL).verdict == verdict.NOT_ENOUGH_DATA
    assert verdict.compare(math.nan, 0.0, f_t, 0.01, TOL).verdict == verdict.NO_PEAK


def test_fmm_verdicts_follow_the_telemetry_offsets(modes):
    paper, exact = modes
    offsets = {"B0": 0.004, "B1": -0.05, "B2": 0.0}  # relative offsets of the telemetry from the paper form
    tel = peaks([paper[m] * (1 + offsets[m]) for m in paper])
    v = verdict.verdict_table(table(paper, tel), paper, exact, tolerance=TOL).set_index("mode")
    assert v.loc["B0", "fmm_verdict"] == verdict.CONSISTENT  # 0.4 % < 2 %
    assert v.loc["B1", "fmm_verdict"] == verdict.INCONSISTENT  # 5 %, and thousands of the peaks' sigma
    for m, d in offsets.items():
        f_t = paper[m] * (1 + d)
        assert v.loc[m, "fmm_dev_pct"] == pytest.approx(100 * (paper[m] - f_t) / f_t)
        assert v.loc[m, "fmm_exact_dev_pct"] == pytest.approx(100 * (exact[m] - f_t) / f_t)
        assert v.loc[m, "fmm_dev_sigma"] == pytest.approx((paper[m] - f_t) / 2e-4)
        assert v.loc[m, "telemetry_sigma"] == pytest.approx(2e-4)


def test_one_mpm_run_never_makes_a_deviation_inconsistent_and_says_n_1(modes):
    paper, exact = modes
    tel = peaks(list(paper.values()))
    mpm = peaks([paper["B0"] * 1.001, paper["B1"] * 1.05, paper["B2"] * 0.97], f_unc_norm=1e-5)
    v = verdict.verdict_table(table(paper, tel, mpm), paper, exact, tolerance=TOL).set_index("mode")
    assert (v["mpm_n"] == 1).all() and v["mpm_sigma"].isna().all()
    assert v.loc["B0", "mpm_verdict"] == verdict.CONSISTENT  # within the tolerance: true whatever the spread
    # 5 % and 3 % off: the spectral bin's f_unc is not the model's spread, so no verdict either way
    assert v.loc["B1", "mpm_verdict"] == v.loc["B2", "mpm_verdict"] == verdict.NOT_ENOUGH_DATA
    assert v["mpm_dev_sigma"].isna().all()


def test_an_ensemble_gives_mean_sigma_n_and_a_verdict_by_its_spread(modes):
    paper, exact = modes
    tel = peaks(list(paper.values()))
    scatter = np.array([-1.5, -0.9, -0.3, 0.3, 0.9, 1.5])  # sample standard deviation 1.12
    # B1 of the runs 4 % above the telemetry on average; a wide ensemble (2.8 % spread: 4 % is inside
    # 3 sigma) and a narrow one (0.11 %); every run's B1 stays within the 8 % assignment tolerance
    for spread, expected in ((0.025, verdict.CONSISTENT), (0.001, verdict.INCONSISTENT)):
        runs = []
        for k in range(6):
            f = [paper["B0"], paper["B1"] * (1.04 + spread * scatter[k]), paper["B2"]]
            runs.append(table(paper, tel, peaks(f)).assign(run=k))
        frame = pd.concat(runs, ignore_index=True)
        frame = frame[(frame["run"] == 0) | (frame["source"] == "mpm")]  # telemetry and FMM rows once
        b1 = frame[(frame["source"] == "mpm") & (frame["mode"] == "B1")].groupby("run")["f_norm"].first()
        v = verdict.verdict_table(frame, paper, exact, tolerance=TOL).set_index("mode")
        assert v.loc["B1", "mpm_n"] == 6
        assert v.loc["B1", "mpm_f_norm"] == pytest.approx(b1.mean())
        assert v.loc["B1", "mpm_sigma"] == pytest.approx(b1.std(ddof=1))
        sigma_c = math.hypot(2e-4, b1.std(ddof=1))
        assert v.loc["B1", "mpm_dev_sigma"] == pytest.approx((b1.mean() - paper["B1"]) / sigma_c)
        assert v.loc["B1", "mpm_verdict"] == expected, (spread, v.loc["B1"])


def test_a_mode_without_a_telemetry_peak_is_no_peak_for_every_model(modes):
    paper, exact = modes
    tel = peaks([paper["B0"], paper["B2"]])
    v = verdict.verdict_table(table(paper, tel, peaks(list(paper.values()))), paper, exact).set_index("mode")
    assert [v.loc["B1", f"{m}_verdict"] for m in verdict.MODELS] == [verdict.NO_PEAK] * 3
    assert math.isnan(v.loc["B1", "telemetry_f_norm"])
    assert v.loc["B0", "fmm_verdict"] == verdict.CONSISTENT


def test_the_matching_strategy_chooses_which_peak_stands_for_a_mode(modes):
    paper, exact = modes
    near, far = paper["B1"] * 1.001, paper["B1"] * 1.04  # both within the 8 % assignment tolerance
    tel = peaks([paper["B0"], far, near, paper["B2"]], amplitude=[1.0, 0.9, 0.2, 0.5])
    for strategy, expected in (("nearest", near), ("highest", far)):
        v = verdict.verdict_table(table(paper, tel, strategy=strategy), paper, exact, strategy=strategy)
        assert v.set_index("mode").loc["B1", "telemetry_f_norm"] == pytest.approx(expected)


def test_published_values_come_from_the_references_of_the_same_source(modes):
    paper, exact = modes
    refs = (match.Reference("flight", "B0", 0.73), match.Reference("mpm", "B0", 0.72), match.Reference("fmm", "B1", 1.15))
    tel = peaks(list(paper.values()))
    v = verdict.verdict_table(table(paper, tel, peaks(list(paper.values())), refs), paper, exact,
                              references=refs).set_index("mode")
    assert v.loc["B0", "paper_flight_f_norm"] == 0.73  # surrogate telemetry is compared with flight
    assert v.loc["B0", "paper_mpm_f_norm"] == 0.72 and math.isnan(v.loc["B0", "paper_fmm_f_norm"])
    assert v.loc["B1", "paper_fmm_f_norm"] == 1.15
    assert v.loc["B0", "telemetry_dev_paper_pct"] == pytest.approx(100 * (paper["B0"] - 0.73) / 0.73)
    assert v.loc["B0", "telemetry_dev_paper_sigma"] == pytest.approx((paper["B0"] - 0.73) / 2e-4)


def test_writer_and_reader_round_trip_and_a_bad_file_is_refused(modes, tmp_path):
    paper, exact = modes
    v = verdict.verdict_table(table(paper, peaks([paper["B0"], paper["B2"]])), paper, exact)
    csv_path, md_path = verdict.write_verdict(v, tmp_path / "verdict_ev", "a caption")
    back, caption = verdict.read_verdict(csv_path)
    assert caption == "a caption" and list(back.columns) == list(verdict.VERDICT_COLUMNS)
    pd.testing.assert_frame_equal(back, v, check_dtype=False, rtol=1e-9)
    assert "no peak" in md_path.read_text(encoding="utf-8")
    csv_path.write_text(csv_path.read_text(encoding="utf-8").replace("consistent", "agrees"), encoding="utf-8")
    with pytest.raises(InputError, match=r"verdict_ev\.csv: column \w+_verdict: 'agrees' is not a verdict"):
        verdict.read_verdict(csv_path)
