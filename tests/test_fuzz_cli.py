"""Hostile input for every command (except ingest's raw-file readers), run in-process.

Every TOML format (spacecraft config, MPM scenarios and firings, ingest mapping, sweep
file, event catalogue) has each of its keys set in turn to a wrong type, NaN, infinity, a
negative number, zero and a huge number, and gets an unknown key; every numeric option
gets the same; outputs go to folders, under files and into read-only folders; inputs are
random bytes (hypothesis) and other encodings. Each invocation must:

- exit 0 or 2 (1 only where the command runs a check), never 3 (an internal error);
- print no Python traceback, and at most one line on stderr when it fails;
- leave no file under its final name, and no temporary file, when it fails;
- leave every input file byte-identical.

NaN, infinity and unknown keys are always bad input (exit 2); the other values may be valid.
"""

from __future__ import annotations

import copy
import errno
import itertools
import json
import math
import os
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomli_w
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spinsail.core.telemetry import make_metadata, write_telemetry
from spinsail.pipeline.cli import EXIT_INTERNAL, LOG_DIR_ENV, main

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "sim" / "configs" / "ikaros.toml"
CAMPAIGN = str(Path(__file__).resolve().parents[1] / "data" / "ikaros" / "campaign.toml")
GOLDEN_CI = str(Path(__file__).resolve().parents[1] / "outputs" / "golden" / "ci")
SPIN_HZ = 0.0417
BAD_VALUES = ["ten", math.nan, math.inf, -1.0, 0, 1e300, True, [1, "a"]]
ALWAYS_BAD = ("nan", "inf")  # reprs of values that no key accepts
BAD_OPTION_VALUES = ["nan", "inf", "-inf", "-1", "0", "1e300", "1e-300", "abc"]
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0

SCENARIOS = """
[scenario.tiny]
resolution = 4
stiffness_scale = 0.01
damping_ratio = 0.02
duration_s = 12.0
sample_rate_hz = 1.0
deflection_rad = 0.01
transverse_rate_rad_s = 0.003
diagnostics_interval_s = 2.0
snapshot_interval_s = 4.0

[scenario.blip]
resolution = 4
stiffness_scale = 0.01
duration_s = 2.0
sample_rate_hz = 1.0
diagnostics_interval_s = 1.0
snapshot_interval_s = 1.0

[firing.blip]
plume = false

[[firing.blip.pulses]]
group = [3, 4]
start_s = 0.0
duration_s = 0.5
period_s = 1.0
count = 1
"""

MAPPING = """
[file]
format = "delimited"
delimiter = ","
header = true
comment = "#"
allow_external = false

[columns]
t = "time"
wx = "gx"
wy = "gy"
wz = "gz"

[time]
format = "seconds"

[units]
wx = "deg/s"
wy = "deg/s"
wz = "deg/s"

[scale]
wx = 1.0

[offset]
wy = 0.0

[dataset]
source = "surrogate"
spacecraft = "IKAROS"
max_rate_rad_s = 5.0

[extra.thruster_flag]
column = "thr"
unit = "1"
"""

CATALOGUE = """
[[event]]
name = "e1"
kind = "deployment"
t = 100.0
window_start_s = 100.0
window_duration_s = 3000.0
axis = "wx"
"""


def _sweep_text(config: Path, scenarios: Path) -> str:
    return f"""
[sweep]
name = "fuzz"
config = "{config}"
scenario = "tiny"
scenarios = "{scenarios}"
out = "out"
stages = ["spectrum", "peaks", "fmm"]
settle_s = 2.0
max_runs = 100

[mpm]
resolution = 4
duration_s = 12.0

[[parameter]]
key = "sail.tip_mass_kg"
values = [0.4, 0.6]
"""


# ---- running a command and checking the invariants ------------------------------------------

_counter = itertools.count()


def fresh(folder: Path, suffix: str) -> Path:
    """A path in ``folder`` that no invocation has used."""
    return folder / f"out{next(_counter)}{suffix}"


def invoke(args, *, inputs=(), outputs=(), codes=(0, 2)):
    """Run ``spinsail ARGS`` in-process and assert the invariants of the module docstring."""
    inputs = [Path(p) for p in inputs]
    outputs = [Path(p) for p in outputs]
    before = {p: p.read_bytes() for p in inputs if p.is_file()}
    folders = {p.parent for p in outputs if p.parent.is_dir()}
    listing = {f: set(f.iterdir()) for f in folders}
    result = CliRunner().invoke(main, [str(a) for a in args])
    shown = f"spinsail {' '.join(map(str, args))}\nexit {result.exit_code}\n{result.output}"
    assert result.exit_code in codes, shown + f"\n{result.exception!r}"
    assert result.exit_code != EXIT_INTERNAL, shown
    assert "Traceback" not in result.output, shown
    if result.exit_code != 0:
        assert len(result.stderr.strip().splitlines()) <= 1, shown
        for out in outputs:
            assert not out.exists(), f"{out} written by a failed command\n{shown}"
        for folder in folders:
            assert set(folder.iterdir()) <= listing[folder], \
                f"files left in {folder}: {set(folder.iterdir()) - listing[folder]}\n{shown}"
    for p, data in before.items():
        assert p.read_bytes() == data, f"input {p} changed\n{shown}"
    return result


