"""`spinsail events`: list the event catalogue, or detect events in telemetry."""

from __future__ import annotations

from pathlib import Path

import click

from spinsail.core.errors import InputError
from spinsail.core.telemetry import read_telemetry
from spinsail.pipeline.analysis import guards
from spinsail.pipeline.analysis.events import (DEFAULT_HALF_WINDOW_S, candidates_to_events, detect_events,
                                               load_catalogue, utc_after, write_catalogue)
from spinsail.pipeline.campaign import examples
from spinsail.pipeline.cli import params


@click.group()
def events() -> None:
    """Event catalogue (name, kind, time, window) and detection from telemetry alone."""


@events.command("list")
@click.argument("catalogue", type=click.Path(path_type=Path), default=examples.ikaros_catalogue)
@click.option("--json", "as_json", is_flag=True, help="Print the catalogue as JSON.")
def list_events(catalogue: Path, as_json: bool) -> None:
    """Print the events of CATALOGUE (TOML) [default: the bundled IKAROS catalogue, events.toml of `spinsail example ikaros`]."""
    items = load_catalogue(catalogue)
    if as_json:
        params.echo_json([e.__dict__ for e in items], indent=2)
        return
    rows = [("name", "kind", "time (utc or t [s])", "window start [s]", "duration [s]", "axis", "telemetry")]
    rows += [(e.name, e.kind, e.utc or f"{e.t_s:g}", f"{e.window_start_s:g}", f"{e.window_duration_s:g}", e.axis,
              e.telemetry or "-") for e in items]
    click.echo(_table(rows))


@events.command("detect")
@click.argument("telemetry", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), help="Write the detected events as a catalogue (TOML).")
@click.option("--json", "as_json", is_flag=True, help="Print the candidates as JSON.")
@params.option("--half-window-s", "half_window_s", old="--half-window", type=params.POSITIVE, default=DEFAULT_HALF_WINDOW_S, show_default=True,
              help="Averaging span [s] before and after each instant for steps and energy rises.")
@click.option("--flag-column",
              help="Thruster flag channel (bit k-1 = thruster k) [default: an extra column named *thruster*].")
def detect(telemetry: Path, out: Path | None, as_json: bool, half_window_s: float, flag_column: str | None) -> None:
    """Find candidate events in canonical TELEMETRY: spin-rate steps, transverse-rate energy onsets, thruster pulses."""
    frame, meta = read_telemetry(telemetry)
    guards.enough_rows(frame, 2, telemetry, "event detection")
    guards.output_not_input(out, "--out", [telemetry])
    if flag_column is None:
        flags = [c for c in frame.columns if "thruster" in c]
        flag_column = flags[0] if flags else None
    elif flag_column not in frame.columns:
        raise InputError(f"{telemetry}: no column {flag_column!r}; channels: {', '.join(frame.columns)}")
    if not half_window_s > 0:
        raise InputError(f"--half-window-s {half_window_s:g}: give a positive span in seconds")
    flag = frame[flag_column].to_numpy() if flag_column else None
    t = frame["t"].to_numpy()
    found = detect_events(t, frame["wx"].to_numpy(), frame["wy"].to_numpy(), frame["wz"].to_numpy(),
                          float(meta["sample_period_s"]), flag, half_window_s)
    epoch = meta.get("epoch_utc")
    if as_json:
        params.echo_json({
            "source": meta["source"], "telemetry": str(telemetry), "epoch_utc": epoch,
            "units": {"t_s": "s since epoch_utc", "spin_step_hz": "Hz", "energy_ratio": "1", "burst_end_s": "s"},
            "candidates": [{**c.__dict__, "utc": utc_after(epoch, c.t_s) if epoch else None} for c in found],
        }, indent=2)
    else:
        label = " [SURROGATE telemetry]" if meta["source"] == "surrogate" else ""
        rows = [("t [s]", "utc", "kind", "evidence")]
        rows += [(f"{c.t_s:.0f}", utc_after(epoch, c.t_s) if epoch else "-", c.kind, "; ".join(c.evidence))
                 for c in found]
        click.echo(f"{len(found)} candidate event(s) in {telemetry}{label}")
        click.echo(_table(rows))
    if out is not None:
        catalogue = candidates_to_events(found, float(t[-1]), meta.get("raw_file"), epoch)
        header = (f"Events detected by spinsail events detect in {telemetry} (source {meta['source']}).\n"
                  "Window: start offset from the event [s] and duration [s].")
        write_catalogue(out, catalogue, header)
        if not as_json:
            click.echo(f"  -> {out}")


def _table(rows: list[tuple]) -> str:
    widths = [max(len(str(r[i])) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(str(v).ljust(w) for v, w in zip(r, widths, strict=True)).rstrip() for r in rows)

