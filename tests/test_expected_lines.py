"""A line a campaign expects besides the FMM's modes reaches the tables and the verdicts like a mode.

The telemetry here is a telemetry-only campaign of the KESTREL craft whose wx carries its three
FMM modes and a body-twist line at 1.14 times the spin, as IKAROS's deployment run shows one.
The campaign names that line in ``[[event.expected_line]]``; the comparison table assigns the
telemetry's peak to it and gives it a row of source ``expected``, and the verdict judges it.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from spinsail.core.telemetry import make_metadata, write_telemetry
from spinsail.pipeline.campaign.campaign import load_campaign
from spinsail.pipeline.cli import main
from spinsail.pipeline.validation.validate import run_campaign
from spinsail.sim import fmm
from spinsail.sim.config import load_config

KESTREL = Path(__file__).resolve().parent / "data" / "kestrel" / "kestrel.toml"
SPIN_HZ = 0.08
TWIST = 1.14  # [f / f_spin] the body-twist line of the deployment run

CAMPAIGN = """[campaign]
name = "TWIST"
craft = "kestrel.toml"

[telemetry.tones]
canonical = "telemetry.parquet"

[[event]]
name = "unfurl"
kind = "deployment"
telemetry = "tones"
time = 0.0
window_start_s = 0.0
window_duration_s = 2000.0
modal = false
{lines}"""

LINE = """
[[event.expected_line]]
name = "twist"
f_norm = 1.14
"""


def _campaign(folder: Path, lines: str = LINE) -> Path:
    """KESTREL telemetry with its three FMM tones and a stronger twist tone at 1.14 x spin."""
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(KESTREL, folder / "kestrel.toml")
    modes = fmm.craft_modes(load_config(KESTREL)).as_dict()
    tones = [(modes[name], a) for name, a in zip(fmm.MODE_NAMES, (0.003, 0.001, 0.0008), strict=True)]
    tones.append((TWIST, 0.002))
    t = np.arange(0.0, 2500.0)
    wx = sum(a * np.cos(2 * np.pi * f * SPIN_HZ * t) for f, a in tones)
    wy = sum(a * np.sin(2 * np.pi * f * SPIN_HZ * t) for f, a in tones)
    frame = pd.DataFrame({"t": t, "wx": wx, "wy": wy, "wz": np.full(t.size, 2 * np.pi * SPIN_HZ)})
    write_telemetry(frame, make_metadata(frame, source="surrogate", spacecraft="KESTREL", epoch_utc=None,
                                         notes="SURROGATE: three FMM tones and a twist line"),
                    folder / "telemetry.parquet")
    path = folder / "campaign.toml"
    path.write_text(CAMPAIGN.format(lines=lines), encoding="utf-8")
    return path


def test_a_twist_line_at_1_14_spin_reaches_the_comparison_table_and_the_verdict(tmp_path):
    campaign = _campaign(tmp_path / "twist")
    out = tmp_path / "twist" / "out"
    run_campaign(campaign, out, workers=1)
    table = pd.read_csv(out / "tables" / "unfurl.csv", comment="#")
    twist = table[table["mode"] == "twist"]
    telemetry = twist[twist["source"] == "surrogate"]
    assert len(telemetry) == 1 and telemetry["f_norm"].iloc[0] == pytest.approx(TWIST, rel=2e-3)
    expected = twist[twist["source"] == "expected"]
    assert expected["f_norm"].tolist() == [TWIST] and expected["f_hz"].iloc[0] == pytest.approx(TWIST * SPIN_HZ)
    assert set(table.loc[table["source"] == "fmm", "mode"]) == set(fmm.MODE_NAMES)  # the FMM rows stay the FMM's

    verdict = pd.read_csv(out / "tables" / "verdict_unfurl.csv", comment="#")
    assert verdict["mode"].tolist() == [*fmm.MODE_NAMES, "twist"]
    row = verdict.set_index("mode").loc["twist"]
    assert row["fmm_f_norm"] == row["fmm_exact_f_norm"] == TWIST
    assert row["telemetry_f_norm"] == pytest.approx(TWIST, rel=2e-3)
    assert row["fmm_verdict"] == row["fmm_exact_verdict"] == "consistent"
    assert "twist at 1.14 f_spin" in (out / "tables" / "verdict_unfurl.md").read_text(encoding="utf-8")


def test_without_expected_lines_the_table_has_only_telemetry_and_fmm_rows(tmp_path):
    campaign = _campaign(tmp_path / "plain", lines="")
    out = tmp_path / "plain" / "out"
    run_campaign(campaign, out, workers=1)
    table = pd.read_csv(out / "tables" / "unfurl.csv", comment="#")
    assert set(table["source"]) == {"surrogate", "fmm"}
    assert "twist" not in set(table["mode"])


def test_a_published_value_may_name_an_expected_line(tmp_path):
    lines = LINE + '\n[[event.reference]]\nsource = "flight"\nmode = "twist"\nf_norm = 1.14\n'
    e = load_campaign(_campaign(tmp_path / "ref", lines)).events[0]
    assert e.line_values() == {"twist": TWIST} and e.references[0].mode == "twist"


@pytest.mark.parametrize("lines, key, words", [
    ('[[event.expected_line]]\nname = "B1"\nf_norm = 1.14\n', "event[0].expected_line[0].name", "FMM"),
    (LINE + LINE, "event[0].expected_line[1].name", "taken"),
    ('[[event.expected_line]]\nname = "unmatched"\nf_norm = 1.14\n', "event[0].expected_line[0].name", "taken"),
    ('[[event.expected_line]]\nname = "twist"\nf_norm = -1.14\n', "event[0].expected_line[0].f_norm", ""),
    ('[[event.expected_line]]\nname = "twist"\n', "event[0].expected_line[0].f_norm", ""),
    ('[[event.expected_line]]\nname = "twist"\nf_norm = 1.14\nf_hz = 0.09\n', "event[0].expected_line[0]", "f_hz"),
    ('[[event.reference]]\nsource = "flight"\nmode = "twist"\nf_norm = 1.14\n', "event[0].reference[0].mode", ""),
])
def test_a_bad_expected_line_exits_2_with_one_line_naming_the_file_and_key(tmp_path, lines, key, words):
    campaign = _campaign(tmp_path / "bad", "\n" + lines)
    res = CliRunner().invoke(main, ["validate", str(campaign), "--out", str(tmp_path / "bad" / "out"),
                                    "--dry-run"])
    assert res.exit_code == 2, res.output
    message = res.output.strip()
    assert len(message.splitlines()) == 1 and str(campaign) in message and key in message and words in message
