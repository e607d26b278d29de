"""The match stage of a campaign: an event's comparison table against the FMM modes and published values.

The stage is called with the plain values it uses, the ones its caption prints included (the
campaign's name, the event's title): its stamp records them, so a renamed campaign or a retitled
event writes the table again. Nothing here imports the campaign model, which reaches the MPM.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from spinsail.core.telemetry import DEFAULT_SOURCE
from spinsail.core.telemetry import source_label
from spinsail.pipeline.analysis import chain
from spinsail.pipeline.compare import match, tables


def match_event(campaign_name: str, event: str, title: str, axis: str, craft_name: str, strategy: str,
                tolerance: float, n_peaks: int, references: Sequence[match.Reference], lines: Mapping[str, float],
                telemetry_peaks: Path, mpm_peaks: Path | None, modes: dict[str, float], dest: Path
                ) -> tuple[Path, Path]:
    """Write the comparison table of one event (CSV and Markdown) from its peaks files.

    ``lines``: the event's expected lines {name: f / f_spin}; ``mpm_peaks`` None: no MPM rows (a
    first table, while the MPM runs, or an event without one).
    """
    tel, tel_doc = chain.read_peaks(telemetry_peaks)
    sources = [match.PeakSource(tel_doc.get("source", DEFAULT_SOURCE), tel, float(tel_doc["spin_rate_hz"]))]
    if mpm_peaks is not None:
        mpm, mpm_doc = chain.read_peaks(mpm_peaks)
        sources.append(match.PeakSource("mpm", mpm, float(mpm_doc["spin_rate_hz"])))
    table = match.event_table(event, sources, modes, tuple(references), n_peaks=n_peaks, strategy=strategy,
                              tolerance=tolerance, lines=dict(lines))
    caption = table_caption(campaign_name, title, axis, craft_name, strategy, tolerance, references, lines,
                            sources[0].source, mpm_peaks is not None)
    return tables.write_table(table, dest.with_suffix(""), caption)


def table_caption(campaign_name: str, title: str, axis: str, craft_name: str, strategy: str, tolerance: float,
                  references: Sequence[match.Reference], lines: Mapping[str, float], telemetry_source: str,
                  with_mpm: bool) -> str:
    label = source_label(telemetry_source)
    cited = sorted({r.citation for r in references if r.citation})
    refs = (f"paper_* columns: the published value of the same mode from the same source, for the telemetry "
            f"the paper's flight value ({'; '.join(cited)})."
            if references else "No published values for this event.")
    return (f"{campaign_name}, {title}: peaks of {axis}. Telemetry: {label}; "
            f"{'MPM run of the same event; ' if with_mpm else 'no MPM run; '}"
            f"FMM of {craft_name}. Peaks ranked by height; matched to the {strategy} mode within "
            f"{100 * tolerance:g} %. {refs}{lines_caption(lines)}")


def lines_caption(lines: Mapping[str, float]) -> str:
    """The words of a table's caption on the event's expected lines {name: f / f_spin} (none: no words)."""
    if not lines:
        return ""
    named = ", ".join(f"{name} at {f_norm:g} f_spin" for name, f_norm in lines.items())
    return f" Expected lines (source {match.EXPECTED_SOURCE}, from the campaign): {named}."
