"""The ingest stage of a campaign: a raw file and its mapping to canonical telemetry."""

from __future__ import annotations

from pathlib import Path

from spinsail.ingest import ingest_file, load_mapping


def ingest(raw: Path, mapping: Path, dest: Path) -> None:
    """Ingest ``raw`` with the mapping file ``mapping`` into ``dest`` (and its quarantine beside it)."""
    ingest_file(raw, load_mapping(mapping), dest)
