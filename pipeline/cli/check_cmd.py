"""`spinsail check`: regenerated validation tables against the committed golden tables."""

from __future__ import annotations

import shutil
from pathlib import Path

import click
import pandas as pd

from spinsail.core import products
from spinsail.core.errors import InputError
from spinsail.pipeline.compare.check import (DEFAULT_TOLERANCES, compare_tables, cross_environment_scatter,
                                             derive_tolerances, load_tolerances, tolerance_rules, widen_for_scatter)
from spinsail.pipeline.cli import CheckFailed
from spinsail.pipeline.cli.params import echo_json

TOLERANCES_FILE = "tolerances.csv"
# Tolerances are factors and sigmas, six significant digits say more than they are known to.
TOLERANCE_FLOAT_FORMAT = "%.6g"


def _read(path: Path) -> pd.DataFrame:
    return products.read_csv(path, kind="a CSV table", hint="regenerate it (make validate PRESET=...)")


def _table_files(folder: Path) -> list[Path]:
    """The tables a golden set holds: comparison tables, Table 2, ensemble tables.

    Not peaks (the comparison tables hold the ones compared), sweeps, or verdicts (words drawn from the
    comparison and ensemble tables, which are checked with their tolerances).
    """
    keep = []
    for p in sorted(folder.glob("*.csv")):
        if p.name == TOLERANCES_FILE or p.name.startswith(("peaks_", "fmm_sweep", "verdict_")):
            continue
        keep.append(p)
    return keep


def _scatter(tables: list[Path], other_dir: Path, tolerances: dict) -> pd.DataFrame:
    missing = [p.name for p in tables if not (other_dir / p.name).is_file()]
    if missing:
        raise InputError(f"{other_dir}: lacks {', '.join(missing)}; make the tables in the other environment first")
    return cross_environment_scatter({p.name: _read(p) for p in tables},
                                     {p.name: _read(other_dir / p.name) for p in tables}, tolerances)


def scatter_markdown(scatter: pd.DataFrame, here: Path, there: Path) -> str:
    """The values that differ between two environments' tables, beside their tolerances."""
    lines = [f"Values that differ between {here} and {there} ({len(scatter)}; every other gated value is "
             "bit-identical):", "",
             "| table | event | source | mode | column | here | there | difference | tolerance |",
             "|---|---|---|---|---|---:|---:|---:|---:|"]
    for r in scatter.itertuples(index=False):
        d = f"x{r.difference:.4g}" if r.kind == "factor" else f"{r.difference:.3g}"
        t = f"x{r.tolerance:.4g}" if r.kind == "factor" else f"{r.tolerance:.3g} {r.kind}"
        lines.append(f"| {r.table} | {r.event} | {r.source or '-'} | {r.mode} | {r.column} | {r.value:.6g} | "
                     f"{r.other:.6g} | {d} | {t} |")
    return "\n".join(lines)


@click.command()
@click.option("--tables", "tables_dir", type=click.Path(path_type=Path), required=True,
              help="Folder of freshly generated tables (e.g. outputs/ci/tables).")
@click.option("--golden", "golden_dir", type=click.Path(path_type=Path), required=True,
              help="Folder of committed golden tables (e.g. outputs/golden/ci), with tolerances.csv.")
@click.option("--accept", is_flag=True,
              help="Make TABLES the golden tables: copy them into GOLDEN and derive tolerances.csv from their "
                   "ensemble spread (review the diff before committing).")
@click.option("--scatter", "scatter_dir", type=click.Path(path_type=Path),
              help="Folder of the same tables made in another floating-point environment (make golden makes "
                   "them). With --accept, every value that differs there gets a tolerance of at least 3 times "
                   "its difference; without, the differences are listed beside their tolerances (Markdown).")
@click.option("--environment", default="another floating-point environment", show_default=True,
              help="How the --scatter tables were made, in words (recorded in tolerances.csv).")
@click.option("--json", "as_json", is_flag=True, help="Print the differences as JSON.")
def check(tables_dir, golden_dir, accept, scatter_dir, environment, as_json) -> None:
    """Compare the tables in TABLES with the golden ones, row by (event, source, mode), within tolerances.

    Exit 0 when every golden value is reproduced, 1 with a readable list of what moved. The tolerances
    are in GOLDEN/tolerances.csv (three sigma of the MPM ensemble, the telemetry's f_unc_hz) and, for
    other columns, pipeline/compare/check.py.
    """
    if accept:
        tables = _table_files(tables_dir)
        if not tables:
            raise InputError(f"{tables_dir}: holds no tables; run spinsail validate first")
        golden_dir.mkdir(parents=True, exist_ok=True)
        for p in tables:
            shutil.copyfile(p, golden_dir / p.name)
        ensembles = {str(f["event"].iloc[0]): f for f in (_read(p) for p in tables if p.name.startswith("ensemble_"))
                     if len(f)}
        tol = derive_tolerances([golden_dir / p.name for p in tables], ensembles)
        if scatter_dir is not None:
            tol = widen_for_scatter(tol, _scatter(tables, scatter_dir, tolerance_rules(tol)), environment)
        products.write_csv(golden_dir / TOLERANCES_FILE, tol, float_format=TOLERANCE_FLOAT_FORMAT)
        click.echo(f"copied {len(tables)} table(s) into {golden_dir}; {len(tol)} tolerance(s) in "
                   f"{golden_dir / TOLERANCES_FILE}")
        return
    if not golden_dir.is_dir():
        raise InputError(f"{golden_dir}: no golden tables; create them with make golden PRESET=...")
    goldens = _table_files(golden_dir)
    if not goldens:
        raise InputError(f"{golden_dir}: holds no .csv tables; create them with make golden PRESET=...")
    tolerances = load_tolerances(golden_dir / TOLERANCES_FILE)
    diffs = []
    for golden in goldens:
        new = tables_dir / golden.name
        if not new.is_file():
            raise InputError(f"{new}: missing; regenerate the tables (make validate PRESET=...) before checking")
        diffs += compare_tables(_read(golden), _read(new), golden.name, tolerances)
    if scatter_dir is not None:
        scatter = _scatter([tables_dir / g.name for g in goldens], scatter_dir, tolerances)
        click.echo(scatter_markdown(scatter, tables_dir, scatter_dir))
    if as_json:
        echo_json([d.__dict__ for d in diffs], indent=2)
    else:
        click.echo(f"compared {len(goldens)} table(s) in {tables_dir} with {golden_dir} "
                   f"({len(tolerances)} tolerances from {TOLERANCES_FILE})")
        for d in diffs:
            click.echo(f"  {d}")
    if diffs:
        raise CheckFailed(f"{len(diffs)} value(s) moved beyond tolerance; the tolerances are in "
                          f"{golden_dir / TOLERANCES_FILE} and, for other columns, "
                          + ", ".join(f"{k} {v[0]} {v[1]:g}" for k, v in DEFAULT_TOLERANCES.items()
                                      if k in ("f_norm", "amplitude", "f_unc_hz")))
    click.echo("all golden values reproduced")
