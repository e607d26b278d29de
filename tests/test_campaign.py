"""A campaign of a craft that is not IKAROS, end to end through `spinsail validate`.

KESTREL (tests/data/kestrel/kestrel.toml) is a made-up small sail. Its telemetry is made
here by the surrogate generator with KESTREL's own FMM modes programmed in, so the
validation must recover them; its tables and report must carry its own event names and
nothing of IKAROS. The same campaign then shows that a stage reruns only when what it
depends on changed, and that bad campaign files exit 2 with one line naming the key.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from spinsail.pipeline.cli import main
from spinsail.pipeline.validation.validate import run_campaign
from spinsail.sim import fmm, surrogate
from spinsail.sim.config import load_config

HERE = Path(__file__).resolve().parent / "data" / "kestrel"
SPIN_HZ = 0.08  # KESTREL's spin after the sail unfurls [Hz]
UNFURL_T_S = 3000.0
TRIM_T_S = 4000.0

SCENARIOS = """
[scenario.kestrel_free]
description = "KESTREL's deployed sail, released with a small nutation and first-mode deflection"
resolution = 4
split_quadrants = true
stiffness_scale = 0.01
damping_ratio = 0.02
safety_factor = 0.8
duration_s = 400.0
sample_rate_hz = 1.0
transverse_rate_rad_s = 0.003
deflection_rad = 0.01
diagnostics_interval_s = 10.0
snapshot_interval_s = 200.0
"""

CAMPAIGN = """
[campaign]
name = "KESTREL"
craft = "kestrel.toml"
scenarios = "scenarios.toml"
citation = "KESTREL test notes"

[matching]
strategy = "nearest"
tolerance = 0.08
n_peaks = 3

[telemetry.unfurl]
raw = "surrogate_kestrel_unfurl.csv"
mapping = "surrogate_kestrel_unfurl.mapping.toml"

[telemetry.trim]
raw = "surrogate_kestrel_trim.csv"
mapping = "surrogate_kestrel_trim.mapping.toml"

[[event]]
name = "sail_unfurl"
kind = "deployment"
title = "After the sail unfurls"
telemetry = "unfurl"
time = 3000.0
window_start_s = 100.0
window_duration_s = 6000.0

[event.mpm]
scenario = "kestrel_free"
window_start_s = 100.0
window_duration_s = 300.0
members = 3
perturbation_rate_rad_s = 3.0e-4
perturbation_deflection_rad = 1.0e-3
seed = 5

[[event.reference]]
source = "fmm"
mode = "B0"
f_norm = 0.73

[[event]]
name = "attitude_trim"
kind = "reorientation"
title = "After the attitude trim"
telemetry = "trim"
time = "detect"
window_start_s = 150.0
window_duration_s = 6000.0

