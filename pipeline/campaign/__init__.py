"""A campaign and the machinery that runs its work: the campaign file, where each event's
products go, the generic stage runner with its stamps, the dask cluster, MPM ensembles and
sweeps, and the bundled example."""