def leaves(doc, path=()):
    """Dotted paths (tuples) of every scalar or array-of-scalars value in a TOML document."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from leaves(v, (*path, k))
    elif isinstance(doc, list) and doc and all(isinstance(v, dict) for v in doc):
        for i, v in enumerate(doc):
            yield from leaves(v, (*path, i))
    else:
        yield path


def tables(doc, path=()):
    """Paths of every table (including the top level) of a TOML document."""
    if isinstance(doc, dict):
        yield path
        for k, v in doc.items():
            yield from tables(v, (*path, k))
    elif isinstance(doc, list) and doc and all(isinstance(v, dict) for v in doc):
        for i, v in enumerate(doc):
            yield from tables(v, (*path, i))


def mutated(doc, path, value):
    new = copy.deepcopy(doc)
    node = new
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    return new


def with_unknown_key(doc, path):
    new = copy.deepcopy(doc)
    node = new
    for part in path:
        node = node[part]
    node["bogus_key_x"] = 1
    return new


def toml_mutations(doc):
    """(label, document, must_fail) for every leaf x every bad value, and an unknown key in every table."""
    for path in leaves(doc):
        for value in BAD_VALUES:
            must_fail = repr(value) in ALWAYS_BAD
            yield f"{'.'.join(map(str, path))} = {value!r}", mutated(doc, path, value), must_fail
    for path in tables(doc):
        yield f"{'.'.join(map(str, path)) or 'top'}.bogus_key_x", with_unknown_key(doc, path), True


def check_toml_format(doc, folder: Path, name: str, run):
    """Write each mutation of ``doc`` as ``folder/name`` and run ``run(path)`` (which returns a Result)."""
    for label, bad, must_fail in toml_mutations(doc):
        path = folder / f"{next(_counter)}_{name}"
        path.write_text(tomli_w.dumps(bad), encoding="utf-8")
        result = run(path)
        if must_fail:
            assert result.exit_code == 2, f"{name}: {label} was accepted\n{result.output}"


# ---- fixtures: small valid inputs of every kind ---------------------------------------------


@pytest.fixture(autouse=True)
def _crash_logs_in_tmp(tmp_path_factory, monkeypatch):
    monkeypatch.setenv(LOG_DIR_ENV, str(tmp_path_factory.getbasetemp() / "crash-logs"))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    t = np.arange(4000.0)
    rng = np.random.default_rng(1)
    w = 2 * np.pi * SPIN_HZ
    frame = pd.DataFrame({
        "t": t,
        "wx": 1e-3 * np.sin(2 * np.pi * 0.89 * SPIN_HZ * t) + 1e-5 * rng.standard_normal(t.size),
        "wy": 1e-3 * np.cos(2 * np.pi * 0.89 * SPIN_HZ * t) + 1e-5 * rng.standard_normal(t.size),
        "wz": w + 1e-6 * rng.standard_normal(t.size),
    })
    tel = d / "tel.parquet"
    write_telemetry(frame, make_metadata(frame, source="surrogate", spacecraft="IKAROS",
                                         epoch_utc="2010-06-09T06:00:00Z"), tel)
    scenarios = d / "scenarios.toml"
    scenarios.write_text(SCENARIOS, encoding="utf-8")
    catalogue = d / "events.toml"
    catalogue.write_text(CATALOGUE, encoding="utf-8")
    mapping = d / "map.toml"
    mapping.write_text(MAPPING, encoding="utf-8")
    raw = d / "raw.csv"
    rows = ["time,gx,gy,gz,thr"] + [f"{i},{0.01 * math.sin(i / 5):.6f},{0.01 * math.cos(i / 5):.6f},15.0,0"
                                     for i in range(60)]
    raw.write_text("\n".join(rows) + "\n", encoding="utf-8")
    sweep = d / "sweep.toml"
    sweep.write_text(_sweep_text(CONFIG, scenarios), encoding="utf-8")
    window, spectrum, peaks = d / "w.parquet", d / "s.parquet", d / "p.json"
    for args in (["window", tel, "--start-s", 200, "--duration-s", 3000, "--out", window],
                 ["spectrum", window, "--out", spectrum],
                 ["peaks", spectrum, "--out", peaks]):
        result = CliRunner().invoke(main, [str(a) for a in args])
        assert result.exit_code == 0, result.output
    return {"dir": d, "tel": tel, "scenarios": scenarios, "catalogue": catalogue, "mapping": mapping, "raw": raw,
            "sweep": sweep, "window": window, "spectrum": spectrum, "peaks": peaks}


# ---- every key of every TOML format ---------------------------------------------------------


def test_every_config_key(files):
    doc = tomllib.loads(CONFIG.read_text(encoding="utf-8"))
    check_toml_format(doc, files["dir"], "config.toml",
                      lambda p: invoke(["fmm", "modes", "--config", p, "--json"], inputs=[p]))


def test_every_scenario_key(files):
    doc = tomllib.loads(SCENARIOS)
    doc["firing"] = {}  # fired only by mpm run (below)
    scenario_only = {"scenario": {"tiny": doc["scenario"]["tiny"]}}
    check_toml_format(scenario_only, files["dir"], "scenarios.toml",
                      lambda p: invoke(["mpm", "firing", CONFIG, "--scenarios", p, "--scenario", "tiny",
                                        "--no-plume", "--json"], inputs=[p, CONFIG]))


def test_every_firing_key(files):
    doc = tomllib.loads(SCENARIOS)
    firing_only = copy.deepcopy(doc)
    d = files["dir"]

    def run(p):
        out = fresh(d, ".parquet")
        return invoke(["mpm", "run", CONFIG, "--scenarios", p, "--scenario", "blip", "--out", out, "--no-progress",
                       "--no-plume"], inputs=[p, CONFIG], outputs=[out])

    for label, bad, must_fail in toml_mutations(firing_only["firing"]):
        candidate = copy.deepcopy(firing_only)
        candidate["firing"] = bad
        path = d / f"{next(_counter)}_firing.toml"
        path.write_text(tomli_w.dumps(candidate), encoding="utf-8")
        result = run(path)
        if must_fail:
            assert result.exit_code == 2, f"firing: {label} was accepted\n{result.output}"


def test_a_firing_without_its_scenario_is_refused(files):
    p = files["dir"] / "orphan.toml"
    p.write_text(SCENARIOS.replace("[firing.blip]", "[firing.bilp]").replace("firing.blip.pulses", "firing.bilp.pulses"))
    r = invoke(["mpm", "firing", CONFIG, "--scenarios", p, "--scenario", "tiny", "--no-plume"], inputs=[p])
    assert r.exit_code == 2 and "firing.bilp" in r.stderr and "did you mean 'blip'" in r.stderr


def test_every_mapping_key(files):
    doc = tomllib.loads(MAPPING)
    d = files["dir"]

    def run(p):
        out = fresh(d, ".parquet")
        return invoke(["ingest", files["raw"], "--mapping", p, "--out", out], inputs=[p, files["raw"]],
                      outputs=[out, out.with_name(out.stem + ".quarantine.parquet")])

    check_toml_format(doc, d, "map.toml", run)


@pytest.mark.parametrize("text, words", [
    ('[file]\nheadr = false\n', "did you mean 'header'"),
    ('[file]\nheader = "false"\n', "expected true or false"),
    ('[dataset]\nmax_rate_rad_s = "ten"\n', "expected a number"),
    ('[scale]\nwx = "big"\n', "expected a number"),
    ('[scale]\nwx = 0\n', "must not be 0"),
    ('[file]\ndelimiter = ""\n', "'' is empty"),
    ('[file]\nallow_external = true\n', "allow_external applies to formats hdf5 and netcdf only"),
    ('[columns]\nt = "time"\nwx = "gx"\nwy = "gx"\nwz = "gz"\n', "both map to raw column 'gx'"),
    ('[[ccsds.fields]]\nname = "a"\ndata_type = "int"\nbit_length = "sixteen"\n', "expected an integer"),
])
def test_mapping_examples_of_the_issue(files, text, words):
    p = files["dir"] / f"{next(_counter)}_m.toml"
    p.write_text(text, encoding="utf-8")
    out = fresh(files["dir"], ".parquet")
    r = invoke(["ingest", files["raw"], "--mapping", p, "--out", out], inputs=[p, files["raw"]], outputs=[out])
    assert r.exit_code == 2 and words in r.stderr


def test_every_sweep_key(files):
    doc = tomllib.loads(files["sweep"].read_text(encoding="utf-8"))
    check_toml_format(doc, files["dir"], "sweep.toml",
                      lambda p: invoke(["sweep", "status", p, "--json"], inputs=[p, CONFIG, files["scenarios"]]))


def test_every_catalogue_key(files):
    doc = tomllib.loads(CATALOGUE)
    d = files["dir"]

    def run(p):
        invoke(["events", "list", p, "--json"], inputs=[p])
        out = fresh(d, ".parquet")
        return invoke(["window", files["tel"], "--event", "e1", "--catalogue", p, "--out", out],
                      inputs=[p, files["tel"]], outputs=[out])

    check_toml_format(doc, d, "events.toml", run)


# ---- every numeric option -------------------------------------------------------------------

def _option_cases(f):
    tel, win, spec, peaks = f["tel"], f["window"], f["spectrum"], f["peaks"]
    window = ["window", tel, "--start-s", 200, "--duration-s", 3000]
    fmm = ["fmm", "modes", "--i2-i1", 0.5, "--nsc", 1.0, "--i1-ix", 5.0]
    return [
        # (argument list without the option, option, output suffix or None, allowed exit codes)
        (window, "--start-s", ".parquet", (0, 2)),
        (["window", tel, "--start-s", 200], "--duration-s", ".parquet", (0, 2)),
        (window, "--max-gap-s", ".parquet", (0, 2)),
        (window, "--max-missing", ".parquet", (0, 2)),
        (window, "--detrend", ".parquet", (0, 2)),
        (["spectrum", win], "--pad", ".parquet", (0, 2)),
        (["spectrum", win, "--method", "welch"], "--segment-s", ".parquet", (0, 2)),
        (["spectrum", win], "--resolution-hz", ".parquet", (0, 2)),
        (["spectrum", win], "--spin-hz", ".parquet", (0, 2)),
        (["peaks", spec], "--f-min-hz", ".json", (0, 2)),
        (["peaks", spec], "--f-max-hz", ".json", (0, 2)),
        (["peaks", spec], "--floor-factor", ".json", (0, 2)),
        (["peaks", spec], "--rel-prominence", ".json", (0, 2)),
        (["peaks", spec], "--min-prominence", ".json", (0, 2)),
        (["peaks", spec], "--max-peaks", ".json", (0, 2)),
        (["peaks", spec, "--modal", win], "--modal-f-max-hz", ".json", (0, 2)),
        (["events", "detect", tel], "--half-window-s", ".toml", (0, 2)),
        (["fmm", "modes", "--nsc", 1.0, "--i1-ix", 5.0], "--i2-i1", None, (0, 2)),
        (["fmm", "modes", "--i2-i1", 0.5, "--i1-ix", 5.0], "--nsc", None, (0, 2)),
        (["fmm", "modes", "--i2-i1", 0.5, "--nsc", 1.0], "--i1-ix", None, (0, 2)),
        (fmm, "--spin-hz", None, (0, 2)),
        (fmm + ["--exact"], "--i3-i2", None, (0, 2)),
        (["fmm", "sweep", "--points", 5, "--nsc", 1.0], "--i1-ix", ".csv", (0, 2)),
        (["fmm", "sweep", "--points", 5], "--spin-hz", ".csv", (0, 2)),
        (["fmm", "sweep"], "--points", ".csv", (0, 2)),
        (["fmm", "invert", "--b0-sigma", 0.01], "--b0", None, (0, 1, 2)),
        (["fmm", "invert", "--b0", 0.89], "--b0-sigma", None, (0, 1, 2)),
        (["fmm", "invert", "--b0", 0.89, "--b0-sigma", 0.01], "--max-sigma", None, (0, 1, 2)),
        (["match", "--event", "deployment", "--telemetry", peaks, "--config", CONFIG], "--n-peaks", "/", (0, 2)),
        (["match", "--event", "deployment", "--telemetry", peaks, "--config", CONFIG], "--tolerance", "/", (0, 2)),
        (["mpm", "match-fmm", peaks, "--config", CONFIG], "--tol", None, (0, 1, 2)),
        (["mpm", "firing", CONFIG, "--scenarios", f["scenarios"], "--scenario", "tiny", "--no-plume"],
         "--resolution", None, (0, 2)),
        (["mpm", "run", CONFIG, "--scenarios", f["scenarios"], "--scenario", "blip", "--no-plume",
          "--no-progress"], "--duration-s", ".parquet", (0, 2)),
        (["mpm", "run", CONFIG, "--scenarios", f["scenarios"], "--scenario", "blip", "--no-plume",
          "--no-progress"], "--sample-rate-hz", ".parquet", (0, 2)),
        (["mpm", "run", CONFIG, "--scenarios", f["scenarios"], "--scenario", "blip", "--no-plume",
          "--no-progress"], "--stiffness-scale", ".parquet", (0, 2)),
        (["mpm", "run", CONFIG, "--scenarios", f["scenarios"], "--scenario", "blip", "--no-plume",
          "--no-progress"], "--resolution", ".parquet", (0, 2)),
        (["figures", "event", "--name", "deployment", "--telemetry", tel, "--spectrum", spec, "--config", CONFIG],
         "--f-max-hz", "/", (0, 2)),
        (["track", tel], "--window-s", "/", (0, 2)),
        (["track", tel, "--window-s", 1000], "--hop-s", "/", (0, 2)),
        (["track", tel, "--window-s", 1000], "--k-sigma", "/", (0, 2)),
        (["track", tel, "--window-s", 1000], "--m-windows", "/", (0, 2)),
        (["track", tel, "--window-s", 1000], "--tolerance", "/", (0, 2)),
        (["track", tel, "--window-s", 1000], "--max-gap-s", "/", (0, 2)),
    ]


def _out_args(args, suffix, folder):
    """Add the output option of a command; (arguments, outputs)."""
    if suffix is None:
        return list(args), []
    if suffix == "/":
        out = fresh(folder, "")
        return [*args, "--out-dir", out], [out]
    out = fresh(folder, suffix)
    if args[:2] == ["fmm", "sweep"]:
        png = out.with_suffix(".png")
        return [*args, "--csv", out, "--png", png], [out, png]
    if args[0] == "mpm" and args[1] == "run":
        return [*args, "--out", out], [out, out.with_suffix(".diag.parquet"), out.with_suffix(".snapshots.npz")]
    return [*args, "--out", out], [out]


def test_every_numeric_option(files):
    inputs = [files[k] for k in ("tel", "window", "spectrum", "peaks", "scenarios")] + [CONFIG]
    for args, option, suffix, codes in _option_cases(files):
        for value in BAD_OPTION_VALUES:
            full, outputs = _out_args([*args, option, value], suffix, files["dir"])
            r = invoke(full, inputs=inputs, outputs=outputs, codes=codes)
            if value in ("nan", "inf", "-inf", "abc"):
                assert r.exit_code == 2 and option in r.stderr, r.output


def test_sweep_workers_option_is_checked_before_any_cluster_starts(files):
    for value in ("nan", "-1", "0", "1e300", "abc"):
        r = invoke(["sweep", "run", files["sweep"], "--workers", value], inputs=[files["sweep"]])
        assert r.exit_code == 2 and "--workers" in r.stderr


def test_mpm_run_refuses_a_runaway_before_it_starts(files):
    for extra, words in ((["--resolution", 10000], "GiB of memory, beyond the limit"),
                         (["--duration-s", "1e9"], "GiB of memory, beyond the limit"),
                         (["--resolution", 16, "--stiffness-scale", 1, "--duration-s", "4e5"],
                          "of wall time, beyond the limit"),
                         (["--sample-rate-hz", "1e6"], "--sample-rate-hz"),
                         (["--duration-s", "0.001"], "0 sample(s)")):
        out = fresh(files["dir"], ".parquet")
        r = invoke(["mpm", "run", CONFIG, "--scenarios", files["scenarios"], "--scenario", "tiny", "--out", out,
                    "--no-progress", "--no-plume", *extra], inputs=[files["scenarios"]], outputs=[out])
        assert r.exit_code == 2 and words in r.stderr, r.stderr


# (what is changed in the fuzz sweep file, words of the one-line refusal): each a sweep that would
# run away (memory, wall time, runs) or run for nothing, refused before a cluster starts.
SWEEP_RUNAWAYS = [
    (("resolution = 4", "resolution = 100000"), "GiB of memory, beyond the limit"),
    (("duration_s = 12.0", "duration_s = 1e9"), "beyond the limit"),
    (("resolution = 4\nduration_s = 12.0", "resolution = 150\nduration_s = 2e7\nsnapshot_interval_s = 2e7\n"
                                              "diagnostics_interval_s = 2e7"), "h of wall time, beyond the limit"),
    # within the limits at one step per sample (65 s); the base config's step says otherwise
    (("resolution = 4\nduration_s = 12.0", "resolution = 64\nduration_s = 4e4"), "would take about"),
    (('stages = ["spectrum", "peaks", "fmm"]', 'stages = ["linear"]\n[mpm]\nresolution = 64'),
     "no time stepping: needs about"),
    (('stages = ["spectrum", "peaks", "fmm"]', "stages = []"), "sweep.stages: empty"),
    (('stages = ["spectrum", "peaks", "fmm"]', 'stages = ["fmm", "fmm"]'), "names a stage twice"),
    (("values = [0.4, 0.6]", "range = {start = 0.3, stop = 0.9, num = 1000}\n[[parameter]]\n"
      'key = "sail.attachment_radius_m"\nrange = {start = 1.6, stop = 2.0, num = 1000}'),
     "1000000 runs (1000 x 1000), beyond the limit of 100"),
    (("values = [0.4, 0.6]", "range = {start = 0.3, stop = 0.9, num = 10000000}"), "range.num"),
    (("max_runs = 100", "max_runs = 1"), "2 runs (2), beyond the limit of 1"),
]


@pytest.mark.parametrize("change, words", SWEEP_RUNAWAYS, ids=[w for _, w in SWEEP_RUNAWAYS])
def test_sweep_run_refuses_a_runaway_before_any_cluster_starts(files, change, words):
    text = files["sweep"].read_text(encoding="utf-8")
    old, new = change
    assert old in text
    if new.startswith('stages = ["linear"]'):  # a second [mpm] table is no TOML: change the one there
        text = text.replace("resolution = 4", "resolution = 64")
        new = 'stages = ["linear"]'
    path = files["dir"] / f"runaway{next(_counter)}.toml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    out = files["dir"] / f"runaway_out{next(_counter)}"
    r = invoke(["sweep", "run", path, "--out", out, "--workers", 1, "--no-progress"], inputs=[path], codes=(2,))
    assert words in r.stderr and str(path) in r.stderr, r.stderr
    assert not out.exists()  # no lock, no folder: nothing started


@pytest.mark.parametrize("command", [["mpm", "modes", CONFIG, "--full", "--resolution", 64],
                                     ["mpm", "modes", CONFIG, "--resolution", 10000],
                                     ["mpm", "firing", CONFIG, "--resolution", 10000]])
def test_commands_without_time_stepping_refuse_a_mesh_beyond_the_limits(command):
    r = invoke(command, codes=(2,))
    assert "beyond the limit" in r.stderr and "--force" in r.stderr, r.stderr
    small = [*command[:-1], 4, "--json"]  # the same command within the limits runs
    assert json.loads(invoke(small, codes=(0,)).stdout)


def test_a_spectrum_beyond_the_memory_limit_is_refused(files, monkeypatch):
    from spinsail.pipeline.analysis import guards

    # the window has 3000 samples: padded x64 they take 12 MiB, so a limit of 8 MiB refuses them
    monkeypatch.setattr(guards, "SPECTRUM_MEMORY_LIMIT_BYTES", 8 * 2**20)
    out = fresh(files["dir"], ".parquet")
    r = invoke(["spectrum", files["window"], "--pad", 64, "--out", out], inputs=[files["window"]], outputs=[out],
               codes=(2,))
    assert "beyond the limit" in r.stderr and "--pad" in r.stderr
    assert invoke(["spectrum", files["window"], "--pad", 2, "--out", out], inputs=[files["window"]]).exit_code == 0


# ---- outputs on folders, under files, in read-only folders ----------------------------------

def _writers(f):
    d = f["dir"]
    return [
        ["window", f["tel"], "--start-s", 200, "--duration-s", 3000, "--out"],
        ["spectrum", f["window"], "--out"],
        ["peaks", f["spectrum"], "--out"],
        ["events", "detect", f["tel"], "--half-window-s", 100, "--out"],
        ["fmm", "sweep", "--points", 5, "--png", d / "x.png", "--csv"],
        ["fmm", "table2", "--out-dir"],
        ["match", "--event", "deployment", "--telemetry", f["peaks"], "--config", CONFIG, "--out-dir"],
        ["mpm", "run", CONFIG, "--scenarios", f["scenarios"], "--scenario", "blip", "--no-plume", "--no-progress",
         "--out"],
        ["track", f["tel"], "--window-s", 1000, "--out-dir"],
        ["report", CAMPAIGN, "--out"],
    ]


def test_outputs_on_folders_and_under_files(files):
    d = files["dir"]
    blocker = d / "a_file"
    blocker.write_text("not a folder")
    inputs = [files[k] for k in ("tel", "window", "spectrum", "peaks", "scenarios")] + [CONFIG, blocker]
    for args in _writers(files):
        folder = d / f"folder{next(_counter)}"
        folder.mkdir()
        if args[-1] != "--out-dir":  # a folder where a file is to be written
            invoke([*args, folder], inputs=inputs, codes=(2,))
        r = invoke([*args, blocker / "sub" / "x.out"], inputs=inputs, codes=(1, 2) if args[1] == "table2" else (2,))
        assert r.exit_code != 0


@pytest.mark.skipif(IS_ROOT, reason="root writes into read-only folders")
def test_outputs_in_a_read_only_folder(files):
    d = files["dir"]
    inputs = [files[k] for k in ("tel", "window", "spectrum", "peaks", "scenarios")] + [CONFIG]
    for args in _writers(files):
        folder = d / f"ro{next(_counter)}"
        folder.mkdir()
        folder.chmod(0o555)
        try:
            invoke([*args, folder / "x.out"], inputs=inputs, codes=(1, 2) if args[1] == "table2" else (2,))
        finally:
            folder.chmod(0o755)


def test_an_output_that_is_the_input_is_refused(files):
    d = files["dir"]
    link = d / "link.parquet"
    if not link.exists():
        link.symlink_to(files["window"])
    hard = d / "hard.parquet"
    if not hard.exists():
        os.link(files["spectrum"], hard)
    for args in (["window", files["tel"], "--start-s", 200, "--duration-s", 3000, "--out", files["tel"]],
                 ["spectrum", files["window"], "--out", files["window"]],
                 ["spectrum", link, "--out", files["window"]],
                 ["peaks", files["spectrum"], "--out", hard],
                 ["events", "detect", files["tel"], "--half-window-s", 100, "--out", files["tel"]],
                 ["mpm", "run", CONFIG, "--scenarios", files["scenarios"], "--scenario", "blip", "--out",
                  files["scenarios"]]):
        r = invoke(args, inputs=[files["tel"], files["window"], files["spectrum"], files["scenarios"]], codes=(2,))
        assert "is the input" in r.stderr


# ---- hostile file contents ------------------------------------------------------------------

FUZZ = settings(max_examples=15, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def _consumers(f, path):
    d = f["dir"]
    return {
        "config": (["fmm", "modes", "--config", path], []),
        "scenario": (["mpm", "firing", CONFIG, "--scenarios", path, "--scenario", "tiny", "--no-plume"], []),
        "mapping": (["ingest", f["raw"], "--mapping", path, "--out"], [".parquet"]),
        "sweep": (["sweep", "status", path], []),
        "catalogue": (["events", "list", path], []),
        "peaks": (["match", "--event", "deployment", "--telemetry", path, "--config", CONFIG, "--out-dir"], ["/"]),
        "window": (["spectrum", path, "--out"], [".parquet"]),
        "spectrum": (["peaks", path, "--out"], [".json"]),
        "telemetry": (["events", "detect", path, "--out"], [".toml"]),
        "tracked": (["track", path, "--out-dir"], ["/"]),
        "snapshots": (["figures", "mesh", path, "--out"], [".png"]),
        "table": (["check", "--tables", f.get("tables", d), "--golden", GOLDEN_CI], []),
        "golden": (["check", "--tables", f.get("tables", d), "--golden", f.get("tables", d)], []),
    }


def _run_consumer(f, kind, data: bytes):
    path = f["dir"] / f"{next(_counter)}_{kind}.in"
    if kind in ("table", "golden"):  # the commands read fixed names in a folder
        f["tables"] = f["dir"] / f"tables{next(_counter)}"
        f["tables"].mkdir()
        for name in ("table2_fmm.csv", "table3_deployment.csv"):
            (f["tables"] / name).write_bytes(data)
        path = f["tables"] / "table2_fmm.csv"
    else:
        path.write_bytes(data)
    args, outs = _consumers(f, path)[kind]
    outputs = []
    if outs:
        out = fresh(f["dir"], "" if outs[0] == "/" else outs[0])
        args, outputs = [*args, out], [out]
    return invoke(args, inputs=[path, f["raw"]], outputs=outputs)


@pytest.mark.parametrize("kind", ["config", "scenario", "mapping", "sweep", "catalogue", "peaks", "window",
                                  "spectrum", "telemetry", "tracked", "snapshots", "table", "golden"])
def test_random_bytes(files, kind):
    @FUZZ
    @given(st.binary(max_size=300))
    def check(data):
        # a random table may happen to parse; it then matches itself (check) or makes a report
        allowed = {"table": (0, 2), "golden": (0, 1, 2)}.get(kind, (2,))
        assert _run_consumer(files, kind, data).exit_code in allowed

    check()


@pytest.mark.parametrize("text", ["{broken", "[1, 2]", '{"run_id": "x"}', "\udcff"])
def test_a_corrupt_sweep_result_is_named(files, text):
    out = files["dir"] / f"sweep_out{next(_counter)}"
    (out / "results").mkdir(parents=True)
    bad = out / "results" / "0123456789abcdef.json"
    bad.write_bytes(text.encode("utf-8", "surrogateescape"))
    r = invoke(["sweep", "status", files["sweep"], "--out", out], inputs=[bad, files["sweep"]], codes=(2,))
    assert str(bad) in r.stderr and "corrupt" in r.stderr


def test_snapshots_of_the_wrong_shape(files):
    bad = {"empty": dict(t=np.zeros(0), x=np.zeros((0, 3, 3)), triangles=np.zeros((0, 3), int)),
           "index": dict(t=np.zeros(2), x=np.zeros((2, 3, 3)), triangles=np.array([[0, 1, 9]])),
           "flat": dict(t=np.zeros(2), x=np.zeros((2, 3)), triangles=np.array([[0, 1, 2]])),
           "nan": dict(t=np.array([np.nan]), x=np.zeros((1, 3, 3)), triangles=np.array([[0, 1, 2]]))}
    for name, arrays in bad.items():
        path = files["dir"] / f"{next(_counter)}_{name}.npz"
        np.savez(path, **arrays)
        out = fresh(files["dir"], ".png")
        r = invoke(["figures", "mesh", path, "--out", out], inputs=[path], outputs=[out], codes=(2,))
        assert "give the RUN.snapshots.npz" in r.stderr, name


@pytest.mark.parametrize("kind, source", [("config", CONFIG), ("scenario", None), ("mapping", None),
                                          ("catalogue", None)])
@pytest.mark.parametrize("encoding, words", [("utf-16", "UTF-16"), ("latin-1", "not UTF-8")])
def test_other_encodings_are_named(files, kind, source, encoding, words):
    text = {"config": CONFIG.read_text(encoding="utf-8") + "\n# caf\u00e9\n", "scenario": SCENARIOS + "# caf\u00e9\n",
            "mapping": MAPPING + "# caf\u00e9\n", "catalogue": CATALOGUE + "# caf\u00e9\n"}[kind]
    r = _run_consumer(files, kind, text.encode(encoding))
    assert r.exit_code == 2 and words in r.stderr


def test_a_byte_order_mark_is_accepted(files):
    p = files["dir"] / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + CONFIG.read_bytes())
    assert invoke(["fmm", "modes", "--config", p, "--json"], inputs=[p]).exit_code == 0


def _peaks_doc(files):
    return json.loads(files["peaks"].read_text(encoding="utf-8"))


@pytest.mark.parametrize("edit, words", [
    (lambda d: d["peaks"], "JSON object, not list"),
    (lambda d: {k: v for k, v in d.items() if k != "peaks"}, "no 'peaks' key"),
    (lambda d: {**d, "peaks": [{**d["peaks"][0], "f_norm": "0.9"}]}, "f_norm: expected a finite number"),
    (lambda d: {**d, "spin_rate_hz": "fast"}, "spin_rate_hz"),
    (lambda d: {**d, "peaks": {"a": 1}}, "expected a list"),
])
def test_peaks_json_is_read_strictly(files, edit, words):
    p = files["dir"] / f"{next(_counter)}_peaks.json"
    p.write_text(json.dumps(edit(_peaks_doc(files))))
    out = fresh(files["dir"], "")
    r = invoke(["match", "--event", "deployment", "--telemetry", p, "--config", CONFIG, "--out-dir", out],
               inputs=[p], outputs=[out], codes=(2,))
    assert words in r.stderr
    r = invoke(["mpm", "match-fmm", p, "--config", CONFIG], inputs=[p], codes=(1, 2))


def _with_frame(src: Path, dest: Path, edit) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(src)
    frame = edit(table.to_pandas())
    pq.write_table(pa.Table.from_pandas(frame, schema=table.schema, preserve_index=False)
                   .replace_schema_metadata(table.schema.metadata), dest)
    return dest


def test_a_window_holding_nan_is_refused(files):
    def poke(frame):
        frame.loc[17, "wx"] = np.nan
        return frame

    bad = _with_frame(files["window"], files["dir"] / "nan_window.parquet", poke)
    out = fresh(files["dir"], ".parquet")
    r = invoke(["spectrum", bad, "--out", out], inputs=[bad], outputs=[out], codes=(2,))
    assert "non-finite" in r.stderr and "row 17" in r.stderr


@pytest.mark.parametrize("rows", [0, 1])
def test_events_detect_on_too_short_telemetry(files, tmp_path, rows):
    frame = pd.DataFrame({"t": np.arange(float(rows)), "wx": np.zeros(rows), "wy": np.zeros(rows),
                          "wz": np.full(rows, 0.26)})
    tel = tmp_path / "short.parquet"
    write_telemetry(frame, make_metadata(frame, source="flight", spacecraft="IKAROS", epoch_utc=None), tel)
    out = tmp_path / "ev.toml"
    r = invoke(["events", "detect", tel, "--out", out], inputs=[tel], outputs=[out], codes=(2,))
    assert f"{rows} row(s)" in r.stderr


@pytest.mark.parametrize("damage", ["truncate", "random"])
def test_a_corrupt_checkpoint_on_resume(files, damage):
    out = fresh(files["dir"], ".parquet")
    ckpt = out.with_suffix(".checkpoint.npz")
    data = os.urandom(2000) if damage == "random" else b"PK\x03\x04" + os.urandom(100)
    ckpt.write_bytes(data)
    r = invoke(["mpm", "run", CONFIG, "--scenarios", files["scenarios"], "--scenario", "blip", "--out", out,
                "--no-plume", "--no-progress", "--resume"], inputs=[ckpt], outputs=[out], codes=(2,))
    assert "checkpoint" in r.stderr and ckpt.read_bytes() == data


# ---- the error boundary itself --------------------------------------------------------------

def test_an_internal_error_is_exit_3_with_a_log_and_debug_prints_it(files, tmp_path, monkeypatch):
    from spinsail.sim import fmm

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(fmm, "modes", broken)
    monkeypatch.setenv(LOG_DIR_ENV, str(tmp_path))
    r = CliRunner().invoke(main, ["fmm", "modes", "--i2-i1", "0.5", "--nsc", "1", "--i1-ix", "5"])
    assert r.exit_code == EXIT_INTERNAL and len(r.stderr.strip().splitlines()) == 1
    (log,) = tmp_path.glob("spinsail-crash-*.log")
    assert str(log) in r.stderr and "ZeroDivisionError: a bug" in log.read_text() and "Traceback" in log.read_text()
    assert "Traceback" not in r.stderr
    r = CliRunner().invoke(main, ["--debug", "fmm", "modes", "--i2-i1", "0.5", "--nsc", "1", "--i1-ix", "5"])
    assert r.exit_code == EXIT_INTERNAL and "Traceback" in r.stderr


def test_ctrl_c_exits_130_and_leaves_no_file(files, monkeypatch):
    import pyarrow.parquet as pq

    real = pq.write_table

    def interrupted(table, where, *args, **kwargs):
        real(table, where, *args, **kwargs)  # the temporary is complete: Ctrl-C lands just before the rename
        raise KeyboardInterrupt

    monkeypatch.setattr(pq, "write_table", interrupted)
    out = fresh(files["dir"], ".parquet")
    r = invoke(["spectrum", files["window"], "--out", out], inputs=[files["window"]], outputs=[out], codes=(130,))
    assert "interrupted" in r.stderr


def test_ctrl_c_that_compiled_code_reports_as_a_system_error_exits_130(files, monkeypatch):
    import pyarrow.parquet as pq

    def interrupted_inside(*args, **kwargs):
        # What numba raises when SIGINT's KeyboardInterrupt is pending as a compiled call returns.
        raise SystemError("CPUDispatcher(<function _advance>) returned a result with an exception set") \
            from KeyboardInterrupt()

    monkeypatch.setattr(pq, "write_table", interrupted_inside)
    out = fresh(files["dir"], ".parquet")
    r = invoke(["spectrum", files["window"], "--out", out], inputs=[files["window"]], outputs=[out], codes=(130,))
    assert "interrupted" in r.stderr and "internal error" not in r.stderr


def test_exit_codes_are_in_the_help():
    r = CliRunner().invoke(main, ["--help"])
    for code in ("0", "1", "2", "3", "130"):
        assert f"  {code}  " in r.output


# ---- messages: a full disk, line endings, index time, stale temporaries ------------------------

def _disk_full(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")  # as pyarrow and file writes say it: no file name


@pytest.fixture
def full_disk(monkeypatch):
    """Every way a product is written (Parquet, text, PNG) fails as on a full disk."""
    import matplotlib.figure
    import pyarrow.parquet as pq

    monkeypatch.setattr(pq, "write_table", _disk_full)
    monkeypatch.setattr(Path, "write_text", _disk_full)
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", _disk_full)


def test_a_full_disk_names_the_file_being_written(files, full_disk):
    inputs = [files[k] for k in ("tel", "window", "spectrum", "peaks", "scenarios")] + [CONFIG]
    for args in _writers(files)[:-1]:  # report (the last) reads the products in its --out folder first
        folder = files["dir"] / f"full{next(_counter)}"
        folder.mkdir()
        out = folder / ("x.json" if args[0] == "peaks" else "x.png" if args[0] == "fmm" else "x.parquet")
        target = folder if args[-1] == "--out-dir" else out
        r = invoke([*args, target], inputs=inputs, outputs=[out], codes=(2,))
        assert "the disk is full" in r.stderr and str(folder) in r.stderr and "a file:" not in r.stderr, r.stderr
        assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_a_full_disk_in_mpm_run_is_not_glued_to_the_progress_bar(files, full_disk):
    out = fresh(files["dir"], ".parquet")
    r = CliRunner().invoke(main, ["mpm", "run", str(CONFIG), "--scenarios", str(files["scenarios"]),
                                  "--scenario", "blip", "--no-plume", "--out", str(out)])
    assert r.exit_code == 2, r.output
    last = r.stderr.rstrip("\n").split("\n")[-1]
    assert last.startswith("spinsail: error: ") and str(out.parent) in last and "the disk is full" in last, r.stderr


@pytest.mark.parametrize("ending", ["\r", "\r\n", "\n"])
@pytest.mark.parametrize("damaged", [False, True], ids=["clean", "blank-and-bad-row"])
def test_a_csv_of_any_line_ending_is_read(files, ending, damaged):
    raw = files["dir"] / f"endings{next(_counter)}.csv"
    lines = MAPPING_ROWS[:3] + ["", MAPPING_ROWS[3].replace("15.0", "x")] + MAPPING_ROWS[4:] if damaged \
        else MAPPING_ROWS  # a clean file goes through pyarrow's parser, a damaged one line by line
    raw.write_bytes(ending.join(lines).encode() + ending.encode())
    out = fresh(files["dir"], ".parquet")
    r = invoke(["ingest", raw, "--mapping", files["mapping"], "--out", out, "--json"], inputs=[raw])
    assert r.exit_code == 0, r.output
    quarantine = pd.read_parquet(out.with_name(out.stem + ".quarantine.parquet"))
    assert json.loads(r.stdout)["rows_kept"] == len(MAPPING_ROWS) - 1 - damaged
    # line 4 is blank, line 5 the bad row, as an editor numbers them
    assert quarantine["raw_row"].tolist() == ([5] if damaged else [])


MAPPING_ROWS = ["time,gx,gy,gz,thr"] + [f"{i},{0.01 * math.sin(i / 5):.6f},{0.01 * math.cos(i / 5):.6f},15.0,0"
                                        for i in range(20)]


@pytest.mark.parametrize("options, words", [
    (["--sample-period-s", "1e-300"], "--sample-period-s"),
    (["--sample-period-s", "2e6"], "--sample-period-s"),
    (["--sample-period-s", "1", "--start-s", "1e300"], "--start-s"),
    (["--sample-period-s", "1e-5", "--start-s", "1e9"], "start_s (--start-s) = 1e+09 s is too large"),
])
def test_index_time_out_of_its_range_is_refused_naming_it(files, options, words):
    out = fresh(files["dir"], ".parquet")
    r = invoke(["ingest", files["raw"], "--mapping", files["mapping"], "--time-format", "index", *options,
                "--out", out], inputs=[files["raw"]], outputs=[out], codes=(2,))
    assert words in r.stderr and "duplicate" not in r.stderr, r.stderr


@pytest.mark.parametrize("key, value, words", [
    ("period_s", 1e-300, "[time] period_s (--sample-period-s) = 1e-300 s is outside 1e-06 s <= period <= 1e+06 s"),
    ("start_s", 1e12, "[time] start_s (--start-s) = 1e+12 s is beyond +-1e+10 s"),
])
def test_index_time_keys_out_of_range_are_refused_naming_the_key(files, key, value, words):
    doc = tomllib.loads(MAPPING)
    doc["time"] = {"format": "index", "period_s": 1.0, key: value}
    doc["columns"].pop("t")
    p = files["dir"] / f"{next(_counter)}_index.toml"
    p.write_text(tomli_w.dumps(doc), encoding="utf-8")
    out = fresh(files["dir"], ".parquet")
    r = invoke(["ingest", files["raw"], "--mapping", p, "--out", out], inputs=[p, files["raw"]], outputs=[out],
               codes=(2,))
    assert str(p) in r.stderr and words in r.stderr, r.stderr


def test_stale_temporaries_of_a_product_go_with_its_next_write(files):
    import subprocess
    import sys

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    folder = files["dir"] / f"stale{next(_counter)}"
    folder.mkdir()
    png = folder / "sweep.png"
    killed = folder / f".sweep.png.{dead.pid}.abcd1234.tmp"  # left by kill -9 during figures
    old = folder / ".sweep.png.abcd1234.tmp"  # an older spinsail's name, without a pid
    live = folder / f".sweep.png.{os.getpid()}.abcd1234.tmp"  # a write still going on
    other = folder / f".other.png.{dead.pid}.abcd1234.tmp"  # another product's
    for p in (killed, old, live, other):
        p.write_bytes(b"partial")
    os.utime(old, (1e9, 1e9))
    invoke(["fmm", "sweep", "--points", 5, "--png", png, "--csv", folder / "sweep.csv"], inputs=[CONFIG])
    assert png.is_file()
    assert not killed.exists() and not old.exists()
    assert live.exists() and other.exists()


def test_a_bad_value_of_the_argument_checks_is_bad_input(files, monkeypatch):
    from spinsail.core.arguments import BadValue
    from spinsail.sim import fmm

    def refused(*args, **kwargs):  # as when a value of a user's file reaches a parameter dataclass
        raise BadValue("tolerance = 1.5: out of range; give a number 0 < x < 1")

    monkeypatch.setattr(fmm, "modes", refused)
    r = invoke(["fmm", "modes", "--i2-i1", "0.5", "--nsc", "1", "--i1-ix", "5"], codes=(2,))
    assert r.stderr.startswith("spinsail: error: tolerance = 1.5")
# ---- campaign files, files that are not regular or too large, nesting, long lists -----------

def _campaign_text(f) -> str:
    return f"""