[preset.tiny]
description = "the campaign as written"
"""


def _kestrel_modes() -> dict[str, float]:
    return fmm.mode_dict(fmm.craft_modes(load_config(HERE / "kestrel.toml")), "kestrel")


def _spec(name: str, kind: str, stem: str, event_t_s: float, spin_before_hz: float, pulses=()) -> surrogate.EventSpec:
    b = _kestrel_modes()
    return surrogate.EventSpec(
        name=name, kind=kind, stem=stem, start_utc="2031-03-01T00:00:00Z", event_t_s=event_t_s,
        spin_before_hz=spin_before_hz, spin_after_hz=SPIN_HZ, spin_time_constant_s=20.0, spin_drift_hz_per_s=0.0,
        excitation_s=30.0 if pulses else 0.0,
        modes=(surrogate.Mode("B0", b["B0"] * SPIN_HZ, 0.002, 0.8, +1, 0.3),
               surrogate.Mode("B1", b["B1"] * SPIN_HZ, 0.002, 0.2, -1, 1.1),
               surrogate.Mode("B2", b["B2"] * SPIN_HZ, 0.002, 0.15, +1, 2.0)),
        pulses_t_s=tuple(pulses), pulse_length_s=2.0 if pulses else 0.0,
        short_gaps=((event_t_s + 900.0, event_t_s + 905.0),),
        bias_deg_s=surrogate._biases(0.001, -0.0005, 0.0008), window_offset_s=100.0, window_duration_s=6000.0,
        spacecraft="KESTREL", duration_s=11_000.0)


def _make_campaign(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(HERE / "kestrel.toml", folder / "kestrel.toml")
    (folder / "scenarios.toml").write_text(SCENARIOS, encoding="utf-8")
    specs = (_spec("sail_unfurl", "deployment", "surrogate_kestrel_unfurl", UNFURL_T_S, 0.11),
             _spec("attitude_trim", "reorientation", "surrogate_kestrel_trim", TRIM_T_S, SPIN_HZ,
                   pulses=[TRIM_T_S + k / SPIN_HZ for k in range(3)]))
    surrogate.write_all(folder, specs, seed=31)
    path = folder / "campaign.toml"
    path.write_text(CAMPAIGN, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def kestrel(tmp_path_factory):
    """The KESTREL campaign, run once through the CLI at its small preset: (campaign path, out folder, output)."""
    folder = tmp_path_factory.mktemp("kestrel")
    campaign = _make_campaign(folder)
    out = folder / "out"
    res = CliRunner().invoke(main, ["validate", str(campaign), "--preset", "tiny", "--out", str(out),
                                    "--no-progress"])
    assert res.exit_code == 0, res.output
    return campaign, out, res.output


def test_kestrel_campaign_recovers_its_programmed_fmm_modes(kestrel):
    _, out, _ = kestrel
    modes = _kestrel_modes()
    for event in ("sail_unfurl", "attitude_trim"):
        table = pd.read_csv(out / "tables" / f"{event}.csv")
        assert set(table["event"]) == {event}
        tel = table[table["source"] == "surrogate"]
        assert sorted(tel["mode"]) == ["B0", "B1", "B2"], tel
        for _, row in tel.iterrows():
            # programmed at the FMM's own frequencies: recovered well inside the bin (1/6000 s / 0.08 Hz)
            assert abs(row["f_norm"] - modes[row["mode"]]) < 0.002, row
            assert abs(row["spin_rate_hz"] - SPIN_HZ) < 1e-4
        fmm_rows = table[table["source"] == "fmm"].set_index("mode")
        np.testing.assert_allclose(fmm_rows.loc[list(modes), "f_norm"], list(modes.values()), rtol=1e-9)  # CSV keeps 10 digits


def test_kestrel_mpm_run_goes_through_the_same_stages(kestrel):
    _, out, _ = kestrel
    table = pd.read_csv(out / "tables" / "sail_unfurl.csv")
    mpm = table[table["source"] == "mpm"]
    assert len(mpm) == 3 and mpm["f_hz"].gt(0).all()
    assert "B0" in set(mpm["mode"])  # the run's nutation, a few per cent from KESTREL's FMM at this coarse mesh
    assert (out / "figures" / "sail_mesh_sail_unfurl.png").stat().st_size > 0
    # the published value the campaign gives sits beside the FMM row; no MPM run for the trim
    b0 = table[(table["source"] == "fmm") & (table["mode"] == "B0")].iloc[0]
    assert b0["paper_f_norm"] == 0.73
    assert not (pd.read_csv(out / "tables" / "attitude_trim.csv")["source"] == "mpm").any()


def test_kestrel_mpm_ensemble_gives_each_mode_a_spread(kestrel):
    _, out, _ = kestrel
    ens = pd.read_csv(out / "tables" / "ensemble_sail_unfurl.csv", comment="#").set_index("mode")
    assert set(ens["members"]) == {3}
    b0 = ens.loc["B0"]
    assert b0["n"] == 3 and b0["f_norm_std"] > 0  # perturbed starts move the nutation a little
    assert abs(b0["f_norm_mean"] - b0["f_norm_nominal"]) < 3 * b0["f_norm_std"]
    # member 0 is the run the comparison table shows
    table = pd.read_csv(out / "tables" / "sail_unfurl.csv")
    row = table[(table["source"] == "mpm") & (table["mode"] == "B0")].iloc[0]
    assert row["f_norm"] == pytest.approx(b0["f_norm_nominal"], rel=1e-9)
    for k in (1, 2):
        assert (out / "mpm" / f"sail_unfurl.member{k:02d}.parquet").is_file()


def test_kestrel_outputs_carry_its_own_names_and_no_ikaros_numbers(kestrel):
    _, out, _ = kestrel
    texts = [(out / "report.html").read_text(encoding="utf-8")]
    texts += [p.read_text(encoding="utf-8") for p in (out / "tables").glob("*.csv")]
    texts += [p.read_text(encoding="utf-8") for p in (out / "tables").glob("*.md")]
    for text in texts:
        assert "IKAROS" not in text and "ikaros" not in text
    for event in ("sail_unfurl", "attitude_trim"):
        # the only published value in the tables is the one this campaign gives (no IKAROS paper values)
        paper = pd.read_csv(out / "tables" / f"{event}.csv")["paper_f_norm"].dropna()
        assert set(paper) <= {0.73}
    report = texts[0]
    assert "After the sail unfurls" in report and "After the attitude trim" in report
    assert not (out / "tables" / "table2_fmm.csv").exists()  # no published FMM table in this campaign


def test_kestrel_verdicts_find_the_programmed_fmm_consistent_and_take_the_mpm_spread_from_the_ensemble(kestrel):
    _, out, output = kestrel
    modes = _kestrel_modes()
    for event, has_mpm in (("sail_unfurl", True), ("attitude_trim", False)):
        v = pd.read_csv(out / "tables" / f"verdict_{event}.csv", comment="#").set_index("mode")
        assert list(v.index) == ["B0", "B1", "B2"]
        # the telemetry was programmed at the FMM's own modes (paper form): within a bin, so consistent
        assert (v["fmm_verdict"] == "consistent").all(), v["fmm_verdict"]
        for m, f in modes.items():
            assert abs(v.loc[m, "fmm_dev_pct"]) < 100 * 0.002 / f
        if has_mpm:
            ens = pd.read_csv(out / "tables" / f"ensemble_{event}.csv", comment="#").set_index("mode")
            assert (v["mpm_n"] == ens["n"]).all() and (v["mpm_n"] == 3).all()
            np.testing.assert_allclose(v["mpm_sigma"], ens.loc[v.index, "f_norm_std"], rtol=1e-6)
            np.testing.assert_allclose(v["mpm_f_norm"], ens.loc[v.index, "f_norm_mean"], rtol=1e-6)
            # with a measured spread every mode gets a verdict either way
            assert set(v["mpm_verdict"]) <= {"consistent", "inconsistent"}
        else:
            assert (v["mpm_n"] == 0).all() and (v["mpm_verdict"] == "no peak").all()
        assert f"{event}: " in output and f"verdict_{event}.csv" in output
    page = (out / "report.html").read_text(encoding="utf-8")
    assert page.index('<table class="verdict">') < page.index("<figure>")


def test_a_second_run_does_nothing_and_a_new_window_reruns_only_its_event(kestrel, tmp_path):
    campaign, out, _ = kestrel
    again = run_campaign(campaign, out, preset="tiny")
    assert again.runner.ran == []
    # Work on a copy, so that the other tests keep the products of the campaign as written.
    work = tmp_path / "copy"
    shutil.copytree(campaign.parent, work, symlinks=False,
                    ignore=shutil.ignore_patterns("out"))
    shutil.copytree(out, work / "out")
    text = (work / "campaign.toml").read_text(encoding="utf-8")
    changed = text.replace("window_start_s = 150.0\nwindow_duration_s = 6000.0",
                           "window_start_s = 150.0\nwindow_duration_s = 5000.0")
    assert changed != text
    (work / "campaign.toml").write_text(changed, encoding="utf-8")
    result = run_campaign(work / "campaign.toml", work / "out", preset="tiny")
    assert result.runner.ran == ["window attitude_trim", "spectrum attitude_trim (telemetry)",
                                 "peaks attitude_trim (telemetry)", "table attitude_trim", "verdict attitude_trim",
                                 "figures attitude_trim",
                                 "report"]
    assert len(result.runner.records) == len(again.runner.records)


def test_a_deleted_product_is_made_again_and_nothing_else_moves(kestrel):
    campaign, out, _ = kestrel
    spectrum = out / "spectra" / "surrogate_sail_unfurl.parquet"
    before = spectrum.read_bytes()
    spectrum.unlink()
    result = run_campaign(campaign, out, preset="tiny")
    assert result.runner.ran == ["spectrum sail_unfurl (telemetry)"]
    assert spectrum.read_bytes() == before  # the same bytes again, so what reads it is still up to date


def _edit(campaign: Path, tmp_path: Path, old: str, new: str) -> Path:
    folder = tmp_path / "bad"
    shutil.copytree(campaign.parent, folder, ignore=shutil.ignore_patterns("out"))
    text = (folder / "campaign.toml").read_text(encoding="utf-8")
    assert old in text, old
    (folder / "campaign.toml").write_text(text.replace(old, new, 1), encoding="utf-8")
    return folder / "campaign.toml"


BAD = {
    "unknown key": ("n_peaks = 3", "n_peaks = 3\ntolerence = 0.1", r"matching\.tolerence: unknown key; did you mean 'tolerance'\?"),
    "missing file": ('raw = "surrogate_kestrel_trim.csv"', 'raw = "surrogate_kestrel_trm.csv"',
                     r"telemetry\.trim\.raw: .*surrogate_kestrel_trm\.csv: no such telemetry file"),
    "neither time nor detect": ('time = "detect"\n', "",
                                r"event\[1\]\.time: missing"),
    "window beyond the data": ("window_duration_s = 6000.0\n\n[event.mpm]", "window_duration_s = 9000.0\n\n[event.mpm]",
                               r"campaign\.toml: event\[0\]\.window_start_s, event\[0\]\.window_duration_s: "
                               r"event 'sail_unfurl': window \[3100, 12100\) s is not inside telemetry 'unfurl'"),
    "override the scenario does not have": ("window_duration_s = 300.0", "window_duration_s = 300.0\n"
                                            "overrides = { resolutoin = 6 }",
                                            r"event\[0\]\.mpm\.overrides\.resolutoin: unknown key; "
                                            r"did you mean 'resolution'\?"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_campaign_file_exits_2_with_one_line_naming_the_key(kestrel, tmp_path, case):
    campaign, _, _ = kestrel
    old, new, message = BAD[case]
    bad = _edit(campaign, tmp_path, old, new)
    res = CliRunner().invoke(main, ["validate", str(bad), "--out", str(tmp_path / "out"), "--no-progress"])
    assert res.exit_code == 2, res.output
    errors = [line for line in res.output.splitlines() if line.startswith("spinsail: error:")]
    assert len(errors) == 1 and re.search(message, errors[0]), res.output
    assert "Traceback" not in res.output


def test_campaign_progress_names_every_stage(kestrel):
    _, _, output = kestrel
    for stage in ("ingest unfurl", "events detect trim", "window sail_unfurl", "MPM run sail_unfurl", "member 2",
                  "table attitude_trim", "verdict attitude_trim", "report"):
        assert stage in output
    assert re.search(r"KESTREL: \d+ stage\(s\) ran, 0 up to date", output)
    assert math.isfinite(float(re.search(r"done in ([0-9.]+) s", output).group(1)))


# An input of the campaign named like a product of the run, with --out the campaign's own folder.
# (key in the campaign file, its file now, path relative to the folder that a product has)
INPUT_NAMED_LIKE_A_PRODUCT = {
    "mapping as the detected event catalogue": ('mapping = "surrogate_kestrel_unfurl.mapping.toml"',
                                                "surrogate_kestrel_unfurl.mapping.toml",
                                                "tables/events_detected_unfurl.toml"),
    "craft as the report": ('craft = "kestrel.toml"', "kestrel.toml", "report.html"),
    "scenarios as a comparison table": ('scenarios = "scenarios.toml"', "scenarios.toml", "tables/sail_unfurl.csv"),
    "raw telemetry as the ingested telemetry": ('raw = "surrogate_kestrel_trim.csv"', "surrogate_kestrel_trim.csv",
                                                "telemetry/trim.parquet"),
}


@pytest.fixture(scope="module")
def fresh_kestrel(tmp_path_factory):
    """The KESTREL campaign's files, not run."""
    return _make_campaign(tmp_path_factory.mktemp("kestrel_inputs"))


