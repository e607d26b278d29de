"""The report leads with the answer: its structure, its numbers, and its width in a real browser.

The products are made by hand in a temporary KESTREL campaign (peaks tables through the
pipeline's own match and verdict stages, tiny PNG figures), so the tests take seconds; the
width check renders the page in headless Chromium at 1280 px and is skipped where
/usr/bin/chromium is absent.
"""

from __future__ import annotations

import dataclasses
import html
import json
import math
import re
import shutil
import struct
import subprocess
import zlib
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from spinsail.pipeline.campaign.campaign import load_campaign
from spinsail.pipeline.campaign.event_products import EventProducts
from spinsail.pipeline.compare import match, tables, verdict
from spinsail.pipeline.report import report
from spinsail.pipeline.validation.steps.match import table_caption
from spinsail.pipeline.validation.steps.verdict import verdict_event
from spinsail.pipeline.validation.validate import match_arguments, verdict_arguments
from spinsail.sim import fmm
from spinsail.sim.config import load_config

HERE = Path(__file__).resolve().parent / "data" / "kestrel"
CHROMIUM = Path("/usr/bin/chromium")
SPIN_HZ = 0.08

CAMPAIGN = """
[campaign]
name = "KESTREL"
craft = "kestrel.toml"
scenarios = "scenarios.toml"
citation = "KESTREL test notes"

[matching]
model_tolerance = 0.02

[telemetry.unfurl]
raw = "unfurl.csv"
mapping = "unfurl.mapping.toml"

[[event]]
name = "sail_unfurl"
title = "After the sail unfurls"
telemetry = "unfurl"
time = 3000.0

[event.mpm]
scenario = "free"
window_start_s = 100.0
window_duration_s = 300.0

[[event.reference]]
source = "flight"
mode = "B0"
f_norm = 0.73

[[event]]
name = "attitude_trim"
title = "After the attitude trim"
telemetry = "unfurl"
time = 5000.0
"""


def _png(width: int = 40, height: int = 20) -> bytes:
    """A small grey PNG (the figures' content does not matter here, only that they are images)."""
    raw = b"".join(b"\x00" + b"\x80" * width for _ in range(height))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def _peaks(source: str, f_norm, f_unc_norm: float) -> match.PeakSource:
    """One source's peaks as the peaks stage makes them (ranked as given)."""
    f = np.asarray(f_norm, dtype=float)
    frame = pd.DataFrame({"rank": np.arange(1, f.size + 1), "f_hz": f * SPIN_HZ, "f_norm": f,
                          "f_unc_hz": f_unc_norm * SPIN_HZ, "amplitude": np.linspace(1e-3, 2e-4, f.size)})
    return match.PeakSource(source, frame, SPIN_HZ)


@pytest.fixture(scope="module")
def products(tmp_path_factory):
    """A campaign with hand-made peaks, tables, verdicts and figures: (campaign, products, report path)."""
    folder = tmp_path_factory.mktemp("report")
    shutil.copy(HERE / "kestrel.toml", folder / "kestrel.toml")
    (folder / "scenarios.toml").write_text('[scenario.free]\ndescription = "free motion"\n', encoding="utf-8")
    for name in ("unfurl.csv", "unfurl.mapping.toml"):
        (folder / name).write_text("# a stand-in: the report reads only the products\n", encoding="utf-8")
    (folder / "campaign.toml").write_text(CAMPAIGN, encoding="utf-8")
    c = load_campaign(folder / "campaign.toml")
    craft = load_config(c.craft)
    modes = fmm.mode_dict(fmm.craft_modes(craft), "kestrel")
    exact = fmm.mode_dict(fmm.craft_modes(craft, exact=True), "kestrel exact")
    out = folder / "out"
    (out / "tables").mkdir(parents=True)
    (out / "figures").mkdir()
    made = []
    for e in c.events:
        p = EventProducts(e, folder / "unfurl.csv", out / "w.parquet", out / "s.parquet", out / "p.json",
                          table=out / "tables" / f"{e.table}.csv", verdict=out / "tables" / f"verdict_{e.name}.csv")
        # telemetry: B0 at the FMM, B1 6 % above it (the FMM is then inconsistent), B2 missing
        sources = [_peaks("surrogate", [modes["B0"], modes["B1"] * 1.06, 2.4], 3e-5)]
        if e.mpm is not None:
            p.mpm = out / "mpm.parquet"
            p.mpm.write_bytes(b"stand-in")
            sources.append(_peaks("mpm", [modes["B0"] * 0.997, modes["B1"] * 1.03, modes["B2"]], 1e-5))
        frame = match.event_table(e.name, sources, modes, e.references, n_peaks=3)
        words = match_arguments(c, e)
        tables.write_table(frame, p.table.with_suffix(""), table_caption(
            words["campaign_name"], words["title"], words["axis"], words["craft_name"], words["strategy"],
            words["tolerance"], words["references"], words["lines"], "surrogate", e.mpm is not None))
        verdict_event(**verdict_arguments(c, e), table=p.table, modes=modes, exact_modes=exact, dest=p.verdict)
        p.figures = [out / "figures" / f"{k}_{e.name}.png" for k in ("rates", "spectra")]
        for png in p.figures:
            png.write_bytes(_png())
        made.append(p)
    dest = out / "report.html"
    report.campaign_report(c, made, None, [], dest)
    return c, made, dest