[campaign]
name = "FUZZ"
craft = "{CONFIG}"
scenarios = "{f['scenarios'].name}"
citation = "fuzz notes"

[matching]
strategy = "nearest"
tolerance = 0.08
n_peaks = 3
model_tolerance = 0.02

[telemetry.raw]
raw = "{f['raw'].name}"
mapping = "{f['mapping'].name}"

[[event]]
name = "e1"
kind = "deployment"
telemetry = "raw"
time = 10.0
window_start_s = 1.0
window_duration_s = 40.0
axis = "wx"

[event.mpm]
scenario = "tiny"
window_start_s = 1.0
window_duration_s = 10.0
members = 2
perturbation_rate_rad_s = 1.0e-4
seed = 1

[[event.reference]]
source = "flight"
mode = "B0"
f_norm = 0.89

[fmm_table]
citation = "fuzz"
rows = [{{i2_over_i1 = "0.1", b0 = "0.9", b1 = "1.5", b2 = "2.0"}},
        {{i2_over_i1 = "0.2", b0 = "0.9", b1 = "1.5", b2 = "2.0"}}]

[preset.ci]
description = "smaller"
mpm = {{ members = 1 }}
"""


def _load_campaign_only(f, path):
    """`spinsail report`: reads the campaign strictly (with its preset), then stops at the products it lacks
    (exit 2 either way)."""
    return invoke(["report", path, "--preset", "ci", "--out", f["dir"] / "no_products"], inputs=[path], codes=(2,))


def test_every_campaign_key(files):
    d = files["dir"]
    text = _campaign_text(files)
    (d / "fuzz_campaign.toml").write_text(text, encoding="utf-8")
    assert "no such telemetry file" in _load_campaign_only(files, d / "fuzz_campaign.toml").stderr  # read, valid
    doc = tomllib.loads(text)
    for label, bad, must_fail in toml_mutations(doc):
        path = d / f"{next(_counter)}_campaign.toml"
        path.write_text(tomli_w.dumps(bad), encoding="utf-8")
        r = _load_campaign_only(files, path)
        if must_fail:  # refused for the campaign file itself, not for a missing product
            assert str(path) in r.stderr, f"campaign: {label} was accepted\n{r.stderr}"


def _special(d: Path) -> dict[str, tuple[Path, str]]:
    """A named pipe, a character device and a sparse file beyond every input limit, with what the error says."""
    fifo = d / "pipe.in"
    if not fifo.exists():
        os.mkfifo(fifo)
    sparse = d / "sparse.in"
    if not sparse.exists():
        with open(sparse, "wb") as fh:
            fh.truncate(5 * 2**30)  # 5 GiB, no blocks on disk
    return {"fifo": (fifo, "not a regular file (a named pipe)"),
            "device": (Path("/dev/zero"), "not a regular file (a character device)"),
            "sparse": (sparse, "beyond the limit")}


SIZE_LIMITED = ("config", "scenario", "mapping", "sweep", "catalogue", "peaks", "campaign")
STREAMED = ("window", "spectrum", "telemetry", "snapshots")


def _consumer_args(f, kind, path):
    if kind == "campaign":
        return ["validate", path, "--out", f["dir"] / f"out{next(_counter)}"], []
    args, outs = _consumers(f, path)[kind]
    if outs:
        out = fresh(f["dir"], "" if outs[0] == "/" else outs[0])
        return [*args, out], [out]
    return args, []


@pytest.mark.parametrize("special", ["fifo", "device", "sparse"])
@pytest.mark.parametrize("kind", SIZE_LIMITED + STREAMED)
def test_a_pipe_device_or_huge_sparse_file_is_refused_before_it_is_read(files, kind, special):
    path, words = _special(files["dir"])[special]
    if special == "sparse" and kind in STREAMED:
        pytest.skip("no size limit: streamed products are read only as far as their format needs")
    args, outputs = _consumer_args(files, kind, path)
    r = invoke(args, outputs=outputs, codes=(2,))
    assert str(path) in r.stderr and words in r.stderr, r.stderr


DEEP_TOML = {"array": "a = " + "[" * 2000 + "]" * 2000 + "\n",
             "inline table": "a = " + "{b = " * 40 + "1" + "}" * 40 + "\n",
             "headers": "[" + ".".join(["t"] * 100) + "]\nx = 1\n"}


@pytest.mark.parametrize("deep", sorted(DEEP_TOML))
@pytest.mark.parametrize("kind", ["config", "scenario", "mapping", "sweep", "catalogue", "campaign"])
def test_deeply_nested_toml_is_exit_2_naming_the_file(files, kind, deep):
    path = files["dir"] / f"{next(_counter)}_deep.toml"
    path.write_text(DEEP_TOML[deep], encoding="utf-8")
    args, outputs = _consumer_args(files, kind, path)
    r = invoke(args, inputs=[path], outputs=outputs, codes=(2,))
    assert str(path) in r.stderr and "levels deep" in r.stderr, r.stderr


@pytest.mark.parametrize("depth", [40, 100_000])
def test_deeply_nested_peaks_json_is_exit_2_naming_the_file(files, depth):
    path = files["dir"] / f"{next(_counter)}_deep.json"
    path.write_text('{"product": "peaks", "peaks": ' + "[" * depth + "]" * depth + "}", encoding="utf-8")
    args, outputs = _consumer_args(files, "peaks", path)
    r = invoke(args, inputs=[path], outputs=outputs, codes=(2,))
    assert str(path) in r.stderr and "levels deep" in r.stderr, r.stderr


def test_an_fmm_table_beyond_its_row_limit_is_refused_at_once(files):
    from spinsail.pipeline.campaign.campaign import MAX_FMM_ROWS

    d = files["dir"]
    rows = ",\n".join('{i2_over_i1 = "0.5", b0 = "0.9", b1 = "1.5", b2 = "2.0"}' for _ in range(MAX_FMM_ROWS + 1))
    text = _campaign_text(files).split("[fmm_table]")[0] + f'[fmm_table]\nrows = [{rows}]\n'
    path = d / f"{next(_counter)}_campaign.toml"
    path.write_text(text, encoding="utf-8")
    r = _load_campaign_only(files, path)
    assert str(path) in r.stderr and f"fmm_table.rows: {MAX_FMM_ROWS + 1} entries, beyond the limit" in r.stderr


def test_many_events_load_in_linear_time_and_beyond_the_limit_are_refused(files, monkeypatch):
    import time

    from spinsail.pipeline.analysis import events
    from spinsail.pipeline.campaign import campaign

    d = files["dir"]
    head = _campaign_text(files).split("[[event]]")[0]

    def campaign_of(n: int) -> Path:
        many = "".join(f'[[event]]\nname = "e{i}"\ntelemetry = "raw"\ntime = {i}.0\n' for i in range(n))
        out = d / f"{next(_counter)}_campaign.toml"
        out.write_text(head + many + '[preset.ci]\ndescription = "x"\n', encoding="utf-8")
        return out

    small, path = campaign_of(2_000), campaign_of(20_000)
    _load_campaign_only(files, small)  # the command's modules imported: not part of what is measured
    # Two sizes' work in one run, as this process's CPU time (other jobs on the machine do not count
    # in it), the best of two rounds each: reading 10 times the events costs about 10 times as much
    # when each event is checked once, and about 100 times when each is checked against the events
    # read before it (a duplicate search, a file read per event over a growing list).
    cpu = {}
    for _ in range(2):
        for p in (small, path):
            start = time.process_time()
            r = _load_campaign_only(files, p)
            cpu[p] = min(cpu.get(p, math.inf), time.process_time() - start)
            assert "no such telemetry file" in r.stderr, r.stderr  # the campaign itself was read
    assert cpu[path] < 30.0 * cpu[small], cpu
    catalogue = d / f"{next(_counter)}_events.toml"
    catalogue.write_text("".join(f'[[event]]\nname = "e{i}"\nt = {i}.0\n' for i in range(6)), encoding="utf-8")
    monkeypatch.setattr(events, "MAX_EVENTS", 5)  # a catalogue's limit
    monkeypatch.setattr(campaign, "MAX_EVENTS", 5)  # a campaign's, the same constant
    for p in (path, catalogue):
        r = invoke(["events", "list", p] if p == catalogue else ["report", p, "--out", d / "none"], inputs=[p],
                   codes=(2,))
        assert str(p) in r.stderr and "beyond the limit of 5" in r.stderr, r.stderr


# ---- names that become files and table cells, ranges, the key behind every campaign error ----------

BAD_NAMES = ["unfurl#2", "a|b", "a\nb", "a,b", "a/b", "..", "e.member01", "", "x" * 65, "caf\u00e9", "2nd",
             "NA", "nan", "True", "-x", "a b"]


def _dotted(path) -> str:
    """``event[0].reference[0].f_norm`` for the path ('event', 0, 'reference', 0, 'f_norm')."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _campaign_doc(f) -> dict:
    doc = tomllib.loads(_campaign_text(f))
    doc["event"][0]["expected_line"] = [{"name": "twist", "f_norm": 1.14}]
    return doc