@pytest.mark.parametrize("link", ["renamed", "hard link", "symlink"])
@pytest.mark.parametrize("case", sorted(INPUT_NAMED_LIKE_A_PRODUCT))
def test_validate_refuses_before_anything_runs_to_write_over_an_input(fresh_kestrel, tmp_path, case, link):
    key, old_name, product = INPUT_NAMED_LIKE_A_PRODUCT[case]
    folder = tmp_path / "c"
    shutil.copytree(fresh_kestrel.parent, folder)
    target = folder / product
    target.parent.mkdir(parents=True, exist_ok=True)
    if link == "renamed":  # the campaign names the input by the product's path
        (folder / old_name).rename(target)
        text = (folder / "campaign.toml").read_text(encoding="utf-8")
        (folder / "campaign.toml").write_text(text.replace(key, key.replace(old_name, product), 1), encoding="utf-8")
    elif link == "hard link":  # the same file under the product's name
        os.link(folder / old_name, target)
    else:
        target.symlink_to(folder / old_name)
    before = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    res = CliRunner().invoke(main, ["validate", str(folder / "campaign.toml"), "--out", str(folder), "--no-progress"])
    assert res.exit_code == 2, res.output
    errors = [line for line in res.output.splitlines() if line.startswith("spinsail: error:")]
    assert len(errors) == 1 and str(target) in errors[0] and "is the input file" in errors[0], res.output
    after = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    assert after == before  # nothing written, nothing changed


