"""spinsail: flight-data analysis and validation for spinning solar sails.

The Python API, the same functions the ``spinsail`` command calls. On arrays or DataFrames
held in memory (time [s], rates [rad/s]), :func:`spectrum` and :func:`peaks` return objects of
numpy arrays with their units::

    import spinsail
    frame, meta = spinsail.read_telemetry("outputs/ci/telemetry/surrogate_deployment.parquet")
    s = spinsail.spectrum(frame, meta=meta, start_s=6120.0, duration_s=10000.0)  # s.frequency_hz [Hz]
    p = spinsail.peaks(s)  # p.frequency_hz [Hz], p.f_norm [1], p.amplitude [p.amplitude_unit]

and file to file, each product written with its metadata::

    window, wmeta, _ = spinsail.cut_window("outputs/ci/telemetry/surrogate_deployment.parquet",
                                           "w.parquet", start_s=6120.0, duration_s=10000.0)
    spectrum, smeta = spinsail.take_spectrum("w.parquet", "s.parquet")
    peaks, doc = spinsail.pick_peaks("s.parquet")
    modes = spinsail.mode_dict(spinsail.craft_modes(spinsail.load_config("sim/configs/ikaros.toml")), "ikaros")
    print(spinsail.assign_modes(peaks["f_norm"], modes).labels)
    result = spinsail.run_campaign("data/ikaros/campaign.toml", "outputs/ci", preset="ci")

and through a whole record, the modes followed window by window and their change points::

    tracks = spinsail.track("telemetry.parquet")  # tracks.to_frame(), tracks.changes, tracks.plot()

Names are imported when first used, so ``import spinsail`` stays cheap.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("spinsail")
except PackageNotFoundError:  # a checkout on sys.path that was never installed: no metadata to read
    __version__ = "0+unknown"

# public name -> module that defines it
_API = {
    "InputError": "spinsail.core.errors",
    "read_telemetry": "spinsail.core.telemetry",
    "ingest_file": "spinsail.ingest.raw_to_canonical",
    "load_mapping": "spinsail.ingest.mapping",
    "spectrum": "spinsail.pipeline.analysis.chain",
    "peaks": "spinsail.pipeline.analysis.chain",
    "Spectrum": "spinsail.pipeline.analysis.results",
    "Peaks": "spinsail.pipeline.analysis.results",
    "cut_window": "spinsail.pipeline.analysis.chain",
    "take_spectrum": "spinsail.pipeline.analysis.chain",
    "pick_peaks": "spinsail.pipeline.analysis.chain",
    "window_product": "spinsail.pipeline.analysis.chain",
    "spectrum_product": "spinsail.pipeline.analysis.chain",
    "peaks_product": "spinsail.pipeline.analysis.chain",
    "read_window": "spinsail.pipeline.analysis.chain",
    "read_spectrum": "spinsail.pipeline.analysis.chain",
    "read_peaks": "spinsail.pipeline.analysis.chain",
    "WindowParams": "spinsail.pipeline.analysis.chain",
    "SpectrumParams": "spinsail.pipeline.analysis.chain",
    "PeakParams": "spinsail.pipeline.analysis.chain",
    "assign_modes": "spinsail.pipeline.compare.match",
    "event_table": "spinsail.pipeline.compare.match",
    "load_config": "spinsail.sim.config",
    "craft_modes": "spinsail.sim.fmm",
    "mode_dict": "spinsail.sim.fmm",
    "track": "spinsail.pipeline.compare.track",
    "Tracks": "spinsail.pipeline.compare.track",
    "TrackParams": "spinsail.pipeline.compare.track",
    "load_campaign": "spinsail.pipeline.campaign.campaign",
    "run_campaign": "spinsail.pipeline.validation.validate",
}
__all__ = sorted(_API)


def __getattr__(name: str):
    if name in _API:
        value = getattr(importlib.import_module(_API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'spinsail' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
