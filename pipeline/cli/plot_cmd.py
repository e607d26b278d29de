"""`spinsail plot`: a quick look at any product, as a PNG."""

from __future__ import annotations

from pathlib import Path

import click

from spinsail.core.schemas import FIGURE_RATE_UNITS
from spinsail.pipeline.cli import params


@click.command()
@click.argument("file", type=click.Path(path_type=Path), metavar="FILE")
@click.option("--out", type=click.Path(path_type=Path),
              help="The PNG to write [default: FILE's stem, _ and its kind, .png, in the current folder: "
                   "surrogate_deployment_window.png].")
@click.option("--rate-unit", type=click.Choice(FIGURE_RATE_UNITS), default=FIGURE_RATE_UNITS[0], show_default=True,
              help="The unit of rates and of their spectra's amplitudes.")
@click.option("--json", "as_json", is_flag=True, help="Print what was written as JSON.")
def plot(file: Path, out: Path | None, rate_unit: str, as_json: bool) -> None:
    """Draw FILE, any product spinsail writes (telemetry, window, spectrum, peaks, MPM run or diagnostics), as a PNG.

    The kind of product is read from the file itself; `spinsail plot --help` lists what each
    kind gives. The figure is the quick look; `spinsail figures event` draws an event's figures
    as the report shows them.
    """
    from spinsail.pipeline.report import figures, quicklook

    if out is not None and out.suffix.lower() != ".png":
        raise click.BadParameter(f"{out}: give a .png file", param_hint="--out")
    kind = quicklook.kind_of(file)
    out = out if out is not None else Path.cwd() / f"{file.stem}_{kind.replace(' ', '_')}.png"
    figures.save(quicklook.quick_look(file, rate_unit, kind), out)
    if as_json:
        params.echo_json({"plot": str(out), "kind": kind}, indent=2, sort_keys=True)
    else:
        params.LOG.info(f"wrote {out}")