def _renamed(doc: dict, where: str, name: str) -> tuple[dict, str]:
    """The campaign with the name at ``where`` replaced by ``name``; the dotted key that must be named."""
    doc = copy.deepcopy(doc)
    if where == "telemetry":
        doc["telemetry"] = {name: doc["telemetry"]["raw"]}
        doc["event"][0]["telemetry"] = name
        return doc, f"telemetry: key {name!r}"
    if where == "preset":
        doc["preset"] = {name: doc["preset"]["ci"]}
        return doc, f"preset: key {name!r}"
    path = {"event": ("event", 0, "name"), "table": ("event", 0, "table"),
            "expected line": ("event", 0, "expected_line", 0, "name")}[where]
    return mutated(doc, path, name), _dotted(path)


@pytest.mark.parametrize("name", BAD_NAMES, ids=repr)
@pytest.mark.parametrize("where", ["event", "table", "expected line", "telemetry", "preset"])
def test_a_campaign_name_outside_the_alphabet_is_refused_naming_file_and_key(files, where, name):
    doc, key = _renamed(_campaign_doc(files), where, name)
    path = files["dir"] / f"{next(_counter)}_campaign.toml"
    path.write_text(tomli_w.dumps(doc), encoding="utf-8")
    r = invoke(["report", path, "--out", files["dir"] / "no_products"], inputs=[path], codes=(2,))
    assert f"{path}: {key}: " in r.stderr and "give a name of letters" in r.stderr, r.stderr


