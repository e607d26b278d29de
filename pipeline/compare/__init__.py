"""Telemetry peaks against the models: mode matching, the comparison tables, the verdict per mode,
the FMM tables and the check of tables against golden ones."""