# ---- the campaign is checked whole before anything runs -----------------------------------------

TRIM_MPM = ('window_start_s = 150.0\nwindow_duration_s = 6000.0\n',
            'window_start_s = 150.0\nwindow_duration_s = 6000.0\n\n[event.mpm]\nscenario = "kestrel_free"\n'
            'window_start_s = 100.0\nwindow_duration_s = 300.0\noverrides = { resolution = 3 }\n')

REFUSED_BEFORE_ANYTHING_RUNS = {
    "bad MPM override of the second event": ([TRIM_MPM], [],
                                             r"campaign\.toml: event\[1\]\.mpm\.overrides\.resolution: "
                                             r"must be an even"),
    "bad MPM override that the chosen preset also sets": (
        [TRIM_MPM, ('description = "the campaign as written"\n',
                    'description = "the campaign as written"\n[preset.tiny.mpm]\noverrides = { resolution = 4 }\n')],
        ["--preset", "tiny"], r"campaign\.toml: event\[1\]\.mpm\.overrides\.resolution: must be an even"),
    "detected kind not found": ([('kind = "reorientation"', 'kind = "deployment"')], [],
                                r"campaign\.toml: event\[1\]\.time: event 'attitude_trim': time = \"detect\" but no "
                                r"deployment event was detected"),
}


