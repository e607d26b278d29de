"""The FMM stages of a campaign: the published FMM table reproduced, and the FMM mode diagram."""

from __future__ import annotations

from pathlib import Path

from spinsail.pipeline.compare import fmmtables
from spinsail.pipeline.report import figures
from spinsail.pipeline.validation.steps.figures import DRAWING
from spinsail.sim import fmm
from spinsail.sim.config import load_config


def published_table(printed: tuple, citation: str, folder: Path) -> None:
    """The published FMM table (``printed``: rows as the campaign gives them) reproduced, into ``folder``."""
    fmmtables.write_table2(fmm.fit_table2(printed), folder, citation)


def mode_diagram(craft: Path, printed: tuple, png: Path, csv_path: Path) -> None:
    """The FMM modes against I2/I1 (CSV and figure): for the body ratios fitted to ``printed`` if the
    campaign has a published table, else for the craft's own."""
    if printed:
        fit = fmm.fit_table2(printed)
        nsc, a, source = fit.nsc, fit.i1_over_ix, "fit to the published table"
    else:
        p = fmm.craft_modes(load_config(craft)).params
        nsc, a, source = p.nsc, p.i1_over_ix, craft.name
    rows = fmmtables.mode_sweep(nsc, a, 197)
    fmmtables.write_mode_sweep(rows, csv_path)
    with DRAWING:
        figures.save(figures.mode_diagram(rows, nsc, a, source, printed), png, dpi=120)
