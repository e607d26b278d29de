"""`spinsail figures` and `spinsail report`: the pictures and the one-file HTML report."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import click
import numpy as np

from spinsail.core.atomic import write_text
from spinsail.ingest.canonical import read_telemetry
from spinsail.core.errors import InputError
from spinsail.pipeline import figures as fig
from spinsail.pipeline import report as rep
from spinsail.pipeline.cli.match_cmd import TABLES, config_modes
from spinsail.pipeline.products import read_spectrum
from spinsail.sim.config import load_config
from spinsail.sim.mass import mass_properties
from spinsail.pipeline.cli import params as P
from spinsail.pipeline import guards

SOURCE_LABEL = {"surrogate": "SURROGATE telemetry (not flight data)", "flight": "flight telemetry",
                "mpm": "MPM simulation"}


def _label(meta: dict) -> str:
    return SOURCE_LABEL.get(meta.get("source"), str(meta.get("source")))


@click.group(name="figures")
def figures() -> None:
    """Figures: body rates and wx spectra of an event (like Figs. 7, 8, 14, 15), the sail mesh."""


@figures.command("event")
@click.option("--event", type=click.Choice(sorted(TABLES)), required=True, help="deployment or reorientation.")
@click.option("--telemetry", "telemetry", type=click.Path(path_type=Path), multiple=True, required=True,
              help="Canonical telemetry files (t [s], rates [rad/s]) to plot; repeat for telemetry and MPM.")
@click.option("--spectrum", "spectra", type=click.Path(path_type=Path), multiple=True, required=True,
              help="Spectrum files of the same event (from spinsail spectrum); repeat per source.")
@click.option("--config", type=click.Path(path_type=Path), default=Path("sim/configs/ikaros.toml"),
              show_default=True, help="Spacecraft config whose FMM modes are marked on the spectra.")
@click.option("--event-time-s", type=P.ANY, help="Event time [s since the telemetry epoch], drawn as a line.")
@click.option("--f-max-hz", type=P.POSITIVE, default=0.5, show_default=True, help="Upper end of the spectra [Hz].")
@click.option("--out-dir", type=click.Path(path_type=Path), default=Path("outputs/figures"), show_default=True)
def event_cmd(event, telemetry, spectra, config, event_time_s, f_max_hz, out_dir) -> None:
    """Body rates through EVENT and the wx spectra with B0, B1, B2 marked."""
    modes, _ = config_modes(config, exact=False)
    series = []
    for path in telemetry:
        frame, meta = read_telemetry(path)
        series.append((_label(meta), frame["t"].to_numpy(), frame["wx"].to_numpy(), frame["wy"].to_numpy(),
                       frame["wz"].to_numpy()))
    title = {"deployment": "After second-stage deployment", "reorientation": "Reorientation, thrusters 3 and 4"}[event]
    rates = fig.save(fig.body_rates(series, title, event_time_s), out_dir / f"rates_{event}.png")
    spec_series = []
    spin = None
    for path in spectra:
        frame, meta = read_spectrum(path)
        if "amp_wx" not in frame:
            raise InputError(f"{path}: no amp_wx column; make an amplitude spectrum with spinsail spectrum")
        spin = spin or meta.get("spin_rate_hz")
        spec_series.append((f"{_label(meta)}, spin {meta.get('spin_rate_hz', float('nan')):.4f} Hz",
                            frame["f_hz"].to_numpy(), frame["amp_wx"].to_numpy()))
    if spin is None:
        raise InputError(f"{spectra[0]}: no spin_rate_hz in its metadata; rerun spinsail spectrum")
    modes_hz = {name: b * spin for name, b in modes.items()}
    specs = fig.save(fig.spectra(spec_series, modes_hz, title, f_max_hz), out_dir / f"spectra_{event}.png")
    click.echo(f"wrote {rates}, {specs}")


@figures.command("mesh")
@click.argument("snapshots", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), default=Path("outputs/figures/sail_mesh_deployment.png"),
              show_default=True)
@click.option("--count", type=P.count(1, 1000), default=4, show_default=True, help="How many snapshots to draw, evenly spread.")
def mesh_cmd(snapshots, out, count) -> None:
    """The sail mesh at a few instants of an MPM run (snapshots .npz from spinsail mpm run)."""
    if not snapshots.is_file():
        raise InputError(f"{snapshots}: no such snapshot file; spinsail mpm run writes one beside its output")
    try:
        data = np.load(snapshots)
        t, x, tri = data["t"], data["x"], data["triangles"]  # s, m (inertial), node indices
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{snapshots}: not an MPM snapshot file ({type(exc).__name__}: {exc})") from None
    guards.snapshot_arrays(t, x, tri, snapshots)
    pick = np.unique(np.linspace(0, len(t) - 1, min(count, len(t))).round().astype(int))
    frames = x[pick]
    # Plot in the body's spin plane: remove each snapshot's mean offset along z.
    frames = frames - frames.mean(axis=1, keepdims=True) * np.array([0.0, 0.0, 1.0])
    labels = [f"t = {t[i]:.0f} s" for i in pick]
    path = fig.save(fig.sail_mesh(frames, tri, "MPM sail during second-stage deployment", labels), out)
    click.echo(f"wrote {path}")


FIGURE_CAPTIONS = {
    "rates_deployment.png": "Body rates through the second-stage deployment (compare Fig. 7).",
    "spectra_deployment.png": "Amplitude spectra of wx after deployment, FMM modes marked (compare Fig. 8).",
    "rates_reorientation.png": "Body rates through the reorientation with thrusters 3 and 4 (compare Fig. 14).",
    "spectra_reorientation.png": "Amplitude spectra of wx after reorientation, FMM modes marked (compare Fig. 15).",
    "fmm_mode_diagram.png": "FMM modes B0, B1, B2 against I2/I1 (Table 2's body ratios).",
    "sail_mesh_deployment.png": "The MPM sail mesh during deployment, coloured by out-of-plane deflection.",
}


@click.command()
@click.option("--tables", "tables_dir", type=click.Path(path_type=Path), default=Path("outputs/tables"),
              show_default=True, help="Folder with table2_fmm.csv, table3_deployment.csv, table4_reorientation.csv.")
@click.option("--figures", "figures_dir", type=click.Path(path_type=Path), default=Path("outputs/figures"),
              show_default=True, help="Folder with the PNG figures.")
@click.option("--config", type=click.Path(path_type=Path), default=Path("sim/configs/ikaros.toml"), show_default=True)
@click.option("--note", "notes", multiple=True, help="Extra provenance lines (e.g. the MPM preset).")
@click.option("--out", type=click.Path(path_type=Path), default=Path("outputs/report.html"), show_default=True)
def report(tables_dir, figures_dir, config, notes, out) -> None:
    """One self-contained HTML report: tables, figures, configuration, assumptions, provenance."""
    guards.output_not_input(out, "--out", [config])
    craft = load_config(config)
    mp = mass_properties(craft)
    modes, params = config_modes(config, exact=False)
    sections: list = []
    sources = set()
    for stem, name in (("table3_deployment", "Table 3"), ("table4_reorientation", "Table 4")):
        path = tables_dir / f"{stem}.csv"
        if not path.is_file():
            sections.append(rep.Text(f"{name}: not produced", f"{path} does not exist; run spinsail match."))
            continue
        frame = guards.read_table(path, ("source",), "regenerate it with spinsail match")
        sources |= set(frame["source"])
        md = (tables_dir / f"{stem}.md")
        caption = md.read_text(encoding="utf-8").splitlines()[0] if md.is_file() else name
        sections.append(rep.Table(f"{name}: {stem.split('_', 1)[1]}", caption, frame))
    t2 = tables_dir / "table2_fmm.csv"
    if not t2.is_file():
        raise InputError(f"{t2}: missing; run spinsail fmm table2 --out-dir {tables_dir}")
    t2f = guards.read_table(t2, ("nsc", "i1_over_ix", "rel_err", "within_printed_digits"),
                            "regenerate it with spinsail fmm table2")
    fit = (f"Fitted body-inertia pair (least squares over all twelve entries): Nsc = Iz/Ix = {t2f['nsc'].iloc[0]:.6g}, "
           f"I1/Ix = {t2f['i1_over_ix'].iloc[0]:.6g}; worst relative error {t2f['rel_err'].abs().max():.3g}; "
           f"all entries within printed digits: {bool(t2f['within_printed_digits'].all())}.")
    sections.append(rep.Table("Table 2: FMM modes reproduced", fit, t2f.drop(columns=["nsc", "i1_over_ix"])))
    for png in sorted(figures_dir.glob("*.png")):
        sections.append(rep.Figure(png.stem.replace("_", " "), FIGURE_CAPTIONS.get(png.name, png.name),
                                   png.read_bytes()))
    summary = "\n".join([
        f"config: {config}",
        f"I1 = {mp.i1:.6g} kg m^2, I2 = {mp.i2:.6g} kg m^2, I3 = {mp.i3:.6g} kg m^2, ra = {mp.ra_m:.6g} m",
        f"Ix = {mp.ix:.6g} kg m^2, Iz = {mp.iz:.6g} kg m^2 (hub: body and tethers); "
        f"I = {mp.i:.6g}, J = {mp.j:.6g} kg m^2",
        f"I2/I1 = {params['i2_over_i1']:.6g}, Nsc = {params['nsc']:.6g}, I1/Ix = {params['i1_over_ix']:.6g}",
        f"FMM (paper's form): B0 = {modes['B0']:.5g}, B1 = {modes['B1']:.5g}, B2 = {modes['B2']:.5g} f_spin",
        f"masses: sail {mp.sail_mass_kg:.4g} kg, body {mp.body_mass_kg:.4g} kg, tethers {mp.tether_mass_kg:.4g} kg",
    ])
    sections.append(rep.Text("Mass model and FMM parameters", summary))
    sections.append(rep.Text("Configuration and its assumptions (as written, with their comments)",
                             config.read_text(encoding="utf-8")))
    surrogate = "surrogate" in sources or not sources
    provenance = (
        "Inputs: " + ("the telemetry is a SURROGATE, flight-like data set generated by sim/surrogate.py, "
                      "NOT IKAROS flight data (none is public). " if surrogate else "flight telemetry as ingested. ")
        + "MPM rows come from spinsail's own Multi Particle Model runs of the same events. "
        "paper_* columns are the values published by Mori et al. (Tables 2-4; Table 4's normalisation corrected). "
        + " ".join(notes)
    )
    html_text = rep.render("spinsail validation report: IKAROS", provenance, sections)
    write_text(out, html_text)
    click.echo(f"wrote {out} ({len(html_text) / 1e6:.2f} MB, {len(sections)} sections)")
