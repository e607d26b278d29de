"""The canonical telemetry schema, as ingest has always exported it: see :mod:`spinsail.core.telemetry`.

The schema (columns, units, metadata, the writer and the reader) lives in the bottom layer,
so that ``spinsail.sim`` writes telemetry without importing ingest; this module keeps the
names that code outside ingest imports from here.
"""

from __future__ import annotations

from spinsail.core.telemetry import (DEFAULT_GAP_FACTOR, METADATA_FIELDS, REQUIRED_COLUMNS, REQUIRED_UNITS,
                                     SCHEMA_VERSION, SOURCE_LABELS, SOURCES, DEFAULT_SOURCE, make_metadata, read_metadata,
                                     read_telemetry, sampling, source_label, write_telemetry)

__all__ = ["DEFAULT_GAP_FACTOR", "METADATA_FIELDS", "REQUIRED_COLUMNS", "REQUIRED_UNITS", "SCHEMA_VERSION",
           "SOURCE_LABELS", "SOURCES", "DEFAULT_SOURCE", "make_metadata", "read_metadata", "read_telemetry", "sampling",
           "source_label", "write_telemetry"]
