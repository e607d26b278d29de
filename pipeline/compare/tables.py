"""Comparison tables of one event (CSV for machines, Markdown for people): writer and reader.

The columns and their units are :data:`spinsail.core.schemas.MATCH_COLUMNS`; the rows are
built by :func:`spinsail.pipeline.compare.match.event_table`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from spinsail.core import products
from spinsail.core.schemas import MATCH_COLUMNS

TABLE_COLUMNS = MATCH_COLUMNS


def to_csv_text(table: pd.DataFrame) -> str:
    """The comparison table's CSV: its columns in schema order, :data:`products.TABLE_FLOAT_FORMAT`."""
    return products.csv_text(table[list(TABLE_COLUMNS)])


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


def write_table(table: pd.DataFrame, out_stem: Path, caption: str, *, columns: Mapping[str, str] = TABLE_COLUMNS,
                header_comment: str | None = None, markdown=None) -> tuple[Path, Path]:
    """Write ``<stem>.csv`` and ``<stem>.md`` atomically (a comparison table unless told otherwise).

    The CSV holds ``columns`` (name -> unit) in their order, below ``header_comment`` (``#`` lines)
    if given; ``markdown(table, caption)`` renders the Markdown (default: :func:`to_markdown`).
    """
    out_stem = Path(out_stem)
    csv_path = out_stem.with_name(out_stem.name + ".csv")
    md_path = out_stem.with_name(out_stem.name + ".md")
    products.write_csv(csv_path, table[list(columns)], header_comment=header_comment)
    products.write_markdown(md_path, (markdown or to_markdown)(table, caption))
    return csv_path, md_path


def read_caption(csv_path: Path, hint: str) -> str:
    """The caption of a table: the first line of the Markdown beside ``csv_path``, or its stem without one."""
    md = Path(csv_path).with_suffix(".md")
    if not md.is_file():
        return Path(csv_path).stem
    return (products.read_markdown(md, kind="a table's Markdown", hint=hint).splitlines() or [""])[0]


def read_table(path: Path) -> tuple[pd.DataFrame, str]:
    """A comparison table as :func:`write_table` wrote it: (frame, caption from the Markdown beside it)."""
    hint = "rerun spinsail match"
    frame = products.read_csv(path, kind="a comparison table", hint=hint)
    return frame, read_caption(path, hint)
