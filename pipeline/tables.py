"""Comparison tables of one event (CSV for machines, Markdown for people): writer and reader.

The columns and their units are :data:`spinsail.core.schemas.MATCH_COLUMNS`; the rows are
built by :func:`spinsail.pipeline.match.event_table`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from spinsail.core.atomic import write_text
from spinsail.core.errors import InputError
from spinsail.core.inputs import input_file
from spinsail.core.schemas import MATCH_COLUMNS

TABLE_COLUMNS = MATCH_COLUMNS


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


def write_table(table: pd.DataFrame, out_stem: Path, caption: str, *, csv_text=None, markdown=None
                ) -> tuple[Path, Path]:
    """Write ``<stem>.csv`` and ``<stem>.md`` atomically (a comparison table unless other renderers are given).

    ``csv_text(table)`` and ``markdown(table, caption)`` render the two files; the defaults are this
    module's, for :data:`TABLE_COLUMNS`.
    """
    out_stem = Path(out_stem)
    csv_path = out_stem.with_name(out_stem.name + ".csv")
    md_path = out_stem.with_name(out_stem.name + ".md")
    write_text(csv_path, (csv_text or to_csv_text)(table))
    write_text(md_path, (markdown or to_markdown)(table, caption))
    return csv_path, md_path


def read_table(path: Path) -> tuple[pd.DataFrame, str]:
    """A comparison table as :func:`write_table` wrote it: (frame, caption from the Markdown beside it)."""
    path = input_file(path, "product")
    try:
        frame = pd.read_csv(path, comment="#")
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot be read as a comparison table ({exc}); rerun spinsail match") from None
    md = path.with_suffix(".md")
    caption = md.read_text(encoding="utf-8").splitlines()[0] if md.is_file() else path.stem
    return frame, caption