@pytest.mark.parametrize("where", ["event", "table", "expected line", "telemetry", "preset"])
def test_any_text_as_a_campaign_name_is_taken_exactly_when_the_rule_takes_it(files, where):
    from spinsail.core import arguments
    from spinsail.core.errors import InputError
    from spinsail.pipeline.campaign.campaign import load_campaign_variants

    doc = _campaign_doc(files)

    @FUZZ
    @given(name=st.text(max_size=70) | NAMES)
    def check(name):
        bad, key = _renamed(doc, where, name)
        path = files["dir"] / f"{next(_counter)}_campaign.toml"
        path.write_text(tomli_w.dumps(bad), encoding="utf-8")
        problem = arguments.name_problem(name)
        if where == "expected line" and name in ("B0", "B1", "B2", "unmatched"):
            problem = "taken by an FMM mode or the unmatched peaks"
        try:
            load_campaign_variants(path)
        except InputError as exc:
            assert problem is not None and f"{path}: {key}: " in str(exc), (name, str(exc))
        else:
            assert problem is None, name

    check()


def _name_commands(f, name: str) -> dict[str, tuple[list, list]]:
    """(arguments, outputs) of every command that takes a name on its command line or from its files."""
    d = f["dir"]
    catalogue = d / f"{next(_counter)}_events.toml"
    catalogue.write_text(tomli_w.dumps({"event": [{**tomllib.loads(CATALOGUE)["event"][0], "name": name}]}),
                         encoding="utf-8")
    sweep = d / f"{next(_counter)}_sweep.toml"
    doc = tomllib.loads(f["sweep"].read_text(encoding="utf-8"))
    doc["sweep"]["name"] = name
    sweep.write_text(tomli_w.dumps(doc), encoding="utf-8")
    out = fresh(d, "")
    return {
        "match --event": (["match", "--event", name, "--telemetry", f["peaks"], "--config", CONFIG, "--out-dir", out],
                          [out]),
        "figures event --name": (["figures", "event", "--name", name, "--telemetry", f["tel"], "--spectrum",
                                  f["spectrum"], "--config", CONFIG, "--out-dir", out], [out]),
        "event catalogue": (["events", "list", catalogue], []),
        "sweep name": (["sweep", "status", sweep], []),
    }


