"""The figures a dynamicist reads: on the modes' band, on the event's time axis, captions that match the axes."""

from __future__ import annotations

import re

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.text import Text

from spinsail.pipeline.report import bands, figures
from spinsail.pipeline.report.report import FIGURE_WORDS, MODE_DIAGRAM_WORDS

MODES = {"B0": 0.884, "B1": 1.50, "B2": 1.99}
SPIN_HZ = 0.04


def _rates() -> figures.RateSeries:
    t = np.arange(-2000.0, 6000.0, 1.0)
    wx = 1e-3 * np.sin(2 * np.pi * MODES["B0"] * SPIN_HZ * t) * (t > 0)
    return figures.RateSeries("SURROGATE", t, wx, np.roll(wx, 7), np.full(t.size, 2 * np.pi * SPIN_HZ), (120.0, 4120.0))


def _spectrum() -> figures.SpectrumSeries:
    f = np.linspace(0.0, 0.5, 2001)
    amp = 1e-7 + 1e-3 / (1 + ((f - MODES["B0"] * SPIN_HZ) / 1e-3) ** 2)
    return figures.SpectrumSeries("MPM", f, amp, SPIN_HZ, np.array([0.0354]), np.array([1e-3]), np.array([1]),
                                  spread=(f, 0.5 * amp, 2 * amp))


def _mesh():
    import matplotlib.tri as mtri

    x = np.random.default_rng(1).uniform(-10, 10, (2, 30, 3))
    return figures.sail_mesh(x, mtri.Triangulation(x[0, :, 0], x[0, :, 1]).triangles, "MPM sail", ["t = 0 s", "t = 9 s"])


def _mode_diagram():
    rows = [{"i2_over_i1": q, "b0_over_fspin": 0.9, "b1_over_fspin": 1.5, "b2_over_fspin": 2.0} for q in (0.2, 0.8)]
    return figures.mode_diagram(rows, 1.2, 0.5, "test")


DRAWN = {
    "rates": lambda: figures.body_rates([_rates()], "After the sail unfurls"),
    "spectrogram": lambda: figures.spectrogram([_rates()], MODES, "After the sail unfurls", bands.band_f_norm(MODES)),
    "spectra": lambda: figures.spectra([_spectrum()], MODES, "After the sail unfurls", bands.band_f_norm(MODES)),
    "sail_mesh": _mesh,
}

UNIT = re.compile(r"\[([^\]]+)\]")


def _figure_units(fig) -> set[str]:
    return {u for text in fig.findobj(Text) for u in UNIT.findall(text.get_text())}


@pytest.mark.parametrize("kind", list(DRAWN) + ["mode_diagram"])
def test_every_unit_a_caption_names_is_on_one_of_its_figure_axes(kind):
    fig = _mode_diagram() if kind == "mode_diagram" else DRAWN[kind]()
    caption = MODE_DIAGRAM_WORDS[1] if kind == "mode_diagram" else FIGURE_WORDS[kind][1]
    named = set(UNIT.findall(caption))
    assert named, f"the {kind} caption names no unit"
    assert named <= _figure_units(fig), (kind, named - _figure_units(fig))
    plt.close(fig)


def test_every_figure_of_an_event_has_its_words():
    assert set(DRAWN) == set(FIGURE_WORDS)


def test_the_spectra_band_is_set_by_the_highest_mode_and_says_so():
    assert bands.band_f_norm(MODES) == pytest.approx(bands.BAND_OVER_HIGHEST_MODE * 1.99)
    assert bands.band_words() in FIGURE_WORDS["spectra"][1]
    fig = DRAWN["spectra"]()
    ax = fig.axes[0]
    assert ax.get_xlim()[1] == pytest.approx(bands.band_f_norm(MODES) * SPIN_HZ)
    assert any("f/f_spin" in t.get_text() for t in fig.findobj(Text))  # the secondary axis
    plt.close(fig)


def test_the_envelope_keeps_each_bins_extremes_and_short_series_as_they_are():
    t = np.arange(10000.0)
    y = np.sin(t)
    tc, lo, hi = figures.envelope(t, y, 100)
    assert tc.size == 100 and np.all(lo < -0.99) and np.all(hi > 0.99)
    short, lo, hi = figures.envelope(t[:50], y[:50], 100)
    assert short is t[:50] or np.array_equal(short, t[:50])


def test_the_spectrogram_shows_a_mode_at_its_multiple_of_the_local_spin():
    r = _rates()
    tc, rows, amp = figures.spectrogram_data(r.t_s, r.wx, r.wz, bands.band_f_norm(MODES))
    after = tc > 500
    assert rows[np.nanargmax(np.nanmean(amp[:, after], axis=1))] == pytest.approx(MODES["B0"], abs=0.05)
