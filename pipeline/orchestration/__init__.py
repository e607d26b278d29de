"""The machinery that runs a campaign's work, knowing nothing of campaigns: the generic stage
runner with its stamps and its order (answers first), the dask cluster, and the progress that
running stages report to the command."""
