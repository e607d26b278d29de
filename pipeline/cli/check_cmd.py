"""`spinsail check`: regenerated validation tables against the committed golden tables."""

from __future__ import annotations

import json
from pathlib import Path

import click
import pandas as pd

from spinsail.core.errors import InputError
from spinsail.pipeline.check import TOLERANCES, compare_tables
from spinsail.pipeline.cli import CheckFailed

GOLDEN_TABLES = ("table2_fmm.csv", "table3_deployment.csv", "table4_reorientation.csv")


def _read(path: Path) -> pd.DataFrame:
    try:
        return pd.read_csv(path, comment="#")
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise InputError(f"{path}: cannot be read as a CSV table ({exc})") from None


@click.command()
@click.option("--tables", "tables_dir", type=click.Path(path_type=Path), required=True,
              help="Folder of freshly generated tables (e.g. outputs/ci/tables).")
@click.option("--golden", "golden_dir", type=click.Path(path_type=Path), required=True,
              help="Folder of committed golden tables (e.g. outputs/golden/ci).")
@click.option("--json", "as_json", is_flag=True, help="Print the differences as JSON.")
def check(tables_dir, golden_dir, as_json) -> None:
    """Compare the tables in TABLES with the golden ones, column by column within stated tolerances.

    Exit 0 when every golden value is reproduced, 1 with a readable list of what moved.
    Tolerances: text columns and ranks exactly; numbers as in pipeline/check.py.
    """
    if not golden_dir.is_dir():
        raise InputError(f"{golden_dir}: no golden tables; create them with make golden PRESET=...")
    goldens = sorted(p for p in golden_dir.glob("*.csv"))
    if not goldens:
        raise InputError(f"{golden_dir}: holds no .csv tables; create them with make golden PRESET=...")
    diffs = []
    for golden in goldens:
        new = tables_dir / golden.name
        if not new.is_file():
            raise InputError(f"{new}: missing; regenerate the tables (make tables PRESET=...) before checking")
        diffs += compare_tables(_read(golden), _read(new), golden.name)
    if as_json:
        click.echo(json.dumps([d.__dict__ for d in diffs], indent=2, default=str))
    else:
        click.echo(f"compared {len(goldens)} table(s) in {tables_dir} with {golden_dir}")
        for d in diffs:
            click.echo(f"  {d}")
    if diffs:
        raise CheckFailed(f"{len(diffs)} value(s) moved beyond tolerance (tolerances: "
                          + ", ".join(f"{k} {v[0]} {v[1]:g}" for k, v in TOLERANCES.items()) + ")")
    click.echo("all golden values reproduced")
