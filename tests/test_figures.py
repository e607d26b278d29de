"""The figures a dynamicist reads: on the modes' band, on the event's time axis, captions that match the axes."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.text import Text

from spinsail.pipeline.report import bands, figures
from spinsail.pipeline.report.report import FIGURE_WORDS, MODE_DIAGRAM_WORDS

ROOT = Path(__file__).resolve().parents[1]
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


@pytest.mark.parametrize("unit", sorted(figures.RATE_UNITS))
def test_rates_spectra_and_spectrograms_share_one_rate_unit(unit):
    drawn = [figures.body_rates([_rates()], "t", rate_unit=unit),
             figures.spectra([_spectrum()], MODES, "t", bands.band_f_norm(MODES), rate_unit=unit),
             figures.spectrogram([_rates()], MODES, "t", bands.band_f_norm(MODES), rate_unit=unit)]
    other = next(u for u in figures.RATE_UNITS if u != unit)
    for fig in drawn:
        units = _figure_units(fig)
        assert any(unit in u for u in units) and not any(other in u for u in units), units
        plt.close(fig)
    # the same spectrum in the two units differs by the factor, nothing else
    spec = [figures.spectra([_spectrum()], MODES, "t", rate_unit=u) for u in ("rad/s", "deg/s")]
    ys = [fig.axes[0].lines[0].get_ydata() for fig in spec]
    np.testing.assert_allclose(ys[1], ys[0] * figures.RAD_TO_DEG)
    for fig in spec:
        plt.close(fig)
    with pytest.raises(ValueError, match="rate_unit 'rpm': give one of"):
        figures.body_rates([_rates()], "t", rate_unit="rpm")


def test_thruster_firings_are_shaded_on_the_rates_and_the_spectrogram():
    r = _rates()
    flag = ((r.t_s > 100) & (r.t_s < 104)) | ((r.t_s > 140) & (r.t_s < 145))
    pulses = figures.pulse_intervals(r.t_s, flag.astype(float))
    assert pulses == ((101.0, 104.0), (141.0, 145.0))
    fired = figures.RateSeries(r.label, r.t_s, r.wx, r.wy, r.wz, r.window_s, pulses)
    for fig in (figures.body_rates([fired], "t"), figures.spectrogram([fired], MODES, "t", bands.band_f_norm(MODES))):
        labels = [t.get_text() for t in fig.findobj(Text)]
        assert "thruster firing" in labels
        plt.close(fig)


def test_a_data_gap_breaks_the_lines_and_blanks_the_spectrogram_segments_that_reach_into_it():
    r = _rates()
    keep = (r.t_s < 2000) | (r.t_s > 2600)
    gapped = figures.RateSeries(r.label, r.t_s[keep], r.wx[keep], r.wy[keep], r.wz[keep], r.window_s)
    t, y = figures.gap_breaks(gapped.t_s, gapped.wx)
    assert np.isnan(t).sum() == 1 and t[np.flatnonzero(np.isnan(t))[0] - 1] == 1999.0
    tc, rows, amp = figures.spectrogram_data(gapped.t_s, gapped.wx, gapped.wz, bands.band_f_norm(MODES))
    blank = np.isnan(amp).all(axis=0)
    assert blank.any() and not blank[tc < 1000].any() and not blank[tc > 4000].any()
    assert np.all((tc[blank] > 1000) & (tc[blank] < 3700))  # only segments around the gap
    _, _, full = figures.spectrogram_data(r.t_s, r.wx, r.wz, bands.band_f_norm(MODES))
    assert not np.isnan(full).all(axis=0).any()
    _, lo, _ = figures.envelope(gapped.t_s, gapped.wx, 600)
    assert np.isnan(lo).any()  # empty bins in the gap break the envelope band


def test_wz_is_drawn_as_its_spin_period_mean_with_the_scale_set_by_the_spin_change():
    t = np.arange(0.0, 8000.0, 1.0)
    spin = 2 * np.pi * (0.05 - 0.01 * (t > 4000))  # a step down of the spin rate
    noise = np.random.default_rng(3).choice([-1.0, 0.0, 1.0], t.size) * 2e-3  # quantisation-like
    wz = spin + noise
    mean = figures.spin_mean(t, wz)
    assert np.nanstd(mean[(t > 500) & (t < 3500)]) < 0.3 * np.std(noise)  # 20 samples a period: 1/sqrt(20)
    fig = figures.body_rates([figures.RateSeries("x", t, 0 * t, 0 * t, wz)], "t", rate_unit="rad/s")
    lo, hi = fig.axes[0].get_ylim()
    assert lo < 2 * np.pi * 0.04 and hi > 2 * np.pi * 0.05 and hi - lo < 1.3 * 2 * np.pi * 0.01
    plt.close(fig)


def test_the_spectrogram_amplitude_is_half_a_steady_sinusoids():
    t = np.arange(0.0, 20000.0, 1.0)
    wz = np.full(t.size, 2 * np.pi * SPIN_HZ)
    x = 1e-3 * np.sin(2 * np.pi * 1.5 * SPIN_HZ * t)
    tc, rows, amp = figures.spectrogram_data(t, x, wz, 3.0)
    assert np.nanmax(amp) == pytest.approx(0.5e-3, rel=0.1)  # the rows fall between the bins


def test_a_campaign_chooses_the_figures_rate_unit_and_the_captions_follow(tmp_path):
    from spinsail.pipeline.campaign.campaign import load_campaign
    from spinsail.pipeline.report.report import figure_words

    text = (ROOT / "data" / "ikaros" / "campaign.toml").read_text(encoding="utf-8")
    assert load_campaign(ROOT / "data" / "ikaros" / "campaign.toml").figure_rate_unit == "deg/s"
    edited = tmp_path / "campaign.toml"
    for name in ("ikaros.toml", "mpm_scenarios.toml"):
        (tmp_path / name).write_bytes((ROOT / "sim" / "configs" / name).read_bytes())
    for name in (ROOT / "data" / "ikaros").iterdir():
        if name.name != "campaign.toml":
            (tmp_path / name.name).write_bytes(name.read_bytes())
    edited.write_text(text.replace('[campaign]\n', '[campaign]\nfigure_rate_unit = "rad/s"\n', 1)
                      .replace("../../sim/configs/", ""), encoding="utf-8")
    assert load_campaign(edited).figure_rate_unit == "rad/s"
    words = figure_words("rad/s")
    assert "[rad/s]" in words["rates"][1] and "deg/s" not in words["rates"][1] + words["spectra"][1]
    edited.write_text(text.replace('[campaign]\n', '[campaign]\nfigure_rate_unit = "rpm"\n', 1)
                      .replace("../../sim/configs/", ""), encoding="utf-8")
    with pytest.raises(Exception, match="figure_rate_unit"):
        load_campaign(edited)
