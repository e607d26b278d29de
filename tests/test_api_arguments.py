"""The Python API (``import spinsail`` and the parameter dataclasses it takes) refuses nonsense.

Every bad argument raises ValueError or TypeError whose message names the argument, never an
AttributeError, IndexError or a numpy broadcast error from deep inside.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import spinsail
from spinsail.core import arguments
from spinsail.core.telemetry import make_metadata, write_telemetry
from spinsail.ingest.mapping import Mapping
from spinsail.pipeline.analysis.events import Event
from spinsail.pipeline.campaign.campaign import Matching
from spinsail.pipeline.compare.match import PeakSource, Reference
from spinsail.pipeline.compare.track import MAX_DAMPING_WINDOWS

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
    ("empty band", lambda p: spinsail.PeakParams(f_min_hz=0.5, f_max_hz=0.1), "f_min_hz"),
    ("band beyond the spectrum", lambda p: spinsail.peaks_product(p["sframe"], p["smeta"],
                                                                  spinsail.PeakParams(f_min_hz=10.0)), "f_min_hz"),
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
    ("cut without a span", lambda p: spinsail.cut_window(p["tel"], None), "start_s"),
    ("cut without a duration", lambda p: spinsail.cut_window(p["tel"], None, start_s=200.0), "duration_s"),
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
    ("welch segment", lambda p: spinsail.spectrum_product(p["wframe"], p["wmeta"],
                                                          spinsail.SpectrumParams(method="welch", segment_s=1e6)),
     "segment_s"),
    ("resolution", lambda p: spinsail.spectrum_product(p["wframe"], p["wmeta"],
                                                       spinsail.SpectrumParams(resolution_hz=1e-6)), "resolution_hz"),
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


# ---- every exported function, with hypothesis --------------------------------------------------------
#
# Each exported function is called with valid arguments except one, which hypothesis draws from
# values of that argument's kind that are always wrong: of the wrong type, non-finite, out of range,
# of the wrong shape or dtype, unsorted or repeated times, DataFrames without a column or with
# strings in one, metadata without a key. The call must raise TypeError or ValueError (never a
# KeyError, AttributeError, IndexError or numpy's own error) whose message names that argument.

import re  # noqa: E402
import tracemalloc  # noqa: E402

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from spinsail.pipeline.analysis import guards  # noqa: E402

N = 4000  # samples of the arrays below (as in the products fixture)
COMPLEX = st.complex_numbers(min_magnitude=1e-3, max_magnitude=1e3, allow_nan=False,
                             allow_infinity=False).filter(lambda z: z.imag != 0)
NOT_REAL = st.one_of(st.text(max_size=4), st.booleans(), COMPLEX, st.lists(st.floats(0, 1), max_size=2),
                     st.dictionaries(st.text(max_size=2), st.floats(0, 1), max_size=1), st.just(object()))
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])
HUGE = st.floats(min_value=1.1 * arguments.LARGEST, max_value=1e300)


def _number(*, optional=False, below=None, above_ok=False):
    """Wrong values of a number argument: not a real number, non-finite, beyond 1e12 or below ``below``."""
    wrong = [NOT_REAL, NON_FINITE]
    if not above_ok:
        wrong.append(HUGE)
    if below is not None:
        wrong.append(st.floats(max_value=below, exclude_max=True, allow_nan=False, allow_infinity=False))
    if not optional:
        wrong.append(st.none())
    return st.one_of(*wrong)


def _integer(lo, hi, *, optional=False):
    wrong = [st.floats(allow_nan=False).map(lambda x: x + 0.5 if x.is_integer() else x), st.booleans(),
             st.text(max_size=3), st.integers(max_value=lo - 1)]
    if hi is not None:
        wrong.append(st.integers(min_value=hi + 1))
    if not optional:
        wrong.append(st.none())
    return st.one_of(*wrong)


def _choice(choices, *, optional=False):
    wrong = [st.text(max_size=6).filter(lambda v: v not in choices), st.integers(), st.lists(st.text(), max_size=1)]
    return st.one_of(*wrong) if optional else st.one_of(*wrong, st.none())


def _text(*, optional=True):
    wrong = [st.integers(), st.binary(max_size=3), st.lists(st.text(max_size=2), max_size=2), st.just("  ")]
    return st.one_of(*wrong) if optional else st.one_of(*wrong, st.none())


def _path(*, optional=False):
    wrong = [st.integers(), st.floats(), st.binary(max_size=3), st.lists(st.text(max_size=3), max_size=2), st.just("")]
    return st.one_of(*wrong) if optional else st.one_of(*wrong, st.none())


BOOL = st.one_of(st.integers(), st.text(max_size=3), st.none(), st.floats())
PARAMS = st.one_of(st.dictionaries(st.text(max_size=3), st.floats(0, 1), max_size=2), st.text(max_size=3),
                   st.integers(), st.none())


def _params(other):
    """Wrong parameter records: dicts, strings, numbers, None, or another stage's record."""
    return st.one_of(PARAMS, st.just(other))


