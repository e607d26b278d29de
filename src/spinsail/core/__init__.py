"""Shared infrastructure every stage may use: errors, atomic files, TOML, product schemas.

This is the bottom layer: it imports nothing from ``spinsail.ingest``, ``spinsail.sim``
or ``spinsail.pipeline``.
"""
