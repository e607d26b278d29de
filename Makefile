# spinsail: `make test` sets up .venv and runs the tests; `make validate` runs
# the pipeline on the bundled data and writes outputs/.
SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
SPINSAIL := $(VENV)/bin/spinsail
STAMP := $(VENV)/.installed-stamp
# PRESET=full (default): the validation as documented, into outputs/. PRESET=ci: a coarser
# MPM mesh and shorter MPM spans, into outputs/ci/, so that CI finishes in minutes. The presets
# are the campaign's ([preset.*] in data/ikaros/campaign.toml); each has its own golden tables in
# outputs/golden/<preset>/, which `make check` compares against.
PRESET ?= full
ifeq ($(PRESET),ci)
OUT := outputs/ci
else ifeq ($(PRESET),full)
OUT := outputs
else
$(error PRESET=$(PRESET): use full or ci)
endif
GOLDEN := outputs/golden/$(PRESET)
# FPENV=alt: the same run in a floating-point environment that rounds differently from this
# machine's native one, into its own folder (outputs/alt, outputs/ci-alt: its own stamps and numba cache): numba
# compiled for a generic CPU, OpenBLAS's Haswell (AVX2) kernels instead of the AVX-512 ones, and
# numpy's AVX-512 loops off. The regression gate must hold in both (docs/validation.md).
FPENV ?= native
ALT_OUT := $(if $(filter ci,$(PRESET)),outputs/ci-alt,outputs/alt)
ALT_ENV = NUMBA_CPU_NAME=generic OPENBLAS_CORETYPE=Haswell NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL AVX512_SPR" \
	NUMBA_CACHE_DIR=$(abspath $(ALT_OUT))/.numba-cache