@pytest.mark.parametrize("case", sorted(REFUSED_BEFORE_ANYTHING_RUNS))
def test_a_campaign_bad_in_a_later_event_exits_2_with_nothing_written(fresh_kestrel, tmp_path, case):
    edits, options, message = REFUSED_BEFORE_ANYTHING_RUNS[case]
    folder = tmp_path / "c"
    shutil.copytree(fresh_kestrel.parent, folder)
    text = (folder / "campaign.toml").read_text(encoding="utf-8")
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new, 1)
    (folder / "campaign.toml").write_text(text, encoding="utf-8")
    before = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["validate", str(folder / "campaign.toml"), "--out", str(out), "--no-progress",
                                    *options])
    assert res.exit_code == 2, res.output
    errors = [line for line in res.output.splitlines() if line.startswith("spinsail: error:")]
    assert len(errors) == 1 and re.search(message, errors[0]), res.output
    assert not out.exists()  # not the first event's stages, not its ingest: nothing
    assert {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()} == before


# ---- the plan: spinsail validate --dry-run ------------------------------------------------------

def _dry_run(campaign: Path, out: Path, *options: str) -> dict[str, str | None]:
    """{stage label: why it would run, or None when up to date} from `spinsail validate --dry-run --json`."""
    res = CliRunner().invoke(main, ["validate", str(campaign), "--out", str(out), "--dry-run", "--json", *options])
    assert res.exit_code == 0, res.output
    return {s["stage"]: s["reason"] for s in json.loads(res.output)["stages"]}


