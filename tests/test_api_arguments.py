"""The Python API (``import spinsail`` and the parameter dataclasses it takes) refuses nonsense.

Every bad argument raises ValueError or TypeError whose message names the argument, never an
AttributeError, IndexError or a numpy broadcast error from deep inside.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import spinsail
from spinsail.core import arguments
from spinsail.ingest.canonical import make_metadata, write_telemetry
from spinsail.ingest.mapping import Mapping
from spinsail.pipeline.analysis.events import Event
from spinsail.pipeline.campaign.campaign import Matching
from spinsail.pipeline.compare.match import PeakSource, Reference

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "sim" / "configs" / "ikaros.toml"
SPIN_HZ = 0.0417
MODES = {"B0": 0.884, "B1": 1.497, "B2": 1.992}


@pytest.fixture(scope="module")
def products(tmp_path_factory):
    d = tmp_path_factory.mktemp("api")
    t = np.arange(4000.0)
    rng = np.random.default_rng(2)
    frame = pd.DataFrame({"t": t, "wx": 1e-3 * np.sin(2 * np.pi * 0.89 * SPIN_HZ * t),
                          "wy": 1e-3 * np.cos(2 * np.pi * 0.89 * SPIN_HZ * t),
                          "wz": 2 * np.pi * SPIN_HZ + 1e-6 * rng.standard_normal(t.size)})
    tel = d / "tel.parquet"
    write_telemetry(frame, make_metadata(frame, source="surrogate", spacecraft="IKAROS",
                                         epoch_utc="2010-06-09T06:00:00Z"), tel)
    window, spectrum = d / "w.parquet", d / "s.parquet"
    wframe, wmeta, _ = spinsail.cut_window(tel, window, start_s=200.0, duration_s=3000.0)
    sframe, smeta = spinsail.take_spectrum(window, spectrum)
    peaks, _ = spinsail.pick_peaks(spectrum)
    return {"dir": d, "tel": tel, "frame": frame, "meta": spinsail.read_telemetry(tel)[1], "window": window,
            "spectrum": spectrum, "wframe": wframe, "wmeta": wmeta, "sframe": sframe, "smeta": smeta, "peaks": peaks}


def _source(p, **changes):
    fields = {"source": "surrogate", "peaks": p["peaks"], "spin_rate_hz": SPIN_HZ, **changes}
    return PeakSource(**fields)


# (case, call(products), the argument's name as the message must give it)
CASES = [
    # the parameter dataclasses
    ("method", lambda p: spinsail.SpectrumParams(method="bogus"), "method"),
    ("taper", lambda p: spinsail.SpectrumParams(taper="square"), "taper"),
    ("pad nan", lambda p: spinsail.SpectrumParams(pad=math.nan), "pad"),
    ("pad huge", lambda p: spinsail.SpectrumParams(pad=1e6), "pad"),
    ("pad word", lambda p: spinsail.SpectrumParams(pad="2"), "pad"),
    ("segment", lambda p: spinsail.SpectrumParams(segment_s=-5.0), "segment_s"),
    ("resolution", lambda p: spinsail.SpectrumParams(resolution_hz=math.inf), "resolution_hz"),
    ("spin", lambda p: spinsail.SpectrumParams(spin_hz=0.0), "spin_hz"),
    ("f_min", lambda p: spinsail.PeakParams(f_min_hz=-1), "f_min_hz"),
    ("f_max", lambda p: spinsail.PeakParams(f_max_hz=math.nan), "f_max_hz"),
    ("peak axis", lambda p: spinsail.PeakParams(axis="wz"), "axis"),
    ("floor", lambda p: spinsail.PeakParams(floor_factor=-2.0), "floor_factor"),
    ("rel prominence", lambda p: spinsail.PeakParams(rel_prominence=1.5), "rel_prominence"),
    ("min prominence", lambda p: spinsail.PeakParams(min_prominence=math.nan), "min_prominence"),
    ("max peaks 0", lambda p: spinsail.PeakParams(max_peaks=0), "max_peaks"),
    ("max peaks float", lambda p: spinsail.PeakParams(max_peaks=3.0), "max_peaks"),
    ("modal f max", lambda p: spinsail.PeakParams(modal_f_max_hz=-1.0), "modal_f_max_hz"),
    ("window start", lambda p: spinsail.WindowParams(math.nan, 100.0), "start_s"),
    ("window duration", lambda p: spinsail.WindowParams(0.0, -1.0), "duration_s"),
    ("window gap", lambda p: spinsail.WindowParams(0.0, 100.0, max_gap_s=-1), "max_gap_s"),
    ("window missing", lambda p: spinsail.WindowParams(0.0, 100.0, max_missing=2.0), "max_missing"),
    ("window detrend", lambda p: spinsail.WindowParams(0.0, 100.0, detrend_degree=1.5), "detrend_degree"),
    ("mapping period", lambda p: Mapping(time_format="index", sample_period_s=1e-300), "period_s"),
    ("reference source", lambda p: Reference("telescope", "B0", 0.88), "source"),
    ("reference f_norm", lambda p: Reference("flight", "B0", math.nan), "f_norm"),
    ("event duration", lambda p: Event("e", "deployment", 0.0, None, 120.0, -1.0), "window_duration_s"),
    ("event axis", lambda p: Event("e", "deployment", 0.0, None, 120.0, 100.0, axis="x"), "axis"),
    ("event time", lambda p: Event("e", "deployment", math.nan, None, 120.0, 100.0), "t_s"),
    ("matching tolerance", lambda p: Matching(tolerance=1.0), "tolerance"),
    ("matching n_peaks", lambda p: Matching(n_peaks=-3), "n_peaks"),
    ("peak source spin", lambda p: _source(p, spin_rate_hz=-1.0), "spin_rate_hz"),
    ("peak source table", lambda p: _source(p, peaks={"f_norm": [1.0]}), "peaks"),
    # the window stage
    ("cut max gap", lambda p: spinsail.cut_window(p["tel"], p["dir"] / "x.parquet", start_s=200.0, duration_s=3000.0,
                                                  max_gap_s=-1), "max_gap_s"),
    ("cut start", lambda p: spinsail.cut_window(p["tel"], p["dir"] / "x.parquet", start_s="soon", duration_s=3.0),
     "start_s"),
    ("cut telemetry", lambda p: spinsail.cut_window(42, p["dir"] / "x.parquet", start_s=0.0, duration_s=3.0),
     "telemetry"),
    ("cut out", lambda p: spinsail.cut_window(p["tel"], 42, start_s=0.0, duration_s=3.0), "out"),
    ("cut event", lambda p: spinsail.cut_window(p["tel"], p["dir"] / "x.parquet", event="deployment"), "event"),
    ("window frame", lambda p: spinsail.window_product(p["frame"].to_dict(), p["meta"],
                                                       spinsail.WindowParams(200.0, 3000.0)), "frame"),
    ("window columns", lambda p: spinsail.window_product(p["frame"][["t", "wx"]], p["meta"],
                                                         spinsail.WindowParams(200.0, 3000.0)), "frame"),
    ("window params", lambda p: spinsail.window_product(p["frame"], p["meta"], {"start_s": 200.0}), "params"),
    ("window axis", lambda p: spinsail.window_product(p["frame"], p["meta"], spinsail.WindowParams(200.0, 3000.0),
                                                      axis="x"), "axis"),
    ("read window", lambda p: spinsail.read_window(None), "path"),
    # the spectrum stage
    ("spectrum params", lambda p: spinsail.take_spectrum(p["window"], p["dir"] / "x.parquet", {"method": "fft"}),
     "params"),
    ("spectrum frame", lambda p: spinsail.spectrum_product(p["wframe"].to_numpy(), p["wmeta"]), "frame"),
    ("spectrum meta", lambda p: spinsail.spectrum_product(p["wframe"], "meta"), "wmeta"),
    ("read spectrum", lambda p: spinsail.read_spectrum(3.5), "path"),
    # the peaks stage
    ("peaks params", lambda p: spinsail.pick_peaks(p["spectrum"], params="fast"), "params"),
    ("peaks file", lambda p: spinsail.pick_peaks(["s.parquet"]), "spectrum_file"),
    ("peaks spectrum", lambda p: spinsail.peaks_product(p["sframe"]["f_hz"], p["smeta"]), "spectrum"),
    ("peaks window", lambda p: spinsail.peaks_product(p["sframe"], p["smeta"], window=p["wframe"]), "window"),
    ("read peaks", lambda p: spinsail.read_peaks(b"p.json"), "path"),
    # matching
    ("f_norm nan", lambda p: spinsail.assign_modes([0.88, math.nan], MODES), "f_norm"),
    ("f_norm 2-D", lambda p: spinsail.assign_modes(np.ones((2, 3)), MODES), "f_norm"),
    ("f_norm text", lambda p: spinsail.assign_modes("0.88", MODES), "f_norm"),
    ("modes empty", lambda p: spinsail.assign_modes([0.88], {}), "modes"),
    ("modes nan", lambda p: spinsail.assign_modes([0.88], {"B0": math.nan}), "modes['B0']"),
    ("modes list", lambda p: spinsail.assign_modes([0.88], [0.884]), "modes"),
    ("amplitude length", lambda p: spinsail.assign_modes([0.88, 1.5], MODES, amplitude=[1.0], strategy="highest"),
     "amplitude"),
    ("amplitude 2-D", lambda p: spinsail.assign_modes([0.88], MODES, amplitude=[[1.0]], strategy="highest"),
     "amplitude"),
    ("strategy", lambda p: spinsail.assign_modes([0.88], MODES, strategy="best"), "strategy"),
    ("tolerance", lambda p: spinsail.assign_modes([0.88], MODES, tolerance=math.nan), "tolerance"),
    ("table n_peaks", lambda p: spinsail.event_table("e", [_source(p)], MODES, n_peaks=0), "n_peaks"),
    ("table sources", lambda p: spinsail.event_table("e", [p["peaks"]], MODES), "sources[0]"),
    ("table no sources", lambda p: spinsail.event_table("e", [], MODES), "sources"),
    ("table modes", lambda p: spinsail.event_table("e", [_source(p)], {}), "modes"),
    ("table event", lambda p: spinsail.event_table(None, [_source(p)], MODES), "event"),
    # configs, modes, ingest, campaigns
    ("load config", lambda p: spinsail.load_config(None), "path"),
    ("craft modes", lambda p: spinsail.craft_modes(str(CONFIG)), "craft"),
    ("mode dict", lambda p: spinsail.mode_dict(MODES, "ikaros"), "m"),
    ("read telemetry", lambda p: spinsail.read_telemetry(7), "path"),
    ("load mapping", lambda p: spinsail.load_mapping(None), "path"),
    ("ingest mapping", lambda p: spinsail.ingest_file(p["tel"], {"format": "parquet"}, p["dir"] / "x.parquet"),
     "mapping"),
    ("ingest out", lambda p: spinsail.ingest_file(p["tel"], Mapping(), ""), "out"),
    ("load campaign", lambda p: spinsail.load_campaign(ROOT / "data" / "ikaros" / "campaign.toml", preset=3), "preset"),
    ("campaign workers 0", lambda p: spinsail.run_campaign("c.toml", p["dir"] / "o", workers=0), "workers"),
    ("campaign workers float", lambda p: spinsail.run_campaign("c.toml", p["dir"] / "o", workers=2.0), "workers"),
    ("campaign out", lambda p: spinsail.run_campaign("c.toml", None), "out"),
    ("campaign report", lambda p: spinsail.run_campaign("c.toml", p["dir"] / "o", report="print"), "report"),
]


@pytest.mark.parametrize("call, name", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_bad_argument_is_refused_naming_it(products, call, name):
    with pytest.raises((ValueError, TypeError)) as info:
        call(products)
    message = str(info.value)
    assert message.startswith(name) or f" {name} " in message or f"{name} =" in message or f"{name}:" in message, \
        message
    assert not isinstance(info.value, (AttributeError, IndexError, KeyError))


def test_valid_arguments_still_work(products):
    a = spinsail.assign_modes(np.array([0.884, 1.2, 1.99]), MODES, amplitude=[3.0, 2.0, np.nan], strategy="highest")
    assert list(a.labels) == ["B0", "unmatched", "B2"] and a.chosen["B1"] is None
    assert spinsail.assign_modes([], MODES).chosen == {"B0": None, "B1": None, "B2": None}
    table = spinsail.event_table("e", [_source(products)], MODES, n_peaks=2)
    assert len(table) == min(2, len(products["peaks"])) + len(MODES)
    assert spinsail.mode_dict(spinsail.craft_modes(spinsail.load_config(CONFIG)), "ikaros").keys() == MODES.keys()


@pytest.mark.parametrize("check, value, kind", [
    (lambda v: arguments.finite_number("x", v, unit="s"), True, TypeError),
    (lambda v: arguments.finite_number("x", v, min=0.0, unit="s"), -1e-300, ValueError),
    (lambda v: arguments.integer("n", v, min=1), np.int64(0), ValueError),
    (lambda v: arguments.choice("c", v, ("a", "b")), None, TypeError),
    (lambda v: arguments.one_d_array("a", v), [[1.0, 2.0]], ValueError),
    (lambda v: arguments.one_d_array("a", v), ["x"], TypeError),
    (lambda v: arguments.same_length({"t": v, "wx": [1.0]}), [1.0, 2.0], ValueError),
    (lambda v: arguments.path("p", v), b"bytes", TypeError),
])
def test_the_checks_themselves(check, value, kind):
    with pytest.raises(kind):
        check(value)


def test_the_checks_accept_numpy_numbers_and_return_plain_ones():
    assert arguments.finite_number("x", np.float32(1.5), unit="s") == 1.5
    assert type(arguments.integer("n", np.int64(3), min=1)) is int
    assert arguments.one_d_array("a", (1, 2)).dtype == np.float64
    assert "1e-09 <= x <= 1e+12 Hz" in pytest.raises(ValueError, arguments.positive, "f", 0.0, unit="Hz").value.args[0]