def _with(a, i, value):
    a = np.array(a, dtype=np.float64)
    a[i] = value
    return a


def _array(*, times=False, optional=False, nan_ok=False):
    """Wrong values of a 1-D array of N real numbers (``times``: strictly increasing ones)."""
    base = np.arange(float(N))
    wrong = [st.just(np.zeros(N, dtype=bool)), st.just(base + 1j), st.just(base.astype(str)),
             st.just(base.reshape(-1, 2)), st.just(base[:-1]), st.just(np.full(N, "1.0", dtype=object)),
             st.just(np.broadcast_to(0.0, (arguments.MAX_SAMPLES + 1,))),
             st.text(max_size=3), st.dictionaries(st.text(max_size=2), st.floats(0, 1), max_size=1)]
    if not nan_ok:
        wrong.append(st.tuples(st.integers(0, N - 1), NON_FINITE).map(lambda c: _with(base, *c)))
    if times:
        wrong += [st.integers(1, N - 1).map(lambda i: _with(base, i, base[i - 1])),  # a time repeated
                  st.integers(1, N - 1).map(lambda i: _with(base, i, base[i - 1] - 0.5))]  # one going back
    if not optional:
        wrong.append(st.none())
    return st.one_of(*wrong)


def _frame(frame, columns, *, time_column=None):
    """Wrong values of a DataFrame argument holding ``columns``."""
    cols = st.sampled_from(list(columns))
    wrong = [st.just(frame.to_dict()), st.just(frame.to_numpy()), st.just("frame"), st.none(), st.just([1.0]),
             cols.map(lambda c: frame.drop(columns=c)),
             cols.map(lambda c: frame.assign(**{c: frame[c].astype(str)})),
             cols.map(lambda c: frame.assign(**{c: frame[c] + 1j})),
             cols.map(lambda c: frame.assign(**{c: frame[c] > 0}))]
    if time_column is not None:
        wrong += [st.just(frame.iloc[::-1].reset_index(drop=True)),
                  st.integers(1, len(frame) - 1).map(
                      lambda i: frame.assign(**{time_column: _with(frame[time_column], i, frame[time_column][i - 1])}))]
    return st.one_of(*wrong)


def _meta(meta, fields):
    """Wrong metadata: not a dict, empty, one required key missing or of the wrong kind."""
    keys = st.sampled_from(sorted(fields))
    return st.one_of(st.just([1, 2]), st.just("meta"), st.integers(), st.just({}),
                     keys.map(lambda k: {**meta, k: ["x"]}),
                     keys.map(lambda k: {key: v for key, v in meta.items() if key != k}))


def _instant():
    """Wrong values of a start: not a time, text that is none, an instant beyond the data's epoch's reach."""
    return st.one_of(NOT_REAL.filter(lambda v: not isinstance(v, str)), NON_FINITE, HUGE, st.just("yesterday"),
                     st.just([2010, 6, 9]))


def _duration():
    return st.one_of(st.just("forever"), st.just(-5.0), st.just(0.0), NON_FINITE, st.just([1.0]), st.just(object()))


def _table_wrong(frame):
    """Wrong values of a table argument whose columns are named: not a DataFrame, or one column missing."""
    return st.one_of(st.just(frame.to_dict()), st.just("table"), st.none(), st.just([1.0]),
                     st.sampled_from(list(frame.columns)).map(lambda c: frame.drop(columns=c)))


def _window_pair(p):
    return st.one_of(st.just(p["wframe"]), st.just((p["wframe"], p["wmeta"], None)), st.just("window"),
                     _frame(p["wframe"], ("wx", "wy")).map(lambda f: (f, p["wmeta"])),
                     _meta(p["wmeta"], guards.WINDOW_METADATA).map(lambda m: (p["wframe"], m)))