def test_dry_run_of_a_fresh_folder_has_every_product_missing_and_writes_nothing(fresh_kestrel, tmp_path):
    out = tmp_path / "out"
    plan = _dry_run(fresh_kestrel, out, "--preset", "tiny")
    first = {label for label in plan if "(first, while the MPM runs)" in label or label.startswith("first report")}
    assert first == {"table sail_unfurl (first, while the MPM runs)", "verdict sail_unfurl (first, while the MPM runs)",
                     "first report (while the MPM runs)"}
    assert all(re.match(r"a first answer while [1-4] heavy stage\(s\) run", plan[label]) for label in first), plan
    assert len(plan) > 20 and all(reason.startswith("missing: ") for label, reason in plan.items()
                                  if label not in first), plan
    assert {"ingest unfurl", "events detect trim", "window attitude_trim", "report"} <= set(plan)
    assert any(s.startswith("MPM run sail_unfurl (kestrel_free, resolution 4, 400 s") and s.endswith("member 2)")
               for s in plan)
    assert not out.exists()
    text = CliRunner().invoke(main, ["validate", str(fresh_kestrel), "--out", str(out), "--dry-run"]).output
    assert "would run (missing: " in text and re.search(rf"KESTREL: {len(plan)} stage\(s\) would run, 0 up to date",
                                                      text), text


def test_dry_run_after_a_run_has_nothing_to_do(kestrel):
    campaign, out, _ = kestrel
    plan = _dry_run(campaign, out, "--preset", "tiny")
    assert [label for label, reason in plan.items() if reason] == []
    assert len(plan) == len(run_campaign(campaign, out, preset="tiny").runner.records)


def _copy_of_run(kestrel, tmp_path: Path) -> tuple[Path, Path]:
    campaign, out, _ = kestrel
    work = tmp_path / "copy"
    shutil.copytree(campaign.parent, work, ignore=shutil.ignore_patterns("out"))
    shutil.copytree(out, work / "out")
    return work / "campaign.toml", work / "out"


def test_dry_run_after_a_window_edit_names_that_window_and_what_reads_it(kestrel, tmp_path):
    campaign, out = _copy_of_run(kestrel, tmp_path)
    text = campaign.read_text(encoding="utf-8")
    campaign.write_text(text.replace("window_start_s = 150.0\nwindow_duration_s = 6000.0",
                                     "window_start_s = 150.0\nwindow_duration_s = 5000.0"), encoding="utf-8")
    plan = _dry_run(campaign, out, "--preset", "tiny")
    to_run = [label for label, reason in plan.items() if reason]
    assert to_run == ["window attitude_trim", "spectrum attitude_trim (telemetry)", "peaks attitude_trim (telemetry)",
                      "table attitude_trim", "verdict attitude_trim", "figures attitude_trim", "report"]
    assert plan["window attitude_trim"] == "parameters changed: event.window_duration_s"
    assert plan["spectrum attitude_trim (telemetry)"].startswith("input made again: ")