class Outline(HTMLParser):
    """The page's elements in document order: (tag, attributes, text inside it)."""

    def __init__(self):
        super().__init__()
        self.elements: list[list] = []
        self.open: list[list] = []

    def handle_starttag(self, tag, attrs):
        el = [tag, dict(attrs), ""]
        self.elements.append(el)
        if tag not in ("img", "br", "meta"):
            self.open.append(el)

    def handle_endtag(self, tag):
        while self.open:
            if self.open.pop()[0] == tag:
                break

    def handle_data(self, data):
        for el in self.open:
            el[2] += data


def outline(page: str) -> list[list]:
    parser = Outline()
    parser.feed(page)
    return parser.elements


def test_the_verdict_tables_come_first_then_figures_then_details(products):
    c, made, dest = products
    els = outline(dest.read_text(encoding="utf-8"))
    h2 = [text.strip() for tag, _, text in els if tag == "h2"]
    assert h2 == ["Contents", "The answer", "Figures", "Details"]
    tables_ = [(i, attrs) for i, (tag, attrs, _) in enumerate(els) if tag == "table"]
    first_figure = next(i for i, (tag, _, _) in enumerate(els) if tag == "figure")
    # one verdict table per event, before any figure and before any other table
    verdict = [i for i, attrs in tables_ if attrs.get("class") == "verdict"]
    assert len(verdict) == len(c.events)
    assert [i for i, _ in tables_][:len(verdict)] == verdict and verdict[-1] < first_figure
    heads = [text.strip() for tag, _, text in els[verdict[0]:] if tag == "th"][:7]
    assert heads == ["Mode", "Telemetry (surrogate) [f/f_spin]", "MPM [f/f_spin]", "FMM [f/f_spin]",
                     "Paper [f/f_spin]", "Deviation from telemetry [%]", "Verdict"]
    details = next(i for i, (tag, _, text) in enumerate(els) if tag == "h2" and text.strip() == "Details")
    assert all(i > details for i, attrs in tables_ if attrs.get("class") != "verdict")


def test_every_figure_has_an_image_and_a_caption_in_words(products):
    _, made, dest = products
    els = outline(dest.read_text(encoding="utf-8"))
    figures = [i for i, (tag, _, _) in enumerate(els) if tag == "figure"]
    assert len(figures) == sum(len(p.figures) for p in made)
    for i in figures:
        inner = els[i + 1:i + 3]
        assert inner[0][0] == "img" and inner[0][1]["src"].startswith("data:image/png;base64,")
        assert inner[1][0] == "figcaption" and len(inner[1][2].split()) >= 5, inner[1]
        title = els[i - 1]
        assert title[0] == "h3" and not re.search(r"\w_\w", title[2]), title  # words, not file names


def test_the_answer_says_what_agrees_and_what_is_unknown(products):
    _, made, dest = products
    page = dest.read_text(encoding="utf-8")
    answer = page[page.index('id="the-answer"'):page.index('id="figures"')]
    # B1 is 6 % above the FMM in the telemetry: inconsistent, and the MPM's one run claims no spread
    assert re.search(r"Inconsistent: FMM B1", answer)
    assert "n = 1, spread unknown" in answer
    assert "no run" in answer  # the trim has no MPM run
    assert not re.search(r"\d\.\d{6,}", answer) and not re.search(r"\de[-+]?\d", answer)  # no 7 digits, no exponents
    for p in made:
        v, _ = verdict.read_verdict(p.verdict)
        assert report.verdict_summary(v, p.mpm is not None) in answer


