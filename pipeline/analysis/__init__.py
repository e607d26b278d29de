"""Signal processing of one telemetry record: events, windows, spectra, peaks and modal fits.

The numerical core (``windows``, ``spectrum``, ``peaks``, ``modal``) is functions of arrays;
``chain`` makes products of them (window -> spectrum -> peaks), in memory and on file;
``guards`` checks a command's inputs and outputs.
"""
