"""Comparison tables in the shape of the paper's Tables 3 and 4, plus what a reviewer needs.

One row per peak of each source (the telemetry, surrogate or flight; the MPM run)
and one per FMM mode: rank by height, frequency in Hz and normalised by the
window's spin rate, the FMM mode it is matched to and its deviation from that
mode, and the paper's published peak of the same source attributed to the same
mode, with our deviation from it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from spinsail.core.atomic import write_text
from spinsail.pipeline.match import DEFAULT_TOLERANCE, assign_modes
from spinsail.pipeline.published import PublishedEvent

TABLE_COLUMNS = {
    "event": "",
    "source": "",  # surrogate | flight | mpm | fmm
    "rank": "",  # by peak height, 1 = highest (FMM rows: none)
    "f_hz": "Hz",
    "f_norm": "f/f_spin",
    "f_unc_hz": "Hz",
    "amplitude": "rad/s",
    "spin_rate_hz": "Hz",
    "mode": "",
    "mode_f_norm": "f/f_spin",
    "dev_from_mode_pct": "%",
    "paper_f_hz": "Hz",
    "paper_f_norm": "f/f_spin",
    "dev_from_paper_pct": "%",
}
# The paper's spectra are of flight data; a surrogate stands in for them here.
PAPER_SOURCE = {"flight": "flight", "surrogate": "flight", "mpm": "mpm"}


def peak_rows(
    event: str,
    source: str,
    peaks: pd.DataFrame,
    spin_rate_hz: float,
    modes: Mapping[str, float],
    published: PublishedEvent,
    n_peaks: int,
    tolerance: float = DEFAULT_TOLERANCE,
) -> pd.DataFrame:
    """Rows for the ``n_peaks`` highest peaks of one source (peaks table as `spinsail peaks` writes it)."""
    top = peaks.sort_values("rank").head(n_peaks).reset_index(drop=True)
    labels, dev = assign_modes(top["f_norm"].to_numpy(), modes, tolerance)
    # Compared with the paper's peak of the same source attributed to the same mode: the
    # ranks by height need not agree (Table 4: flight's first peak is B2, MPM's is B1).
    paper = [published.peak(PAPER_SOURCE.get(source, source), m) for m in labels]
    paper_f = np.array([p.f_hz if p else np.nan for p in paper])
    paper_n = np.array([p.f_norm if p else np.nan for p in paper])
    return pd.DataFrame({
        "event": event,
        "source": source,
        "rank": top["rank"].astype("Int64"),
        "f_hz": top["f_hz"].to_numpy(),
        "f_norm": top["f_norm"].to_numpy(),
        "f_unc_hz": top["f_unc_hz"].to_numpy(),
        "amplitude": top["amplitude"].to_numpy(),
        "spin_rate_hz": spin_rate_hz,
        "mode": labels,
        "mode_f_norm": [modes.get(m, np.nan) for m in labels],
        "dev_from_mode_pct": dev,
        "paper_f_hz": paper_f,
        "paper_f_norm": paper_n,
        "dev_from_paper_pct": 100.0 * (top["f_hz"].to_numpy() - paper_f) / paper_f,
    })


def fmm_rows(event: str, modes: Mapping[str, float], spin_rate_hz: float,
             paper_modes: Mapping[str, float]) -> pd.DataFrame:
    """One row per FMM mode at the event's spin rate, beside the paper's Table 2 value."""
    names = list(modes)
    f = np.array([modes[n] for n in names])
    paper = np.array([paper_modes.get(n, np.nan) for n in names])
    return pd.DataFrame({
        "event": event,
        "source": "fmm",
        "rank": pd.array([pd.NA] * len(names), dtype="Int64"),
        "f_hz": f * spin_rate_hz,
        "f_norm": f,
        "f_unc_hz": np.nan,
        "amplitude": np.nan,
        "spin_rate_hz": spin_rate_hz,
        "mode": names,
        "mode_f_norm": f,
        "dev_from_mode_pct": 0.0,
        "paper_f_hz": paper * spin_rate_hz,
        "paper_f_norm": paper,
        "dev_from_paper_pct": 100.0 * (f - paper) / paper,
    })


def to_csv_text(table: pd.DataFrame) -> str:
    return table[list(TABLE_COLUMNS)].to_csv(index=False, float_format="%.10g", lineterminator="\n")


def to_markdown(table: pd.DataFrame, caption: str) -> str:
    """A GitHub-style Markdown table with units in the header and a caption above."""
    headers = [f"{c} [{u}]" if u else c for c, u in TABLE_COLUMNS.items()]
    lines = [caption, "", "| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for _, row in table[list(TABLE_COLUMNS)].iterrows():
        cells = []
        for c in TABLE_COLUMNS:
            v = row[c]
            if v is None or (not isinstance(v, str) and pd.isna(v)):
                cells.append("")
            elif isinstance(v, float | np.floating):
                cells.append(f"{v:.4g}" if c not in ("dev_from_mode_pct", "dev_from_paper_pct") else f"{v:+.2f}")
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_table(table: pd.DataFrame, out_stem: Path, caption: str) -> tuple[Path, Path]:
    """Write ``<stem>.csv`` and ``<stem>.md`` atomically."""
    csv_path = out_stem.with_suffix(".csv")
    md_path = out_stem.with_suffix(".md")
    write_text(csv_path, to_csv_text(table))
    write_text(md_path, to_markdown(table, caption))
    return csv_path, md_path