@pytest.mark.parametrize("command, name", [
    *[(command, name) for command in ("match --event", "figures event --name") for name in BAD_NAMES],
    *[(command, name) for command in ("event catalogue", "sweep name") for name in BAD_NAMES]])
def test_a_name_outside_the_alphabet_is_refused_by_every_command(files, command, name):
    args, outputs = _name_commands(files, name)[command]
    r = invoke(args, outputs=outputs, codes=(0, 2))
    assert r.exit_code == 2 and "name" in r.stderr, r.output


NAMES = st.from_regex(r"[A-Za-z][A-Za-z0-9_-]{0,63}", fullmatch=True)


def _table_writers():
    """(writer, reader, columns, has Markdown) of every CSV table that holds event and mode names."""
    from spinsail.core.schemas import MATCH_COLUMNS
    from spinsail.pipeline.campaign.ensemble_table import ENSEMBLE_COLUMNS, EnsembleSpec, read_ensemble, write_ensemble
    from spinsail.pipeline.compare import tables, verdict

    return {
        "comparison": (lambda frame, stem: tables.write_table(frame, stem, "caption")[0],
                       lambda path: tables.read_table(path)[0], MATCH_COLUMNS, True),
        "verdict": (lambda frame, stem: verdict.write_verdict(frame, stem, "caption")[0],
                    lambda path: verdict.read_verdict(path)[0], verdict.VERDICT_COLUMNS, True),
        "ensemble": (lambda frame, stem: write_ensemble(frame, stem.with_suffix(".csv"), EnsembleSpec(2, 1e-4)),
                     read_ensemble, ENSEMBLE_COLUMNS, False),
    }