def _valid_values(v) -> bool:
    """Whether ``v`` is a valid array of values for f_norm: 1-D finite float64 within the size limit."""
    return (isinstance(v, np.ndarray) and v.dtype == np.float64 and v.ndim == 1 and v.size <= arguments.MAX_SAMPLES
            and bool(np.isfinite(v).all()))


MODES_WRONG = st.one_of(st.just([0.884]), st.just({}), st.just({"B0": math.nan}), st.just({"B0": "0.88"}),
                        st.just({"B0": -1.0}), st.just("B0"), st.none())


def _api(p):
    """function label -> (the function, its valid keyword arguments, {argument: strategy of wrong values})."""
    t = p["frame"]["t"].to_numpy()
    arrays = {"t": t, "wx": p["frame"]["wx"].to_numpy(), "wy": p["frame"]["wy"].to_numpy(),
              "wz": p["frame"]["wz"].to_numpy()}
    tel_meta, wmeta, smeta = p["meta"], p["wmeta"], p["smeta"]
    s = spinsail.spectrum(**arrays)
    peaks_frame, peaks_doc = spinsail.pick_peaks(p["spectrum"])
    source = _source(p)
    craft = spinsail.load_config(CONFIG)
    wp, sp, pp = spinsail.WindowParams(200.0, 3000.0), spinsail.SpectrumParams(), spinsail.PeakParams()
    span = {"start_s": _number(optional=True), "duration_s": _number(optional=True, below=arguments.SMALLEST_POSITIVE)}
    in_memory = {**span, "start": _instant(), "duration": _duration(),
            "event": st.one_of(st.just("no-such-event"), st.integers(), st.just([1])),
            "options": st.one_of(st.integers(), st.text(max_size=3))}
    found = spinsail.peaks(s)
    tp = spinsail.TrackParams(window_s=1000.0, hop_s=500.0)
    tracked = spinsail.track(p["tel"], params=tp)
    per_axis = st.one_of(st.just([1.0]), st.just({"wx": s.amplitude["wx"]}),
                         _array().map(lambda a: {"wx": a, "wy": a}), st.text(max_size=3))
    positive = _number(below=arguments.SMALLEST_POSITIVE)
    return {
        "Spectrum": (spinsail.Spectrum, {f.name: getattr(s, f.name) for f in dataclasses.fields(s)}, {
            "frequency_hz": _array(times=True), "f_norm": _array(), "amplitude": per_axis,
            "amplitude_unit": _choice(("rad/s",)), "phase_rad": per_axis, "quantity": _choice(("amplitude", "psd")),
            "spin_rate_hz": positive, "resolution_hz": positive, "metadata": st.one_of(st.text(), st.just([1])),
            "window": _window_pair(p)}),
        "Peaks": (spinsail.Peaks, {f.name: getattr(found, f.name) for f in dataclasses.fields(found)}, {
            **{name: _array(nan_ok=name == "f_unc_hz")
               for name in ("rank", "frequency_hz", "f_norm", "amplitude", "prominence", "f_unc_hz")},
            "amplitude_unit": _choice(("rad/s", "(rad/s)^2/Hz")), "spin_rate_hz": positive,
            "axis": _choice(("wx", "wy")), "columns": st.one_of(st.text(), st.just([1]), st.none()),
            "metadata": st.one_of(st.text(), st.just([1]), st.none())}),
        "spectrum": (spinsail.spectrum, arrays, {
            "t": _array(times=True), "wx": _array(), "wy": _array(), "wz": _array(),
            "meta": _meta(tel_meta, guards.TELEMETRY_METADATA), **in_memory, "params": _params(pp),
            "source": _choice(("flight", "surrogate", "mpm", "unknown")), "window_file": _text()}),
        "peaks": (spinsail.peaks, {"data": t, **{k: v for k, v in arrays.items() if k != "t"}}, {
            "data": _array(times=True), "wx": _array(), "wy": _array(), "wz": _array(),
            "meta": _meta(tel_meta, guards.TELEMETRY_METADATA), "params": _params(sp), "modal": BOOL,
            "window": _window_pair(p), **in_memory, "spectrum_params": _params(pp),
            "source": _choice(("flight", "surrogate", "mpm", "unknown")), "spectrum_file": _text(), "window_file": _text()}),
        "peaks of a spectrum frame": (spinsail.peaks, {"data": p["sframe"], "meta": smeta}, {
            "data": _frame(p["sframe"], ["f_hz", "amp_wx", "phase_wx", "amp_wy"], time_column="f_hz").filter(
                lambda v: not isinstance(v, pd.DataFrame) or "f_hz" in v.columns),
            "meta": _meta(smeta, guards.SPECTRUM_METADATA)}),
        "window_product": (spinsail.window_product, {"frame": p["frame"], "meta": tel_meta, "params": wp}, {
            "frame": _frame(p["frame"], ["t", "wx", "wy", "wz"], time_column="t"),
            "meta": _meta(tel_meta, guards.TELEMETRY_METADATA), "params": _params(sp),
            "axis": _choice(("wx", "wy")), "event": st.one_of(st.text(max_size=3), st.integers(), st.just([1])),
            "telemetry": _text()}),
        "spectrum_product": (spinsail.spectrum_product, {"frame": p["wframe"], "wmeta": wmeta}, {
            "frame": _frame(p["wframe"], ["wx", "wy"]), "wmeta": _meta(wmeta, guards.WINDOW_METADATA),
            "params": _params(pp), "window_file": _text()}),
        "peaks_product": (spinsail.peaks_product, {"spectrum": p["sframe"], "smeta": smeta}, {
            "spectrum": _frame(p["sframe"], ["f_hz", "f_norm", "amp_wx", "phase_wy"], time_column="f_hz"),
            "smeta": _meta(smeta, guards.SPECTRUM_METADATA), "params": _params(sp), "window": _window_pair(p),
            "spectrum_file": _text(), "window_file": _text()}),
        "Spectrum.from_product": (spinsail.Spectrum.from_product, {"table": p["sframe"], "meta": smeta}, {
            "table": _frame(p["sframe"], ["f_hz", "f_norm", "amp_wx", "phase_wy"], time_column="f_hz"),
            "meta": _meta(smeta, guards.SPECTRUM_METADATA), "window": _window_pair(p)}),
        "Peaks.from_product": (spinsail.Peaks.from_product, {"table": peaks_frame, "doc": peaks_doc}, {
            "table": _frame(peaks_frame, ["rank", "f_hz", "f_norm", "amplitude", "f_unc_hz"]),
            "doc": _meta(peaks_doc, guards.PEAKS_METADATA)}),
        "cut_window": (spinsail.cut_window, {"telemetry": p["tel"], "start_s": 200.0, "duration_s": 3000.0}, {
            "telemetry": _path(), "out": _path(optional=True),
            "event": st.one_of(st.text(max_size=3), st.integers(), st.just({"name": "e"})), **span,
            "max_gap_s": _number(below=0.0), "max_missing": _number(below=0.0, above_ok=True) | st.floats(1.01, 10),
            "detrend_degree": _integer(-1, arguments.MAX_DETREND_DEGREE), "catalogue": _path(optional=True)}),
        "take_spectrum": (spinsail.take_spectrum, {"window_file": p["window"], "out": p["dir"] / "s2.parquet"}, {
            "window_file": _path(), "out": _path(), "params": _params(pp)}),
        "pick_peaks": (spinsail.pick_peaks, {"spectrum_file": p["spectrum"]}, {
            "spectrum_file": _path(), "out": _path(optional=True), "params": _params(sp),
            "modal_window": _path(optional=True)}),
        "read_window": (spinsail.read_window, {"path": p["window"]}, {"path": _path()}),
        "read_spectrum": (spinsail.read_spectrum, {"path": p["spectrum"]}, {"path": _path()}),
        "read_peaks": (spinsail.read_peaks, {"path": p["dir"] / "p.json"}, {"path": _path()}),
        "read_telemetry": (spinsail.read_telemetry, {"path": p["tel"]}, {"path": _path(), "utc": BOOL}),
        "ingest_file": (spinsail.ingest_file, {"raw_path": p["tel"], "mapping": Mapping(),
                                               "out": p["dir"] / "i.parquet"}, {
            "raw_path": _path(), "mapping": st.one_of(st.just({"format": "csv"}), st.text(max_size=3), st.none()),
            "out": _path()}),
        "load_mapping": (spinsail.load_mapping, {"path": "m.toml"}, {"path": _path()}),
        "load_config": (spinsail.load_config, {"path": CONFIG}, {"path": _path()}),
        "load_campaign": (spinsail.load_campaign, {"path": ROOT / "data" / "ikaros" / "campaign.toml"}, {
            "path": _path(), "preset": _text()}),
        "craft_modes": (spinsail.craft_modes, {"craft": craft}, {
            "craft": st.one_of(st.just(str(CONFIG)), st.none(), st.integers(), st.just({"sail": {}})), "exact": BOOL}),
        "mode_dict": (spinsail.mode_dict, {"m": spinsail.craft_modes(craft), "where": "ikaros"}, {
            "m": st.one_of(st.just(MODES), st.none(), st.text(max_size=3)), "where": _text(optional=False)}),
        "assign_modes": (spinsail.assign_modes, {"f_norm": [0.88, 1.5], "modes": MODES}, {
            "f_norm": _array().filter(lambda v: not _valid_values(v)), "modes": MODES_WRONG,
            "amplitude": _array(optional=True, nan_ok=True),  # of N values, beside two f_norm
            "strategy": _choice(("nearest", "highest")),
            "tolerance": _number(below=0.0, above_ok=True) | st.floats(1.0, 10.0)}),
        "event_table": (spinsail.event_table, {"event": "e", "sources": [source], "modes": MODES}, {
            "event": _text(optional=False), "sources": st.one_of(st.just([]), st.just("x"), st.just([3]), st.none()),
            "modes": MODES_WRONG, "references": st.one_of(st.just("x"), st.just([3]), st.none()),
            "n_peaks": _integer(1, arguments.MAX_COUNT), "strategy": _choice(("nearest", "highest")),
            "tolerance": _number(below=0.0, above_ok=True) | st.floats(1.0, 10.0),
            "lines": st.one_of(st.just([0.884]), st.just({"L": math.nan}), st.just({"L": "0.88"}), st.just("L"))}),
        "run_campaign": (spinsail.run_campaign, {"campaign": "c.toml", "out": p["dir"] / "o"}, {
            "campaign": _path(), "out": _path(), "preset": _text(), "report": st.one_of(st.integers(), st.text()),
            "progress": BOOL, "force": BOOL, "notes": st.one_of(st.just([3]), st.integers(), st.none()),
            "workers": _integer(1, arguments.MAX_WORKERS, optional=True), "scheduler": _text()}),
        "WindowParams": (spinsail.WindowParams, {"start_s": 0.0, "duration_s": 100.0}, {
            "start_s": _number(), "duration_s": _number(below=arguments.SMALLEST_POSITIVE),
            "max_gap_s": _number(below=0.0), "max_missing": _number(below=0.0, above_ok=True) | st.floats(1.01, 10),
            "detrend_degree": _integer(-1, arguments.MAX_DETREND_DEGREE)}),
        "SpectrumParams": (spinsail.SpectrumParams, {}, {
            "method": _choice(("fft", "welch")), "taper": _choice(("hann", "boxcar", "hamming", "blackman")),
            "pad": _number(below=1.0, above_ok=True) | st.floats(65.0, 1e6),
            "segment_s": _number(optional=True, below=arguments.SMALLEST_POSITIVE),
            "resolution_hz": _number(optional=True, below=arguments.SMALLEST_POSITIVE),
            "spin_hz": _number(optional=True, below=arguments.SMALLEST_POSITIVE)}),
        "track": (spinsail.track, {"telemetry": p["tel"], "params": tp}, {
            "telemetry": _path(), "modes": MODES_WRONG.filter(lambda v: v is not None), "config": _path(optional=True),
            "params": _params(pp), "workers": _integer(0, arguments.MAX_WORKERS, optional=True),
            "scheduler": _text(), "keywords": st.one_of(st.integers(), st.text(max_size=3))}),
        "TrackParams": (spinsail.TrackParams, {}, {
            "window_s": _number(optional=True, below=arguments.SMALLEST_POSITIVE),
            "hop_s": _number(optional=True, below=arguments.SMALLEST_POSITIVE),
            "tolerance": _number(below=0.0, above_ok=True) | st.floats(1.0, 10.0),
            "k_sigma": _number(below=arguments.SMALLEST_POSITIVE), "m_windows": _integer(1, arguments.MAX_COUNT),
            "reference_windows": _integer(2, arguments.MAX_COUNT), "max_gap_s": _number(below=0.0),
            "max_missing": _number(below=0.0, above_ok=True) | st.floats(1.01, 10),
            "spin_tolerance": _number(below=arguments.SMALLEST_POSITIVE),
            "damping_windows": _integer(1, MAX_DAMPING_WINDOWS)}),
        "Tracks": (spinsail.Tracks, {f.name: getattr(tracked, f.name) for f in dataclasses.fields(tracked)}, {
            "tracks": _table_wrong(tracked.tracks), "changes": _table_wrong(tracked.changes),
            "modes": MODES_WRONG, "metadata": st.one_of(st.text(), st.just([1]), st.none())}),
        "PeakParams": (spinsail.PeakParams, {}, {
            "axis": _choice(("wx", "wy"), optional=True), "f_min_hz": _number(optional=True, below=0.0),
            "f_max_hz": _number(optional=True, below=arguments.SMALLEST_POSITIVE),
            "floor_factor": _number(below=0.0),
            "rel_prominence": _number(below=0.0, above_ok=True) | st.floats(1.01, 9),
            "min_prominence": _number(below=0.0), "max_peaks": _integer(1, arguments.MAX_COUNT),
            "modal_f_max_hz": _number(optional=True, below=arguments.SMALLEST_POSITIVE)}),
    }