@pytest.mark.parametrize("seed", range(3))
def test_numbers_are_rounded_to_their_uncertainty(seed):
    rng = np.random.default_rng(seed)
    for _ in range(200):
        value = rng.uniform(0.1, 30.0)
        sigma = 10 ** rng.uniform(-6, -1)
        text = report.with_uncertainty(value, sigma)
        shown, shown_sigma = (float(x) for x in text.split(" ± "))
        decimals = len(text.split(" ± ")[1].split(".")[1]) if "." in text.split(" ± ")[1] else 0
        digits = shown_sigma * 10**decimals
        assert round(digits) in range(1, 20), text  # sigma shown with one significant digit, two if it is 1x
        assert abs(shown - value) <= 0.5 * 10**-decimals + 1e-12, text
        assert abs(shown_sigma - sigma) <= 0.5 * 10**-decimals + 1e-12, text
    for value in rng.uniform(0.01, 30.0, 50):  # sigma unknown: four significant digits
        assert len(report.with_uncertainty(value, math.nan).replace(".", "").lstrip("0")) == 4


# ---- the page in a real browser -----------------------------------------------------------------

MEASURE = """<script>
const page = document.documentElement;
const tables = Array.from(document.querySelectorAll('table')).map(t => ({
  right: t.getBoundingClientRect().right, container: t.parentElement.getBoundingClientRect().right,
  width: t.scrollWidth, box: t.clientWidth}));
const out = document.createElement('pre'); out.id = 'measured';
out.textContent = JSON.stringify({client: page.clientWidth, scroll: page.scrollWidth, tables: tables});
document.body.appendChild(out);
</script>"""


def measure_in_chromium(page: str, folder: Path) -> dict:
    """Lay the page out in headless Chromium at 1280 px and return the widths a script measured."""
    html_path = folder / "measure.html"
    html_path.write_text(page.replace("</body>", MEASURE + "</body>"), encoding="utf-8")
    profile = folder / "profile"
    profile.mkdir()
    res = subprocess.run([str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                          "--no-first-run", "--disable-background-networking", "--disable-component-update",
                          "--disable-sync", f"--user-data-dir={profile}", "--hide-scrollbars",
                          "--window-size=1280,2000", "--dump-dom", html_path.as_uri()],
                         capture_output=True, text=True, timeout=120)
    found = re.search(r'<pre id="measured">(.*?)</pre>', res.stdout, re.S)
    assert found, f"chromium wrote no measurement (exit {res.returncode}): {res.stderr[-500:]}"
    return json.loads(found.group(1).replace("&quot;", '"'))


def overflowing(m: dict) -> list[dict]:
    return [t for t in m["tables"] if t["right"] > t["container"] + 0.5 or t["width"] > t["box"] + 0.5]


@pytest.mark.skipif(not CHROMIUM.is_file(), reason="/usr/bin/chromium is absent (Debian: apt-get install "
                                                     "chromium); the page's width is not checked")
def test_no_table_is_wider_than_the_page_at_1280_px(products, tmp_path):
    _, _, dest = products
    m = measure_in_chromium(dest.read_text(encoding="utf-8"), tmp_path)
    assert len(m["tables"]) >= 4
    assert m["scroll"] <= m["client"], m  # no horizontal scrolling
    assert overflowing(m) == [], m


@pytest.mark.skipif(not CHROMIUM.is_file(), reason="/usr/bin/chromium is absent (Debian: apt-get install "
                                                     "chromium); the page's width is not checked")
def test_the_width_check_sees_a_table_that_is_too_wide(tmp_path):
    wide = pd.DataFrame({f"column_{k}": ["a_long_unbreakable_cell_text"] for k in range(12)})
    page = report.render("wide", "a table too wide for the page", [report.Part("The answer", [report.Table("t", "", wide)])])
    assert overflowing(measure_in_chromium(page, tmp_path))


# "flight" where it is the paper's: its published values, labelled as the paper's.
PAPERS_FLIGHT = re.compile(r"paper_flight_f_norm|paper's (published )?flight|paper's flight, MPM and FMM", re.I)


