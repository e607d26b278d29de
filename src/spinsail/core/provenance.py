"""How a product was made: the software, the day, the machine and the preset of the run.

:func:`provenance` is the block that :mod:`spinsail.core.products` writes into every
Parquet product's metadata (and every peaks JSON) under ``provenance``, and that the report
shows in its Details. It says how a product was made, not what it holds: the stage runner's
stamps hash a product without it (:func:`spinsail.core.products.content_digest`), so a product
written on another day, or by another machine, with the same content is not stale.

The run date is the UTC day, not the instant, so rerunning a stage on the same day on the
same machine still gives an identical file.

The preset is the campaign preset a stage runs under (``spinsail validate --preset``); the
stage runner sets it around each stage with :func:`run_preset`, on whichever worker runs it.
"""

from __future__ import annotations

import contextvars
import datetime
import functools
import platform
from collections.abc import Iterator
from contextlib import contextmanager
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

PROVENANCE_KEY = "provenance"
# The libraries whose versions decide a product's numbers (FFT, integration, Parquet encoding).
LIBRARIES = ("numpy", "scipy", "numba", "pyarrow")

_PRESET: contextvars.ContextVar[str | None] = contextvars.ContextVar("spinsail_preset", default=None)


@contextmanager
def run_preset(preset: str | None) -> Iterator[None]:
    """Within this block (in this thread), products record ``preset`` as their run's preset."""
    token = _PRESET.set(preset)
    try:
        yield
    finally:
        _PRESET.reset(token)


def _version(name: str) -> str | None:
    try:
        return version(name)
    except PackageNotFoundError:
        return None


def _cpu() -> str:
    """The CPU's model name (Linux: /proc/cpuinfo), else what :func:`platform.processor` says."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Hardware", "cpu model"):
                return value.strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


@functools.lru_cache(maxsize=1)
def _software_and_machine() -> dict[str, Any]:
    return {
        "spinsail": _version("spinsail") or "0+unknown",  # as spinsail.__version__
        "python": platform.python_version(),
        "libraries": {name: _version(name) for name in LIBRARIES},
        "machine": {"platform": platform.platform(), "cpu": _cpu()},
    }


def provenance(preset: str | None = None, today: datetime.date | None = None) -> dict[str, Any]:
    """The provenance block of a product written now.

    Parameters
    ----------
    preset : the campaign preset; default: the one :func:`run_preset` set (None outside a campaign run).
    today : the run's UTC day; default: today.

    Returns
    -------
    dict : ``spinsail`` (its version), ``python``, ``libraries`` (name -> version or None),
        ``run_date_utc`` (``YYYY-MM-DD``), ``machine`` (``platform``, ``cpu``) and ``preset``.
    """
    day = today or datetime.datetime.now(datetime.timezone.utc).date()
    return {**_software_and_machine(), "run_date_utc": day.isoformat(),
            "preset": preset if preset is not None else _PRESET.get()}


def provenance_lines(block: dict[str, Any]) -> list[tuple[str, str]]:
    """(what, value) pairs of a provenance block, in words, as the report lists them."""
    libs = block.get("libraries") or {}
    machine = block.get("machine") or {}
    return [("spinsail", str(block.get("spinsail"))), ("Python", str(block.get("python")))] \
        + [(name, str(libs.get(name))) for name in LIBRARIES] \
        + [("run date (UTC)", str(block.get("run_date_utc"))), ("platform", str(machine.get("platform"))),
           ("CPU", str(machine.get("cpu"))), ("preset", str(block.get("preset") or "none (as written)"))]
