"""Compare regenerated validation tables with the committed golden tables.

Per-column tolerances, stated here once: text columns and ranks must match
exactly; numbers within the tolerance below (absolute in the column's unit, or
relative). Rows are matched by (event, source, rank, mode), so a peak that
changes its mode or rank shows as a missing and an extra row.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pandas as pd

# column -> ("abs", tolerance in the column's unit) or ("rel", fraction)
TOLERANCES: dict[str, tuple[str, float]] = {
    "f_hz": ("abs", 2e-6),  # Hz: a fraction of a bin of the longest window
    "f_norm": ("abs", 5e-5),
    "f_unc_hz": ("rel", 0.05),
    "amplitude": ("rel", 0.02),
    "spin_rate_hz": ("abs", 1e-7),
    "mode_f_norm": ("abs", 1e-6),
    "dev_from_mode_pct": ("abs", 0.01),
    "paper_f_hz": ("abs", 0.0),
    "paper_f_norm": ("abs", 0.0),
    "dev_from_paper_pct": ("abs", 0.01),
    "f_fit": ("abs", 1e-6),
    "value": ("abs", 1e-9),
}
KEY = ["event", "source", "rank", "mode"]


@dataclass(frozen=True)
class Difference:
    table: str
    row: str
    column: str
    golden: object
    new: object
    allowed: str

    def __str__(self) -> str:
        return f"{self.table} [{self.row}] {self.column}: golden {self.golden} -> new {self.new} ({self.allowed})"


def _within(kind: str, tol: float, a: float, b: float) -> bool:
    if math.isnan(a) and math.isnan(b):
        return True
    if math.isnan(a) or math.isnan(b):
        return False
    if kind == "abs":
        return abs(a - b) <= tol
    return abs(a - b) <= tol * max(abs(a), abs(b))


def compare_tables(golden: pd.DataFrame, new: pd.DataFrame, name: str) -> list[Difference]:
    """Every difference beyond tolerance between two tables of the same kind."""
    diffs: list[Difference] = []
    missing_cols = [c for c in golden.columns if c not in new.columns]
    extra_cols = [c for c in new.columns if c not in golden.columns]
    for c in missing_cols:
        diffs.append(Difference(name, "-", c, "column", "absent", "columns must match"))
    for c in extra_cols:
        diffs.append(Difference(name, "-", c, "absent", "column", "columns must match"))
    key = [k for k in KEY if k in golden.columns and k in new.columns]

    def show(v) -> str:
        # A CSV column with blanks reads as float: show rank 2.0 as 2, a blank as "-".
        if isinstance(v, float):
            return "-" if math.isnan(v) else (str(int(v)) if v.is_integer() else repr(v))
        return str(v)

    def keyed(frame: pd.DataFrame) -> dict[str, pd.Series]:
        rows = {}
        for _, row in frame.iterrows():
            label = ", ".join(f"{k}={show(row[k])}" for k in key) if key else str(len(rows))
            rows[label] = row
        return rows

    g, n = keyed(golden), keyed(new)
    for label in g.keys() - n.keys():
        diffs.append(Difference(name, label, "*", "row", "missing", "every golden row must be reproduced"))
    for label in n.keys() - g.keys():
        diffs.append(Difference(name, label, "*", "absent", "new row", "no row may appear"))
    for label in sorted(g.keys() & n.keys()):
        for col in golden.columns:
            if col not in new.columns:
                continue
            a, b = g[label][col], n[label][col]
            if col in TOLERANCES:
                kind, tol = TOLERANCES[col]
                fa, fb = float(a) if not pd.isna(a) else math.nan, float(b) if not pd.isna(b) else math.nan
                if not _within(kind, tol, fa, fb):
                    diffs.append(Difference(name, label, col, a, b, f"{kind} tolerance {tol:g}"))
            elif not ((pd.isna(a) and pd.isna(b)) or str(a) == str(b)):
                diffs.append(Difference(name, label, col, a, b, "must match exactly"))
    return diffs