@pytest.mark.parametrize("writer", ["comparison", "verdict", "ensemble"])
def test_every_name_of_the_alphabet_reads_back_from_every_table_writer(tmp_path, writer):
    """A name the rule takes is one cell of the table's CSV and Markdown, and reads back as itself."""
    from spinsail.core import arguments

    write, read, columns, markdown = _table_writers()[writer]

    @FUZZ
    @given(event=NAMES, line=NAMES)
    def check(event, line):
        if arguments.name_problem(event) or arguments.name_problem(line):
            return  # a word the rule refuses (nan, true, ...): refused where names enter (the tests above)
        row = {c: (None if c.endswith("_verdict") else 1.0) for c in columns}
        row |= {"event": event, "mode": line, "source": "expected", "telemetry_source": "flight", "rank": 1}
        csv_path = write(pd.DataFrame([row]), tmp_path / f"{writer}_{event}")
        frame = read(csv_path)
        assert frame["event"].tolist() == [event] and frame["mode"].tolist() == [line]
        if markdown:
            rows = csv_path.with_suffix(".md").read_text(encoding="utf-8").splitlines()[2:]
            assert len(rows) == 3 and all(r.count("|") == len(columns) + 1 for r in rows)

    check()


# (path of the key in the fuzz campaign, bad value): each refused when the campaign is read
OUT_OF_RANGE = [
    (("event", 0, "reference", 0, "f_norm"), 1e-300),
    (("event", 0, "reference", 0, "f_norm"), 5000.0),
    (("event", 0, "reference", 0, "f_hz"), 1e-300),
    (("event", 0, "reference", 0, "f_hz"), 1e5),
    (("event", 0, "reference", 0, "rank"), 10**9),
    (("event", 0, "expected_line", 0, "f_norm"), 1e-300),
    (("event", 0, "mpm", "perturbation_rate_rad_s"), 100.0),
    (("event", 0, "window_start_s"), 1e13),
    (("event", 0, "window_duration_s"), 1e13),
    (("event", 0, "time"), -1e13),
    (("fmm_table", "rows", 0, "b0"), "1e-300"),
    (("fmm_table", "rows", 0, "b1"), "nan"),
    (("fmm_table", "rows", 0, "b2"), "-2.0"),
    (("fmm_table", "rows", 1, "i2_over_i1"), "inf"),
    (("fmm_table", "rows", 1, "i2_over_i1"), "1.5"),
]


@pytest.mark.parametrize("path, value", OUT_OF_RANGE, ids=[f"{_dotted(p)}={v!r}" for p, v in OUT_OF_RANGE])
def test_a_campaign_number_outside_its_physical_range_is_refused_naming_the_key(files, path, value):
    doc = mutated(_campaign_doc(files), path, value)
    campaign = files["dir"] / f"{next(_counter)}_campaign.toml"
    campaign.write_text(tomli_w.dumps(doc), encoding="utf-8")
    r = _load_campaign_only(files, campaign)
    assert f"{campaign}: {_dotted(path)}:" in r.stderr, r.stderr


@pytest.mark.parametrize("key", ["name", "citation"])
@pytest.mark.parametrize("text", ["two\nlines", "a\ttab"], ids=repr)
def test_campaign_text_of_more_than_one_line_is_refused(files, key, text):
    doc = mutated(_campaign_doc(files), ("campaign", key), text)
    campaign = files["dir"] / f"{next(_counter)}_campaign.toml"
    campaign.write_text(tomli_w.dumps(doc), encoding="utf-8")
    assert f"{campaign}: campaign.{key}: " in _load_campaign_only(files, campaign).stderr


GAPPY_ROWS = [r for r in MAPPING_ROWS[:1] + [f"{i},0.001,0.001,15.0,0" for i in range(60)] if not r.startswith("3")]


def _with_preset_event(doc, **mpm):
    doc = copy.deepcopy(doc)
    doc["preset"]["ci"]["event"] = {"e1": {"mpm": mpm}}
    return doc


# (edit of the campaign, the key that the one-line error must name after the campaign file); each
# refused by validate before anything runs
REFUSED_UP_FRONT = {
    "a preset's MPM window beyond the run": (
        lambda d: _with_preset_event(d, window_start_s=5.0, window_duration_s=100.0),
        "preset.ci.event.e1.mpm.window_start_s, preset.ci.event.e1.mpm.window_duration_s"),
    "the event's MPM window beyond the run": (
        lambda d: mutated(d, ("event", 0, "mpm", "window_duration_s"), 50.0),
        "event[0].mpm.window_start_s, event[0].mpm.window_duration_s"),
    "an MPM window of 1e-300 s": (
        lambda d: mutated(d, ("event", 0, "mpm", "window_duration_s"), 1e-300), "event[0].mpm.window_duration_s: "),
    "a preset's override that leaves the run too short for its window": (
        lambda d: mutated(d, ("preset", "ci", "mpm"), {"overrides": {"duration_s": 6.0}}),
        "event[0].mpm.window_start_s"),
    "a preset's bad override": (
        lambda d: mutated(d, ("preset", "ci", "mpm"), {"overrides": {"resolution": 3}}),
        "preset.ci.mpm.overrides.resolution: must be an even integer"),
    "a preset's bad override of one event": (
        lambda d: _with_preset_event(d, overrides={"damping_ratio": -0.1}),
        "preset.ci.event.e1.mpm.overrides.damping_ratio: must be >= 0"),
    "a preset's override beyond the memory limit": (
        lambda d: mutated(d, ("preset", "ci", "mpm"), {"overrides": {"resolution": 10000}}),
        "preset.ci.mpm.overrides.resolution: MPM run of event 'e1': "),
    "the event's bad override": (
        lambda d: mutated(d, ("event", 0, "mpm", "overrides"), {"sample_rate_hz": 1e3}),
        "event[0].mpm.overrides.sample_rate_hz"),
    "an override that makes the scenario's own span too short": (
        lambda d: mutated(d, ("event", 0, "mpm", "overrides"), {"sample_rate_hz": 0.1}),
        "event[0].mpm.overrides: with these overrides"),
    "the telemetry window beyond the data": (
        lambda d: mutated(d, ("event", 0, "window_duration_s"), 500.0),
        "event[0].window_start_s, event[0].window_duration_s"),
    "a telemetry window of 1e-300 s": (
        lambda d: mutated(d, ("event", 0, "window_duration_s"), 1e-300), "event[0].window_duration_s: "),
    "a telemetry window of too few samples": (
        lambda d: mutated(d, ("event", 0, "window_duration_s"), 5.0), "event[0].window_start_s"),
    "a gap beyond max_gap_s": (
        lambda d: mutated(mutated(d, ("event", 0, "max_gap_s"), 2.0), ("telemetry", "raw", "raw"), "gappy.csv"),
        "event[0].max_gap_s"),
    "too much filled for max_missing": (
        lambda d: mutated(mutated(mutated(d, ("event", 0, "max_missing"), 1e-300), ("event", 0, "max_gap_s"),
                                  100.0), ("telemetry", "raw", "raw"), "gappy.csv"),
        "event[0].max_missing"),
    "a UTC time in telemetry without an epoch": (
        lambda d: mutated(d, ("event", 0, "time"), "2010-06-09T06:00:10Z"), "event[0].time: "),
    "no detected event of its kind": (lambda d: mutated(d, ("event", 0, "time"), "detect"), "event[0].time: "),
}


@pytest.mark.parametrize("case", sorted(REFUSED_UP_FRONT))
def test_every_campaign_error_names_the_campaign_file_and_its_key(files, case):
    edit, key = REFUSED_UP_FRONT[case]
    (files["dir"] / "gappy.csv").write_text("\n".join(GAPPY_ROWS) + "\n", encoding="utf-8")
    campaign = files["dir"] / f"{next(_counter)}_campaign.toml"
    campaign.write_text(tomli_w.dumps(edit(_campaign_doc(files))), encoding="utf-8")
    out = fresh(files["dir"], "")
    r = invoke(["validate", campaign, "--out", out, "--no-progress"], inputs=[campaign, files["raw"]], outputs=[out],
               codes=(2,))
    assert r.stderr.startswith(f"spinsail: error: {campaign}: ") and key in r.stderr, r.stderr


def test_published_fmm_rows_no_stable_fmm_fits_are_refused_naming_the_key(files, monkeypatch):
    from spinsail.sim import fmm

    monkeypatch.setattr(fmm, "_table_modes", lambda *args: None)  # every configuration unstable
    campaign = files["dir"] / f"{next(_counter)}_campaign.toml"
    campaign.write_text(_campaign_text(files), encoding="utf-8")
    out = fresh(files["dir"], "")
    r = invoke(["validate", campaign, "--out", out, "--no-progress"], inputs=[campaign], outputs=[out], codes=(2,))
    assert r.stderr.startswith(f"spinsail: error: {campaign}: fmm_table.rows: no stable FMM"), r.stderr