def test_a_damaged_product_is_named_by_the_plan_and_made_again(kestrel):
    campaign, out, _ = kestrel  # in place: products name their inputs' paths, so a copy's would differ
    spectrum = out / "spectra" / "surrogate_sail_unfurl.parquet"
    before = spectrum.read_bytes()
    spectrum.write_bytes(before[: len(before) // 2])  # truncated after it was stamped
    plan = _dry_run(campaign, out, "--preset", "tiny")
    assert plan["spectrum sail_unfurl (telemetry)"].startswith(f"damaged: {spectrum}")
    assert plan["window sail_unfurl"] is None
    result = run_campaign(campaign, out, preset="tiny", workers=1)
    assert result.runner.ran == ["spectrum sail_unfurl (telemetry)"]
    assert spectrum.read_bytes() == before


def test_stamps_hold_module_names_and_product_digests_not_paths(kestrel):
    campaign, out, _ = kestrel
    stamp = json.loads((out / "windows" / ".surrogate_sail_unfurl.parquet.stamp.json").read_text(encoding="utf-8"))
    assert "spinsail.pipeline.analysis.windows" in stamp["code"] and "spinsail.sim.mpm.kernel" not in stamp["code"]
    window = out / "windows" / "surrogate_sail_unfurl.parquet"
    assert stamp["products"] == [[window.name, window.stat().st_size, hashlib.sha256(window.read_bytes()).hexdigest()]]
    mpm = json.loads((out / "mpm" / ".sail_unfurl.parquet.stamp.json").read_text(encoding="utf-8"))
    assert [row[0] for row in mpm["products"]] == ["sail_unfurl.parquet", "sail_unfurl.snapshots.npz",
                                                   "sail_unfurl.diag.parquet"]  # the sidecars are its products
    assert "spinsail.sim.mpm.kernel" in mpm["code"] and "spinsail.pipeline.report.report" not in mpm["code"]
    for path in out.rglob(".*.stamp.json"):
        text = path.read_text(encoding="utf-8")
        assert str(campaign.parent) not in text and str(Path(__file__).resolve().parents[1]) not in text, path


# ---- stamps of the real call: what a product prints is what its stage is called with -------------

@pytest.fixture(scope="module")
def ikaros_example(tmp_path_factory):
    """The bundled IKAROS campaign without its MPM runs (`spinsail example ikaros --no-mpm`), run at preset ci."""
    folder = tmp_path_factory.mktemp("ikaros")
    res = CliRunner().invoke(main, ["example", "ikaros", str(folder), "--no-mpm"])
    assert res.exit_code == 0, res.output
    run_campaign(folder / "campaign.toml", folder / "out", preset="ci", workers=1)
    return folder


# edit of the campaign file -> (the stages that must run, the old text no product may carry, the new text)
TABLES = {"table table3_deployment", "table table4_reorientation", "verdict deployment", "verdict reorientation"}
EDITS = {
    "campaign renamed": (('name = "IKAROS"', 'name = "SAIL-ONE"'), TABLES | {"report"},
                         ["IKAROS, After", "Campaign IKAROS (", "report: IKAROS"], "SAIL-ONE, After"),
    "event retitled": (('title = "After the second-stage deployment"', 'title = "Once the petals were out"'),
                       {"table table3_deployment", "verdict deployment", "figures deployment", "report"},
                       ["After the second-stage deployment"], "Once the petals were out"),
    # the verdicts do not print the matching tolerance: their input table comes back the same, so they stay
    "tolerance changed": (("tolerance = 0.08 ", "tolerance = 0.09 "),
                          {"table table3_deployment", "table table4_reorientation", "report"},
                          ["within 8 %"], "within 9 %"),
    "reference value changed": (("f_hz = 0.0371\nf_norm = 0.890", "f_hz = 0.0371\nf_norm = 0.893"),
                                {"table table3_deployment", "verdict deployment", "report"}, [], None),
}


@pytest.mark.parametrize("case", sorted(EDITS))
def test_an_edit_of_what_a_product_prints_reruns_exactly_its_stages_and_leaves_no_old_text(ikaros_example,
                                                                                             tmp_path, case):
    from spinsail.pipeline.validation.validate import plan_campaign

    (old, new), expected, old_texts, new_text = EDITS[case]
    folder = tmp_path / "copy"
    shutil.copytree(ikaros_example, folder)
    campaign, out = folder / "campaign.toml", folder / "out"
    text = campaign.read_text(encoding="utf-8")
    assert old in text, old
    campaign.write_text(text.replace(old, new, 1), encoding="utf-8")
    planned = {d.stage.label: d.reason for d in plan_campaign(campaign, out, preset="ci").to_run}
    ran = run_campaign(campaign, out, preset="ci", workers=1).runner.ran
    assert set(ran) == expected, ran
    # the plan names them, and what reads them as "would run": they may come back the same
    assert set(planned) >= expected and all(reason.startswith("input made again: ")
                                            for label, reason in planned.items() if label not in expected), planned
    products = {p: p.read_text(encoding="utf-8") for p in [*(out / "tables").glob("*.md"),
                                                           *(out / "tables").glob("*.csv"), out / "report.html"]}
    for path, content in products.items():
        for old_text in old_texts:
            assert old_text not in content, (path, old_text)
    if new_text is not None:
        assert any(new_text in content for content in products.values())
    if case == "reference value changed":
        table = pd.read_csv(out / "tables" / "table3_deployment.csv")
        assert 0.893 in set(table["paper_f_norm"]) and 0.890 not in set(table["paper_f_norm"])
    assert run_campaign(campaign, out, preset="ci", workers=1).runner.ran == []


def test_the_tables_and_verdicts_code_does_not_reach_the_mpm():
    """Editing the MPM's kernel makes its members stale, not the tables, verdicts or report of any event."""
    from spinsail.pipeline.orchestration import runner

    for module in ("spinsail.pipeline.validation.steps.match", "spinsail.pipeline.validation.steps.verdict",
                   "spinsail.pipeline.validation.steps.ensemble", "spinsail.pipeline.report.report"):
        reached = runner.imported_modules(module)
        assert not [m for m in reached if m.startswith("spinsail.sim.mpm")], (module, reached)
    assert "spinsail.sim.mpm.kernel" in runner.imported_modules("spinsail.pipeline.validation.steps.mpm")


def test_the_first_answers_are_written_before_the_first_mpm_member_finishes(kestrel):
    """Order of events in the run's own lines (two workers, three tiny MPM members), not wall time."""
    _, out, output = kestrel
    lines = output.splitlines()

    def done(label: str) -> int:
        return next(i for i, line in enumerate(lines) if re.match(rf"\[done \d+/\d+\] {re.escape(label)}: done in", line))

    first_member = min(i for i, line in enumerate(lines) if re.match(r"\[done \d+/\d+\] MPM run ", line))
    for label in ("window sail_unfurl", "spectrum sail_unfurl (telemetry)", "peaks sail_unfurl (telemetry)",
                  "table sail_unfurl (first, while the MPM runs)", "verdict sail_unfurl (first, while the MPM runs)",
                  "table attitude_trim", "verdict attitude_trim", "figures attitude_trim", "FMM mode diagram",
                  "first report (while the MPM runs)"):
        assert done(label) < first_member, label
    assert done("report") > done("ensemble sail_unfurl (3 member(s))")
    assert "FIRST REPORT" not in (out / "report.html").read_text(encoding="utf-8")  # written again at the end
    assert re.search(r"\[started \d+/\d+\] MPM run sail_unfurl", output)
