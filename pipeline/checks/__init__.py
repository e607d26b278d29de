"""Physical checks of the MPM simulator against the FMM and against itself (``spinsail mpm check``)."""