# ---- leftovers: output folders, scheduler addresses, JSON, a failed task on a worker, many events ----

@pytest.mark.parametrize("command", ["validate", "report", "validate --dry-run", "sweep run"])
@pytest.mark.parametrize("under", [False, True], ids=["a file", "under a file"])
def test_an_out_that_is_a_file_is_named_as_given(files, command, under):
    blocker = files["dir"] / "out_is_a_file"
    blocker.write_text("not a folder", encoding="utf-8")
    out = blocker / "sub" if under else blocker
    if command == "sweep run":
        campaign = files["sweep"]
    else:
        campaign = files["dir"] / "named_out_campaign.toml"
        campaign.write_text(_campaign_text(files), encoding="utf-8")
    args = [*command.split(), campaign, "--out", out]
    r = invoke(args, inputs=[campaign, blocker], codes=(2,))
    assert r.stderr.startswith(f"spinsail: error: --out {out}: ") and "not a folder" in r.stderr, r.stderr
    assert "stamp" not in r.stderr


def _telemetry_campaign(f) -> Path:
    """A campaign of one event on the canonical telemetry of the fixture, no MPM run: cheap to run."""
    path = f["dir"] / "tel_campaign.toml"
    path.write_text(f'[campaign]\nname = "TEL"\ncraft = "{CONFIG}"\n[telemetry.tel]\ncanonical = "{f["tel"].name}"\n'
                    '[[event]]\nname = "e1"\ntelemetry = "tel"\ntime = 0.0\nwindow_start_s = 200.0\n'
                    'window_duration_s = 3000.0\nmodal = false\n', encoding="utf-8")
    return path


@pytest.mark.parametrize("command", ["validate", "sweep run"])
@pytest.mark.parametrize("address", ["tcp://127.0.0.1:9", "nonsense:://"])
def test_a_scheduler_that_does_not_answer_names_the_option(files, monkeypatch, command, address):
    from spinsail.pipeline.orchestration import cluster

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1.0)
    target = _telemetry_campaign(files) if command == "validate" else files["sweep"]
    extra = ["--out", fresh(files["dir"], "")] if command == "validate" else ["--out", fresh(files["dir"], "")]
    r = invoke([*command.split(), target, "--scheduler", address, *extra], inputs=[target], codes=(2,))
    assert r.stderr.startswith(f"spinsail: error: --scheduler {address}: ") and "(no file named)" not in r.stderr, \
        r.stderr


def _strict_json(text: str):
    def refuse(word):
        raise AssertionError(f"{word} is not JSON")
    return json.loads(text, parse_constant=refuse)


def _json_commands(f) -> dict[str, list]:
    """Every command with --json, on inputs where some values are missing (a mode without a peak: NaN)."""
    peaks = f["dir"] / "peaks_without_b2.json"
    doc = json.loads(f["peaks"].read_text(encoding="utf-8"))
    doc["peaks"] = doc["peaks"][:1]
    peaks.write_text(json.dumps(doc), encoding="utf-8")
    return {
        "mpm match-fmm": ["mpm", "match-fmm", peaks, "--config", CONFIG, "--modes", "B0,B1,B2"],
        "peaks": ["peaks", f["spectrum"]],
        "spectrum": ["spectrum", f["window"]],
        "window": ["window", f["tel"], "--start-s", 200, "--duration-s", 3000],
        "events list": ["events", "list", f["catalogue"]],
        "events detect": ["events", "detect", f["tel"], "--half-window-s", 100],
        "fmm modes": ["fmm", "modes", "--config", CONFIG],
        "fmm invert": ["fmm", "invert", "--b0", 0.89, "--b0-sigma", 0.01, "--config", CONFIG],
        "match": ["match", "--event", "e1", "--telemetry", peaks, "--config", CONFIG, "--out-dir",
                  fresh(f["dir"], "")],
        "mpm firing": ["mpm", "firing", CONFIG, "--scenarios", f["scenarios"], "--scenario", "blip", "--no-plume"],
        "ingest": ["ingest", f["raw"], "--mapping", f["mapping"], "--out", fresh(f["dir"], ".parquet")],
        "validate --dry-run": ["validate", _telemetry_campaign(f), "--dry-run", "--out", fresh(f["dir"], "")],
        "sweep status": ["sweep", "status", f["sweep"]],
    }


JSON_COMMANDS = ["mpm match-fmm", "peaks", "spectrum", "window", "events list", "events detect", "fmm modes",
                 "fmm invert", "match", "mpm firing", "ingest", "validate --dry-run", "sweep status"]


@pytest.mark.parametrize("command", JSON_COMMANDS)
def test_every_json_output_is_standard_json(files, command):
    args = _json_commands(files)[command]
    r = invoke([*args, "--json"], codes=(0, 1))
    _strict_json(r.stdout)


def test_the_json_printer_writes_null_for_a_missing_value():
    import numpy as np_

    from spinsail.pipeline.cli.params import json_text

    doc = _strict_json(json_text({"a": math.nan, "b": [math.inf, np_.float64("nan"), np_.int64(3)], "c": Path("x")}))
    assert doc == {"a": None, "b": [None, None, 3], "c": "x"}


def test_no_command_prints_json_but_through_the_one_printer():
    import ast

    for module in sorted((ROOT / "pipeline" / "cli").glob("*.py")):
        if module.name == "params.py":
            continue
        tree = ast.parse(module.read_text(encoding="utf-8"))
        calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)
                 and n.func.attr in ("dumps", "to_json")]
        assert not calls, f"{module.name}:{calls[0].lineno} prints JSON of its own; use params.echo_json"


def test_parquet_metadata_is_standard_json(tmp_path):
    import pyarrow.parquet as pq

    from spinsail.core import products

    frame = pd.DataFrame({"x": [1.0]})
    path = products.write_parquet(frame, {"product": "test", "spin_rate_hz": math.nan}, tmp_path / "m.parquet",
                                  {"x": (None, "1")})
    meta = _strict_json(pq.read_schema(path).metadata[products.METADATA_KEY])
    assert meta["spin_rate_hz"] is None


def test_a_failed_task_on_a_local_worker_is_not_logged_by_the_worker(capfd):
    from spinsail.pipeline.orchestration.cluster import dask_client

    with dask_client(workers=1) as client:
        with pytest.raises(FileNotFoundError):  # a task that fails as bad input does: its exception comes back
            client.submit(os.stat, "/no/such/spinsail/file", pure=False).result()
    err = capfd.readouterr().err
    assert "Compute Failed" not in err and "Traceback" not in err, err


def test_checking_many_events_reads_their_telemetry_once_and_looks_at_each_file_once(files, monkeypatch):
    from spinsail.core import atomic
    from spinsail.pipeline.validation import validate

    n = 40
    path = files["dir"] / f"{next(_counter)}_campaign.toml"
    path.write_text(_telemetry_campaign(files).read_text(encoding="utf-8").split("[[event]]")[0] + "".join(
        f'[[event]]\nname = "e{i}"\ntelemetry = "tel"\ntime = {10 * i}.0\nwindow_start_s = 200.0\n'
        'window_duration_s = 3000.0\nmodal = false\n' for i in range(n)), encoding="utf-8")
    reads, looks = [], []
    real_read, real_key = validate.read_telemetry, atomic._file_key
    monkeypatch.setattr(validate, "read_telemetry", lambda *a, **k: reads.append(a) or real_read(*a, **k))
    monkeypatch.setattr(atomic, "_file_key", lambda p: looks.append(p) or real_key(p))
    plan = validate.plan_campaign(path, fresh(files["dir"], ""))
    outputs = [p for d in plan.decisions for p in d.stage.outputs]
    assert len(reads) == 1  # one telemetry source, however many events it has
    # each input and each product (and its stamp) once, not every product against every input
    assert len(looks) <= len(validate.campaign_inputs(plan.campaign)) + 2 * len(outputs), (len(looks), len(outputs))


def test_planning_a_campaign_grows_linearly_with_its_events(files):
    """The plan of 800 events costs about 20 times that of 40 (CPU time of this process), not 400 times:
    the report reads the products of every event, and a stage's check of which of its inputs are made
    again once looked through every earlier stage's outputs for each of them."""
    import time

    from spinsail.pipeline.validation import validate

    head = _telemetry_campaign(files).read_text(encoding="utf-8").split("[[event]]")[0]
    cpu = {}
    for n in (40, 800):
        path = files["dir"] / f"{next(_counter)}_campaign.toml"
        path.write_text(head + "".join(f'[[event]]\nname = "e{i}"\ntelemetry = "tel"\ntime = {i / 10}\n'
                                       'window_start_s = 200.0\nwindow_duration_s = 3000.0\nmodal = false\n'
                                       for i in range(n)), encoding="utf-8")
        start = time.process_time()
        validate.plan_campaign(path, fresh(files["dir"], ""))
        cpu[n] = time.process_time() - start
    assert cpu[800] < 30 * cpu[40], cpu


def test_the_report_reads_the_metadata_of_each_telemetry_once(files, monkeypatch):
    from spinsail.core.errors import InputError
    from spinsail.pipeline.validation import validate

    path = files["dir"] / f"{next(_counter)}_campaign.toml"
    path.write_text(_telemetry_campaign(files).read_text(encoding="utf-8").split("[[event]]")[0] + "".join(
        f'[[event]]\nname = "e{i}"\ntelemetry = "tel"\ntime = {i}.0\n' for i in range(40)), encoding="utf-8")
    from spinsail.pipeline.campaign import catalog

    reads = []
    real = validate.read_metadata
    for module in (validate, catalog):  # the report's own reading, and the catalogue's for an event's files
        monkeypatch.setattr(module, "read_metadata", lambda p: reads.append(p) or real(p))
    with pytest.raises(InputError, match="missing; run spinsail validate"):  # nothing made yet
        validate.collect_products(path, fresh(files["dir"], ""))
    assert len(reads) == 1  # one telemetry source, however many events name it