EXPORTED_FUNCTIONS = sorted(name for name in spinsail.__all__ if name != "InputError")
# The functions fuzzed (each exported one, and the two results' from_product) and the arguments of
# each, known before the fixture is made so that each (function, argument) is a test case of its own.
FUZZED = {**{name: getattr(spinsail, name) for name in EXPORTED_FUNCTIONS},
          "Spectrum.from_product": spinsail.Spectrum.from_product, "Peaks.from_product": spinsail.Peaks.from_product}
ARGUMENTS = {**{label: tuple(inspect.signature(fn).parameters) for label, fn in FUZZED.items()},
             "peaks of a spectrum frame": ("data", "meta")}
CASES_OF_EVERY_ARGUMENT = [(label, argument) for label in sorted(ARGUMENTS) for argument in ARGUMENTS[label]]


@pytest.fixture(scope="module")
def api(products):
    spinsail.pick_peaks(products["spectrum"], products["dir"] / "p.json")
    return _api(products)


def test_every_exported_function_is_fuzzed(api):
    assert set(api) == set(ARGUMENTS)
    for label, (fn, _, wrong) in api.items():
        assert fn == FUZZED.get(label, spinsail.peaks) and set(wrong) == set(ARGUMENTS[label]), label


def _names(message: str, argument: str) -> bool:
    return re.search(rf"(^|[^\w.]){re.escape(argument)}(\W|$)", message) is not None


