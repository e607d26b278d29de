"""`spinsail match`: peaks of telemetry and MPM against the FMM modes; Tables 3 and 4."""

from __future__ import annotations

import json
from pathlib import Path

import click
import pandas as pd

from spinsail.core.errors import InputError
from spinsail.core.tomlfile import decode_text
from spinsail.pipeline import guards
from spinsail.pipeline.match import DEFAULT_TOLERANCE
from spinsail.pipeline.published import EVENTS, TABLE2_IKAROS
from spinsail.pipeline.tables import fmm_rows, peak_rows, write_table
from spinsail.sim.config import load_config
from spinsail.sim.fmm import modes as fmm_modes
from spinsail.sim.fmm import params_from_mass
from spinsail.sim.mass import mass_properties
from spinsail.pipeline.cli import params as P

# event -> (file stem, the paper's table, caption)
TABLES = {
    "deployment": ("table3_deployment", "Table 3", "peaks of wx after the second-stage deployment"),
    "reorientation": ("table4_reorientation", "Table 4", "peaks of wx after reorientation with thrusters 3 and 4"),
}
PEAK_FIELDS = ("rank", "f_hz", "f_norm", "amplitude", "prominence", "f_unc_hz")


def read_peaks_json(path: Path) -> tuple[pd.DataFrame, dict]:
    """A peaks file as `spinsail peaks --out X.json` writes it: (peaks frame, metadata)."""
    if not path.is_file():
        raise InputError(f"{path}: no such peaks file; make it with spinsail peaks SPECTRUM --out {path.name}")
    try:
        doc = json.loads(decode_text(path.read_bytes(), path, "peaks"))
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not JSON ({exc}); give the .json written by spinsail peaks") from None
    guards.peaks_document(doc, path)
    if doc.get("product") != "peaks":
        raise InputError(f"{path}: not a peaks file (product {doc.get('product')!r}); give spinsail peaks' JSON")
    frame = pd.DataFrame(doc.get("peaks", []))
    missing = [c for c in PEAK_FIELDS if c not in frame.columns] if len(frame) else []
    if missing:
        raise InputError(f"{path}: peaks lack field(s) {', '.join(missing)}; rerun spinsail peaks")
    if "spin_rate_hz" not in doc:
        raise InputError(f"{path}: no spin_rate_hz; rerun spinsail peaks on a spectrum with a spin estimate")
    if len(frame) == 0:
        frame = pd.DataFrame({c: pd.Series(dtype=float) for c in PEAK_FIELDS})
    return frame, doc


def config_modes(config: Path, exact: bool) -> tuple[dict[str, float], dict]:
    """B0, B1, B2 of the FMM for a spacecraft config (normalised), and the parameters used."""
    mp = mass_properties(load_config(config))
    p = params_from_mass(mp, exact=exact)
    m = fmm_modes(p)
    if not m.stable:
        raise InputError(f"{config}: the FMM of this craft is unstable ({m.reason}); no modes to match against")
    return {"B0": m.b0, "B1": m.b1, "B2": m.b2}, {
        "i2_over_i1": mp.i2_over_i1, "nsc": mp.nsc, "i1_over_ix": mp.i1_over_ix, "exact": exact,
    }


@click.command()
@click.option("--event", type=click.Choice(sorted(TABLES)), required=True,
              help="Which event: deployment (Table 3) or reorientation (Table 4).")
@click.option("--telemetry", "telemetry_peaks", type=click.Path(path_type=Path), required=True,
              help="Peaks JSON of the telemetry window (flight or surrogate), from spinsail peaks.")
@click.option("--mpm", "mpm_peaks", type=click.Path(path_type=Path),
              help="Peaks JSON of the MPM run of the same event, from spinsail peaks.")
@click.option("--config", type=click.Path(path_type=Path), default=Path("sim/configs/ikaros.toml"),
              show_default=True, help="Spacecraft config whose FMM modes the peaks are matched against.")
@click.option("--exact", is_flag=True, help="Use the exact hinged-line FMM (flap inertia I3) instead of the paper's.")
@click.option("--n-peaks", type=P.count(1), default=3, show_default=True, help="Highest peaks per source in the table.")
@click.option("--tolerance", type=P.OPEN_FRACTION, default=DEFAULT_TOLERANCE, show_default=True,
              help="Largest relative distance |f - B| / B at which a peak is matched to mode B.")
@click.option("--out-dir", type=click.Path(path_type=Path), default=Path("outputs/tables"), show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print the table as JSON records.")
def match(event, telemetry_peaks, mpm_peaks, config, exact, n_peaks, tolerance, out_dir, as_json) -> None:
    """Match peaks to the FMM modes B0, B1, B2 and write the paper-shaped table for EVENT.

    Writes outputs/tables/table3_deployment.{csv,md} or table4_reorientation.{csv,md}.
    """
    if n_peaks < 1:
        raise InputError(f"--n-peaks {n_peaks}: give at least 1")
    if not 0 < tolerance < 1:
        raise InputError(f"--tolerance {tolerance}: give a fraction between 0 and 1, e.g. 0.08")
    published = EVENTS[event]
    modes, params = config_modes(config, exact)
    parts = []
    sources = []
    tel, tel_meta = read_peaks_json(telemetry_peaks)
    tel_source = tel_meta.get("source", "flight")
    parts.append(peak_rows(event, tel_source, tel, tel_meta["spin_rate_hz"], modes, published, n_peaks, tolerance))
    sources.append(tel_source)
    if mpm_peaks is not None:
        mpm, mpm_meta = read_peaks_json(mpm_peaks)
        parts.append(peak_rows(event, "mpm", mpm, mpm_meta["spin_rate_hz"], modes, published, n_peaks, tolerance))
        sources.append("mpm")
    parts.append(fmm_rows(event, modes, tel_meta["spin_rate_hz"], TABLE2_IKAROS))
    table = pd.concat(parts, ignore_index=True)
    stem, paper_table, what = TABLES[event]
    label = "SURROGATE telemetry (not flight data)" if tel_source == "surrogate" else f"{tel_source} telemetry"
    caption = (
        f"{paper_table} reproduced: {what}. Telemetry: {label}; "
        f"{'MPM run of the same event; ' if mpm_peaks else 'no MPM run given; '}"
        f"FMM of {config} (I2/I1 = {params['i2_over_i1']:.4g}, Nsc = {params['nsc']:.4g}, "
        f"I1/Ix = {params['i1_over_ix']:.4g}{', exact hinged-line form' if exact else ''}). "
        f"Peaks ranked by height; matched to the nearest mode within {100 * tolerance:g} %. "
        f"paper_* columns: the published peak of the same source and mode (Table 4 normalisation corrected, physics.md section 4)."
    )
    csv_path, md_path = write_table(table, out_dir / stem, caption)
    if as_json:
        click.echo(table.to_json(orient="records", indent=2))
    else:
        shown = table[["source", "rank", "f_hz", "f_norm", "mode", "dev_from_mode_pct", "paper_f_norm",
                       "dev_from_paper_pct"]]
        click.echo(caption)
        click.echo(shown.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        click.echo(f"wrote {csv_path}, {md_path}")
