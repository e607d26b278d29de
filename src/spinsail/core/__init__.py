"""Shared infrastructure every stage may use: errors, atomic files, TOML, product writers and schemas.

The one writer and reader of each product format (:mod:`spinsail.core.products`), the column
schemas (:mod:`spinsail.core.schemas`) and the canonical telemetry contract
(:mod:`spinsail.core.telemetry`) live here, so that ``spinsail.ingest`` and ``spinsail.sim``
both write telemetry without importing each other.

This is the bottom layer: it imports nothing from ``spinsail.ingest``, ``spinsail.sim``
or ``spinsail.pipeline``.
"""