def _calls_it_flight(text: str) -> list[str]:
    """Each place in ``text`` that says "flight" other than of the paper's published flight values."""
    rest = PAPERS_FLIGHT.sub("", text)
    return [rest[max(0, m.start() - 60):m.end() + 60] for m in re.finditer("flight", rest, re.I)]


def test_nothing_made_from_surrogate_telemetry_calls_it_flight(products):
    """Verdict tables (CSV, Markdown), comparison captions, the report and figure labels say
    surrogate; "flight" appears only as the paper's published flight values, labelled so."""
    import matplotlib.pyplot as plt
    from matplotlib.text import Text

    from spinsail.pipeline.report.figures import RateSeries, SpectrumSeries, body_rates, source_label, spectra

    c, made, dest = products
    page = html.unescape(dest.read_text(encoding="utf-8"))
    config = page.index("Configuration and its assumptions")  # the craft file as the user wrote it
    texts = {"report": page[:config]}
    for p in made:
        for path in (p.verdict, p.verdict.with_suffix(".md"), p.table.with_suffix(".md")):
            texts[path.name] = path.read_text(encoding="utf-8")
        header = p.verdict.read_text(encoding="utf-8").splitlines()[0]
        assert header.startswith("#") and "SURROGATE" in header and "source surrogate" in header, header
        caption = p.verdict.with_suffix(".md").read_text(encoding="utf-8").splitlines()[0]
        assert "SURROGATE" in caption, caption
    assert "Telemetry: SURROGATE" in page and "paper's flight 0.730" in page
    captions = [text for tag, _, text in outline(page) if tag == "figcaption"]
    assert captions and all("Telemetry: SURROGATE" in x for x in captions), captions  # rates and spectra
    label = source_label({"source": "surrogate"})
    t = np.linspace(0.0, 10.0, 11)
    figures = [body_rates([RateSeries(label, t, t, t, t)], "After the sail unfurls"),
               spectra([SpectrumSeries(label, t, t + 1.0, 1.0)], {"B0": 1.0}, "After the sail unfurls")]
    texts["figures"] = "\n".join(x.get_text() for f in figures for x in f.findobj(Text))
    for f in figures:
        plt.close(f)
    assert "SURROGATE" in texts["figures"]
    for name, text in texts.items():
        assert _calls_it_flight(text) == [], name
    # and the check itself finds the old labels
    assert _calls_it_flight("| Flight [f/f_spin] |") and _calls_it_flight("SURROGATE telemetry (not flight data)")


def test_a_first_report_names_the_mpm_members_still_running_and_leaves_out_their_events_figures(products, tmp_path):
    c, made, _ = products
    with_mpm = [p for p in made if p.mpm is not None]
    assert with_mpm
    names = {p.event.name: [f"MPM run {p.event.name} (member {k})" for k in range(2)] for p in with_mpm}
    dest = tmp_path / "first.html"
    report.campaign_report(c, [dataclasses.replace(p, figures=[]) if p.mpm is not None else p for p in made],
                           None, [], dest, pending=names)
    page = dest.read_text(encoding="utf-8")
    assert "FIRST REPORT" in page and all(label in html.unescape(page) for labels in names.values() for label in labels)
    assert page.count("<figure>") == sum(len(p.figures) for p in made if p.mpm is None)


def test_the_contents_link_every_part_and_section_of_the_page(products):
    _, _, dest = products
    page = dest.read_text(encoding="utf-8")
    nav = page[page.index('<nav class="contents">'):page.index("</nav>")]
    links = re.findall(r'href="#([^"]+)"', nav)
    ids = re.findall(r'<(?:section|h3) id="([^"]+)"', page)
    assert links == ids and len(set(ids)) == len(ids)  # every heading once, in page order
    assert page.count("<h3") == len(re.findall(r"<h3 id=", page))


def test_the_banner_names_the_models_that_ran():
    from types import SimpleNamespace as NS

    from spinsail.pipeline.report.report import _models_text

    def made(name, mpm):
        return NS(event=NS(name=name), mpm=mpm)

    none = _models_text(None, [made("a", None), made("b", None)], {})
    assert "FMM" in none and "runs no MPM" in none and "Multi Particle" not in none
    both = _models_text(None, [made("a", "a.parquet"), made("b", "b.parquet")], {})
    assert "MPM" in both and "every event" in both
    some = _models_text(None, [made("a", "a.parquet"), made("b", None)], {"a": ["member 1"]})
    assert "runs of a" in some and "finished so far: none" in some
