"""Signal processing of one telemetry record: events, windows, spectra, peaks and modal fits.

The numerical core (``windows``, ``spectrum``, ``peaks``, ``modal``) is functions of arrays;
``stages`` turns them into products on file; ``guards`` checks a command's inputs and outputs.
"""