API_FUZZ = settings(max_examples=15, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@pytest.mark.parametrize("label, argument", CASES_OF_EVERY_ARGUMENT)
@API_FUZZ
@given(data=st.data())
def test_a_wrong_argument_of_every_exported_function_is_refused_naming_it(api, label, argument, data):
    fn, valid, wrong = api[label]
    value = data.draw(wrong[argument], label="value")
    with pytest.raises((TypeError, ValueError)) as info:
        fn(**{**valid, argument: value})
    assert not isinstance(info.value, (KeyError, IndexError, AttributeError)), repr(info.value)
    assert type(info.value).__module__.startswith("spinsail"), repr(info.value)  # ours, not numpy's or pandas'
    message = str(info.value)
    assert "\n" not in message and _names(message, argument), (label, argument, message)


@pytest.mark.parametrize("label", ["spectrum", "peaks"])
def test_too_many_samples_are_refused_before_any_copy(api, label):
    """2^27 + 1 samples (a broadcast view: no memory of their own) are refused from their size:
    nothing near one array's size is allocated first."""
    fn, valid, _ = api[label]
    huge = np.broadcast_to(0.0, (arguments.MAX_SAMPLES + 1,))
    first = "t" if label == "spectrum" else "data"
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match="beyond the limit of"):
            fn(**{**valid, first: huge, "wx": huge, "wy": huge, "wz": huge})
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < huge.size * huge.itemsize / 100, peak


def test_valid_calls_of_the_fuzzed_functions_pass(api):
    """The valid arguments the fuzzing starts from are valid: the refusals come from the one wrong one."""
    for label, (fn, valid, _) in api.items():
        if label in ("run_campaign", "load_mapping", "ingest_file"):
            continue  # their valid calls read files this fixture does not make (a campaign run, a raw file)
        fn(**valid)