ifeq ($(FPENV),alt)
ENV := $(ALT_ENV)
OUT := $(ALT_OUT)
else ifeq ($(FPENV),native)
ENV :=
else
$(error FPENV=$(FPENV): use native or alt)
endif
CAMPAIGN := data/ikaros/campaign.toml
# A progress bar for people; plain lines in CI logs.
MPM_PROGRESS := $(if $(CI),--no-progress,)
CONFIG := sim/configs/ikaros.toml
SCENARIOS := sim/configs/mpm_scenarios.toml
MPM_SOURCES := $(wildcard sim/mpm/*.py) sim/config.py $(CONFIG) $(SCENARIOS)

# Keep every intermediate file (windows, spectra): they are products a user may want to read.
.SECONDARY:

.PHONY: all venv test wheel-test validate tables check golden scatter data clean bench bench-cli bench-ensemble bench-ingest bench-plume bench-spectrum bench-mpm bench-mesh bench-track bench-implicit-probe mpm-check mpm-validate

all: test

# The venv is (re)installed when pyproject.toml changes. The package's root moved from spinsail/
# to src/spinsail/ (docs/decisions.md); a spinsail/ folder left holding only __pycache__ would be
# imported, as an empty namespace package, by any python started here, so it is removed.
$(STAMP): pyproject.toml
	@if [ -d spinsail ] && [ -z "$$(find spinsail -type f ! -path '*/__pycache__/*' -print -quit)" ]; then \
		echo "removing spinsail/ (only __pycache__ left since the move to src/spinsail/)"; rm -rf spinsail; fi
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $@

venv: $(STAMP)

# TEST_WORKERS: processes pytest-xdist spreads the test files over (0: all in this process).
TEST_WORKERS ?= 2
test: $(STAMP)
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile

# Builds the wheel, installs it with its dependencies (from the package index) into a new venv
# outside the repository, writes the bundled example there and validates it without MPM runs
# (tests/test_wheel.py). `make test` skips it: it needs the index and a few minutes.
wheel-test: $(STAMP)
	SPINSAIL_WHEEL_TEST=1 $(PY) -m pytest tests/test_wheel.py

# ---- validate: the bundled IKAROS campaign, raw files -> outputs/ -------------------------
# spinsail validate runs every stage of every event (ingest, events, window, spectrum, peaks,
# MPM runs, match, tables, figures, report) and reruns only what is stale: each product has a
# stamp of its inputs, parameters and code beside it. Telemetry: SURROGATE, not flight data.
validate: $(STAMP)
	$(ENV) $(SPINSAIL) validate $(CAMPAIGN) --preset $(PRESET) --out $(OUT) $(MPM_PROGRESS)

tables: validate

# Regenerates the bundled surrogate files byte for byte (they are committed; validate does not rebuild them).
data: $(STAMP)
	$(PY) -m spinsail.sim.surrogate --out data/ikaros

# The golden tables: `make check` regenerates the tables and compares them row by (event, source,
# mode) within the tolerances of $(GOLDEN)/tolerances.csv (three sigma of the MPM ensemble, the
# telemetry's f_unc_hz); `make golden` accepts the current ones and derives those tolerances
# (review the diff!).
check: validate
	$(SPINSAIL) check --tables $(OUT)/tables --golden $(GOLDEN)

# make golden runs the campaign natively and in the alt environment; every value that differs
# between the two gets a tolerance of at least 3 times its difference. FPENV=native only.
golden: validate
	$(MAKE) validate FPENV=alt PRESET=$(PRESET)
	$(SPINSAIL) check --tables $(OUT)/tables --golden $(GOLDEN) --accept --scatter $(ALT_OUT)/tables \
		--environment 'native against FPENV=alt: $(ALT_ENV)'

# The measured differences between the two environments beside their tolerances (docs/validation.md).
scatter: validate
	$(MAKE) validate FPENV=alt PRESET=$(PRESET)
	$(SPINSAIL) check --tables $(OUT)/tables --golden $(GOLDEN) --scatter $(ALT_OUT)/tables

# ---- benchmarks (never part of the tests) -------------------------------------
# Each bench's output goes through benchmarks/record.py, which appends its BENCH lines with the
# date, the commit and the machine to docs/performance.md: timings are data, kept with their
# conditions. `make bench` runs them all (the MPM and sweep benches take many minutes).
RECORD = set -o pipefail; $(PY) -u benchmarks/$(subst -,_,$@).py | $(PY) benchmarks/record.py --bench $@

bench: bench-cli bench-ingest bench-plume bench-spectrum bench-mpm bench-mesh bench-sweep bench-ensemble bench-track

bench-ingest: $(STAMP)
	$(RECORD)

# `spinsail --help` in a new process, the wall time of several runs (what TAB completion costs).
bench-cli: $(STAMP)
	$(RECORD)

bench-plume: $(STAMP)
	$(RECORD)

bench-spectrum: $(STAMP)
	$(RECORD)

# BENCH_MPM_OPTS=--skip-full-run: without the 4000 s real-stiffness run (its projection stays).
bench-mpm: $(STAMP)
	set -o pipefail; $(PY) -u benchmarks/bench_mpm.py $(BENCH_MPM_OPTS) | $(PY) benchmarks/record.py --bench $@

# Mode tracking through a year of 1 Hz telemetry (3e7 rows) on a two-worker dask cluster: windows per
# second, peak memory, the programmed B1 step and the false alarms (benchmarks/bench_track.py; several
# minutes). BENCH_TRACK_OPTS=--quick: a month.
bench-track: $(STAMP)
	set -o pipefail; $(PY) -u benchmarks/bench_track.py $(BENCH_TRACK_OPTS) | $(PY) benchmarks/record.py --bench $@

# The hub grading of the MPM mesh against the uniform grid (benchmarks/bench_mesh.py, docs/validation.md):
# largest tangent frequency, spring critical steps, band fill and the linear modes; a few minutes.
bench-mesh: $(STAMP)
	$(RECORD)

# The implicit-integrator probe (benchmarks/probe_implicit.py, docs/decisions.md): what TR-BDF2 meets on the
# MPM (sparse LU costs at the real stiffness, a short run against RK-Gill); a few minutes.
bench-implicit-probe: $(STAMP)
	set -o pipefail; $(PY) -u benchmarks/probe_implicit.py | $(PY) benchmarks/record.py --bench $@

# The full preset's MPM ensemble of the reorientation on 2 workers against one run (an hour on
# two idle cores); BENCH_ENSEMBLE_OPTS="--preset ci" for a quick one.
bench-ensemble: $(STAMP)
	set -o pipefail; $(PY) -u benchmarks/bench_ensemble.py $(BENCH_ENSEMBLE_OPTS) | $(PY) benchmarks/record.py --bench $@

# ---- sweeps: MPM parameter sweeps on dask.distributed -------------------------
# sweep-example: six tether lengths, a few minutes on two cores; restartable (runs only
# what has no result yet). bench-sweep: N runs on 1 worker and on 2, and the ratio.
# bench-sweep-linear: 1000 points of the linear MPM (no time stepping) through `spinsail sweep`.
.PHONY: sweep-example bench-sweep bench-sweep-linear
sweep-example: $(STAMP)
	$(SPINSAIL) sweep data/sweeps/tether_length.toml
	$(SPINSAIL) sweep plot data/sweeps/tether_length.toml --figure $(OUT)/figures/sweep_tether_length.png

bench-sweep: $(STAMP)
	$(RECORD)

bench-sweep-linear: $(STAMP)
	$(RECORD)

# ---- MPM: long runs, never part of the tests ----------------------------------
MPM_RUNS := $(OUT)/mpm
# Physical checks, including the stiffness convergence sweep and the continuous-membrane runs
# against the prestressed FMM (docs/mpm-continuous-membrane.md); about 10 minutes.
mpm-check: $(STAMP)
	$(SPINSAIL) mpm check --convergence

# The same deployment on a finer mesh (resolution 20: 1764 particles), for the refinement check.
$(MPM_RUNS)/deployment_fine.parquet: $(MPM_SOURCES) $(STAMP)
	$(SPINSAIL) mpm run $(CONFIG) --scenario deployment --resolution 20 $(MPM_PROGRESS) --out $@

# Deployment B0 against the FMM's and against the finer mesh.
mpm-validate: validate $(MPM_RUNS)/deployment_fine.parquet
	$(SPINSAIL) mpm check --no-continuous --run $(MPM_RUNS)/deployment.parquet --refined $(MPM_RUNS)/deployment_fine.parquet

# The reorientation's wx peaks of the free motion after the firing against the FMM's B1 and B2
# (exit 1 beyond 3 %), plume on / plume off, and the torques of one firing.
# The reorientation with the plume off (reaction only), through the same stages, against the
# campaign's plume-on run; the reorientation's wx peaks of the free motion after the firing
# against the FMM's B1 and B2 (exit 1 beyond 3 %), and the torques of one firing.
MPM_CI_OPTS := $(if $(filter ci,$(PRESET)),--resolution 8 --duration-s 2000,)
MPM_CI_WINDOW := $(if $(filter ci,$(PRESET)),--start-s 400 --duration-s 1600,--start-s 400 --duration-s 2600)
$(OUT)/mpm/reorientation_noplume.parquet: $(MPM_SOURCES) $(STAMP)
	$(SPINSAIL) mpm run $(CONFIG) --scenario reorientation --no-plume $(MPM_CI_OPTS) $(MPM_PROGRESS) --out $@

$(OUT)/tables/peaks_mpm_reorientation_noplume.json: $(OUT)/mpm/reorientation_noplume.parquet
	$(SPINSAIL) window $< $(MPM_CI_WINDOW) --out $(OUT)/windows/mpm_reorientation_noplume.parquet
	$(SPINSAIL) spectrum $(OUT)/windows/mpm_reorientation_noplume.parquet --out $(OUT)/spectra/mpm_reorientation_noplume.parquet
	$(SPINSAIL) peaks $(OUT)/spectra/mpm_reorientation_noplume.parquet --out $@ > /dev/null

.PHONY: mpm-reorientation
mpm-reorientation: validate $(OUT)/tables/peaks_mpm_reorientation_noplume.json
	$(SPINSAIL) mpm firing $(CONFIG) --thrusters 3,4
	$(SPINSAIL) mpm match-fmm $(OUT)/tables/peaks_mpm_reorientation.json --reference $(OUT)/tables/peaks_mpm_reorientation_noplume.json

# ---- the report in a real browser ----------------------------------------------
# Headless Chromium renders $(OUT)/report.html at 1280 px wide into a PNG, to look at the page as a
# reader does (run `make validate` first). Needs the Debian package chromium
# (apt-get install chromium); CHROMIUM=/path/to/chrome for another build.
CHROMIUM ?= $(shell command -v chromium || command -v chromium-browser || command -v google-chrome)
SCREENSHOT := $(OUT)/figures/report_screenshot.png
.PHONY: report-screenshot
report-screenshot:
	@test -n "$(CHROMIUM)" || { echo "report-screenshot: no chromium found; install it (Debian: apt-get install chromium) or set CHROMIUM=/path/to/chromium" >&2; exit 2; }
	@test -f $(OUT)/report.html || { echo "report-screenshot: $(OUT)/report.html is missing; run make validate PRESET=$(PRESET) first" >&2; exit 2; }
	@mkdir -p $(dir $(SCREENSHOT))
	@profile=$$(mktemp -d); trap 'rm -rf "$$profile"' EXIT; \
	"$(CHROMIUM)" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
		--disable-background-networking --disable-component-update --disable-sync \
		--user-data-dir="$$profile" --hide-scrollbars --window-size=1280,2000 \
		--screenshot="$(abspath $(SCREENSHOT))" "file://$(abspath $(OUT)/report.html)" 2>/dev/null; \
	test -s "$(SCREENSHOT)" && echo "wrote $(SCREENSHOT) (1280 x 2000 px)"

clean:
	rm -rf $(OUT)/telemetry $(OUT)/windows $(OUT)/spectra $(OUT)/figures $(OUT)/tables $(OUT)/report.html bench
