"""The analysis stages, the comparison with the models, the campaign runner and the CLI.

One subpackage per concern, bottom to top (tests/test_layers.py keeps the order): ``analysis``
(events, windows, spectra, peaks, modal fits), ``compare`` (matching peaks to modes, tables,
verdicts, the golden check), ``campaign`` (the campaign file, the stage runner, MPM ensembles and
sweeps) and ``checks`` (physical checks of the MPM), ``report`` (figures and the HTML report),
``validation`` (every stage of a campaign wired into the runner) and ``cli``.
"""
