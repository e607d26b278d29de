"""The match stage of a campaign: an event's comparison table against the FMM modes and published values."""

from __future__ import annotations

from pathlib import Path

from spinsail.ingest.canonical import source_label
from spinsail.pipeline.analysis import chain
from spinsail.pipeline.campaign.campaign import Campaign, CampaignEvent
from spinsail.pipeline.compare import match, tables


def match_event(c: Campaign, e: CampaignEvent, telemetry_peaks: Path, mpm_peaks: Path | None,
                modes: dict[str, float], dest: Path) -> tuple[Path, Path]:
    """Write the comparison table of one event (CSV and Markdown) from its peaks files."""
    tel, tel_doc = chain.read_peaks(telemetry_peaks)
    sources = [match.PeakSource(tel_doc.get("source", "flight"), tel, float(tel_doc["spin_rate_hz"]))]
    if mpm_peaks is not None:
        mpm, mpm_doc = chain.read_peaks(mpm_peaks)
        sources.append(match.PeakSource("mpm", mpm, float(mpm_doc["spin_rate_hz"])))
    table = match.event_table(e.name, sources, modes, e.references, n_peaks=c.matching.n_peaks,
                              strategy=c.matching.strategy, tolerance=c.matching.tolerance,
                              lines=e.line_values())
    return tables.write_table(table, dest.with_suffix(""), table_caption(c, e, sources[0].source,
                                                                         mpm_peaks is not None))


def table_caption(c: Campaign, e: CampaignEvent, telemetry_source: str, with_mpm: bool) -> str:
    label = source_label(telemetry_source)
    cited = sorted({r.citation for r in e.references if r.citation})
    refs = (f"paper_* columns: the published value of the same mode from the same source, for the telemetry "
            f"the paper's flight value ({'; '.join(cited)})."
            if e.references else "No published values for this event.")
    return (f"{c.name}, {e.title}: peaks of {e.axis}. Telemetry: {label}; "
            f"{'MPM run of the same event; ' if with_mpm else 'no MPM run; '}"
            f"FMM of {c.craft.name}. Peaks ranked by height; matched to the {c.matching.strategy} mode within "
            f"{100 * c.matching.tolerance:g} %. {refs}{lines_caption(e)}")


def lines_caption(e: CampaignEvent) -> str:
    """The words of a table's caption on the event's expected lines (none: no words)."""
    if not e.expected_lines:
        return ""
    named = ", ".join(f"{line.name} at {line.f_norm:g} f_spin" for line in e.expected_lines)
    return f" Expected lines (source {match.EXPECTED_SOURCE}, from the campaign): {named}."
