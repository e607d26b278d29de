"""Raw gyro telemetry to canonical Parquet.

`read_telemetry` is the one reader of the canonical schema (see `spinsail.core.telemetry`);
`ingest_file` turns a raw file and its mapping into a canonical file and a
quarantine file beside it.
"""

from spinsail.core.telemetry import make_metadata, read_metadata, read_telemetry, write_telemetry
from spinsail.core.errors import InputError
from spinsail.ingest.mapping import Mapping, load_mapping
from spinsail.ingest.raw_to_canonical import IngestResult, ingest_file, quarantine_path

__all__ = [
    "InputError",
    "IngestResult",
    "Mapping",
    "ingest_file",
    "load_mapping",
    "make_metadata",
    "quarantine_path",
    "read_metadata",
    "read_telemetry",
    "write_telemetry",
]
