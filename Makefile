# spinsail: `make test` sets up .venv and runs the tests; `make validate` runs
# the pipeline on the bundled data and writes outputs/.
SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
SPINSAIL := $(VENV)/bin/spinsail
STAMP := $(VENV)/.installed-stamp
# PRESET=full (default): the validation as documented, into outputs/. PRESET=ci: a coarser
# MPM mesh and shorter MPM spans, into outputs/ci/, so that CI finishes in minutes. Each preset
# has its own golden tables in outputs/golden/<preset>/, which `make check` compares against.
PRESET ?= full
ifeq ($(PRESET),ci)
OUT := outputs/ci
MPM_OPTS_deployment := --resolution 8 --duration-s 2000
MPM_WINDOW_deployment := --start 500 --duration 1500
MPM_OPTS_reorientation := --resolution 8 --duration-s 2000
MPM_WINDOW_reorientation := --start 400 --duration 1600
else ifeq ($(PRESET),full)
OUT := outputs
MPM_OPTS_deployment :=
MPM_WINDOW_deployment := --start 500 --duration 3500
MPM_OPTS_reorientation :=
MPM_WINDOW_reorientation := --start 400 --duration 2600
else
$(error PRESET=$(PRESET): use full or ci)
endif
GOLDEN := outputs/golden/$(PRESET)
# A progress bar for people; plain lines in CI logs.
MPM_PROGRESS := $(if $(CI),--no-progress,)
CONFIG := sim/configs/ikaros.toml
SCENARIOS := sim/configs/mpm_scenarios.toml
MPM_SOURCES := $(wildcard sim/mpm/*.py) sim/config.py $(CONFIG) $(SCENARIOS)

# Keep every intermediate file (windows, spectra): they are products a user may want to read.
.SECONDARY:

.PHONY: all venv test validate tables check golden data clean bench-ingest bench-plume bench-spectrum bench-mpm mpm-check mpm-validate

all: test

# The venv is (re)installed when pyproject.toml changes.
$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $@

venv: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest

# ---- validate: raw files -> ingest -> ... -> outputs/ -------------------------
# Surrogate flight telemetry (data/ikaros, SURROGATE, not flight data): raw -> ingest -> events,
# window -> spectrum -> peaks (+ matrix-pencil modes) for both events. Every file is listed so that
# make keeps the intermediates and reruns only what is stale.
SURROGATE_EVENTS := deployment reorientation
EVENT_deployment := second_stage_deployment
EVENT_reorientation := reorientation_thrusters_3_4
SURROGATE_OUTPUTS := $(foreach e,$(SURROGATE_EVENTS),$(OUT)/telemetry/surrogate_$(e).parquet \
	$(OUT)/tables/events_detected_surrogate_$(e).toml $(OUT)/windows/surrogate_$(e).parquet \
	$(OUT)/spectra/surrogate_$(e).parquet $(OUT)/tables/peaks_surrogate_$(e).csv $(OUT)/tables/peaks_surrogate_$(e).json)

TABLES := $(OUT)/tables/table2_fmm.csv $(OUT)/tables/table3_deployment.csv $(OUT)/tables/table4_reorientation.csv
FIGURES := $(OUT)/figures/fmm_mode_diagram.png $(OUT)/figures/rates_deployment.png \
	$(OUT)/figures/rates_reorientation.png $(OUT)/figures/sail_mesh_deployment.png

validate: $(SURROGATE_OUTPUTS) $(TABLES) $(FIGURES) $(OUT)/report.html

tables: $(TABLES)

$(OUT)/telemetry/surrogate_%.parquet: data/ikaros/surrogate_%.csv data/ikaros/surrogate_%.mapping.toml $(STAMP)
	$(SPINSAIL) ingest $< --mapping data/ikaros/surrogate_$*.mapping.toml --out $@

$(OUT)/tables/events_detected_surrogate_%.toml: $(OUT)/telemetry/surrogate_%.parquet pipeline/events.py pipeline/cli/events_cmd.py
	$(SPINSAIL) events detect $< --out $@

$(OUT)/windows/surrogate_%.parquet: $(OUT)/telemetry/surrogate_%.parquet data/ikaros/events.toml pipeline/windows.py pipeline/cli/window_cmd.py
	$(SPINSAIL) window $< --event $(EVENT_$*) --catalogue data/ikaros/events.toml --out $@

$(OUT)/spectra/surrogate_%.parquet: $(OUT)/windows/surrogate_%.parquet pipeline/spectrum.py pipeline/cli/spectrum_cmd.py
	$(SPINSAIL) spectrum $< --out $@

$(OUT)/tables/peaks_surrogate_%.csv: $(OUT)/spectra/surrogate_%.parquet $(OUT)/windows/surrogate_%.parquet pipeline/peaks.py pipeline/modal.py pipeline/cli/peaks_cmd.py
	$(SPINSAIL) peaks $< --modal $(OUT)/windows/surrogate_$*.parquet --out $@

$(OUT)/tables/peaks_surrogate_%.json: $(OUT)/spectra/surrogate_%.parquet $(OUT)/windows/surrogate_%.parquet pipeline/peaks.py pipeline/modal.py pipeline/cli/peaks_cmd.py
	$(SPINSAIL) peaks $< --modal $(OUT)/windows/surrogate_$*.parquet --out $@ > /dev/null

# Regenerates the bundled surrogate files byte for byte (they are committed; validate does not rebuild them).
data: $(STAMP)
	$(PY) -m spinsail.sim.surrogate --out data/ikaros

# FMM: the paper's Table 2 reproduced by one fitted (Nsc, I1/Ix) pair (exit 1 if not), and the mode diagram.
$(OUT)/tables/table2_fmm.csv: sim/fmm.py pipeline/cli/fmm_cmd.py $(STAMP)
	$(SPINSAIL) fmm table2 --out-dir $(OUT)/tables

$(OUT)/figures/fmm_mode_diagram.png: sim/fmm.py pipeline/cli/fmm_cmd.py $(STAMP)
	$(SPINSAIL) fmm sweep --csv $(OUT)/tables/fmm_sweep.csv --png $@

# MPM runs of the events, through the same window -> spectrum -> peaks stages as the telemetry.
$(OUT)/mpm/deployment.parquet: $(MPM_SOURCES) $(STAMP)
	$(SPINSAIL) mpm run $(CONFIG) --scenario deployment $(MPM_OPTS_deployment) $(MPM_PROGRESS) --out $@

# Reorientation (issue 6): thrusters 3 and 4 fire a spin-locked pulse train (sim/configs/mpm_scenarios.toml),
# with the plume and, for comparison, without it (reaction only).
$(OUT)/mpm/reorientation.parquet: $(MPM_SOURCES) $(STAMP)
	$(SPINSAIL) mpm run $(CONFIG) --scenario reorientation $(MPM_OPTS_reorientation) $(MPM_PROGRESS) --out $@

$(OUT)/mpm/reorientation_noplume.parquet: $(MPM_SOURCES) $(STAMP)
	$(SPINSAIL) mpm run $(CONFIG) --scenario reorientation --no-plume $(MPM_OPTS_reorientation) $(MPM_PROGRESS) --out $@

MPM_WINDOW_reorientation_noplume = $(MPM_WINDOW_reorientation)
$(OUT)/windows/mpm_%.parquet: $(OUT)/mpm/%.parquet pipeline/windows.py pipeline/cli/window_cmd.py
	$(SPINSAIL) window $< $(MPM_WINDOW_$*) --out $@

$(OUT)/spectra/mpm_%.parquet: $(OUT)/windows/mpm_%.parquet pipeline/spectrum.py pipeline/cli/spectrum_cmd.py
	$(SPINSAIL) spectrum $< --out $@

$(OUT)/tables/peaks_mpm_%.json: $(OUT)/spectra/mpm_%.parquet pipeline/peaks.py pipeline/cli/peaks_cmd.py
	$(SPINSAIL) peaks $< --out $@ > /dev/null

# Tables 3 and 4: telemetry peaks, MPM peaks and the config's FMM modes, beside the paper's values.
MATCH_SOURCES := pipeline/match.py pipeline/tables.py pipeline/published.py pipeline/cli/match_cmd.py $(CONFIG)
$(OUT)/tables/table3_deployment.csv: $(OUT)/tables/peaks_surrogate_deployment.json $(OUT)/tables/peaks_mpm_deployment.json $(MATCH_SOURCES)
	$(SPINSAIL) match --event deployment --telemetry $< --mpm $(OUT)/tables/peaks_mpm_deployment.json --config $(CONFIG) --out-dir $(OUT)/tables

$(OUT)/tables/table4_reorientation.csv: $(OUT)/tables/peaks_surrogate_reorientation.json $(OUT)/tables/peaks_mpm_reorientation.json $(MATCH_SOURCES)
	$(SPINSAIL) match --event reorientation --telemetry $< --mpm $(OUT)/tables/peaks_mpm_reorientation.json --config $(CONFIG) --out-dir $(OUT)/tables

# Figures (like Figs. 7, 8, 14, 15) and the report.
FIGURE_SOURCES := pipeline/figures.py pipeline/cli/report_cmd.py $(CONFIG)
$(OUT)/figures/rates_deployment.png: $(OUT)/telemetry/surrogate_deployment.parquet $(OUT)/mpm/deployment.parquet $(OUT)/spectra/surrogate_deployment.parquet $(OUT)/spectra/mpm_deployment.parquet $(FIGURE_SOURCES)
	$(SPINSAIL) figures event --event deployment --telemetry $< --telemetry $(OUT)/mpm/deployment.parquet --spectrum $(OUT)/spectra/surrogate_deployment.parquet --spectrum $(OUT)/spectra/mpm_deployment.parquet --config $(CONFIG) --out-dir $(OUT)/figures

$(OUT)/figures/rates_reorientation.png: $(OUT)/telemetry/surrogate_reorientation.parquet $(OUT)/mpm/reorientation.parquet $(OUT)/spectra/surrogate_reorientation.parquet $(OUT)/spectra/mpm_reorientation.parquet $(FIGURE_SOURCES)
	$(SPINSAIL) figures event --event reorientation --telemetry $< --telemetry $(OUT)/mpm/reorientation.parquet --spectrum $(OUT)/spectra/surrogate_reorientation.parquet --spectrum $(OUT)/spectra/mpm_reorientation.parquet --config $(CONFIG) --out-dir $(OUT)/figures

# The run writes its snapshots (RUN.snapshots.npz) beside RUN.parquet.
$(OUT)/figures/sail_mesh_deployment.png: $(OUT)/mpm/deployment.parquet $(FIGURE_SOURCES)
	$(SPINSAIL) figures mesh $(OUT)/mpm/deployment.snapshots.npz --out $@

$(OUT)/report.html: $(TABLES) $(FIGURES) pipeline/report.py $(FIGURE_SOURCES)
	$(SPINSAIL) report --tables $(OUT)/tables --figures $(OUT)/figures --config $(CONFIG) --note "Preset: $(PRESET) (MPM options: $(MPM_OPTS_deployment))." --out $@

# The golden tables: `make check` regenerates the tables and compares them per column with
# stated tolerances (pipeline/check.py); `make golden` accepts the current ones (review the diff!).
check: $(TABLES)
	$(SPINSAIL) check --tables $(OUT)/tables --golden $(GOLDEN)

golden: $(TABLES)
	mkdir -p $(GOLDEN)
	cp $(TABLES) $(GOLDEN)/

# ---- benchmarks (never part of the tests) -------------------------------------
bench-ingest: $(STAMP)
	$(PY) benchmarks/bench_ingest.py

bench-plume: $(STAMP)
	$(PY) benchmarks/bench_plume.py

bench-spectrum: $(STAMP)
	$(PY) benchmarks/bench_spectrum.py

bench-mpm: $(STAMP)
	$(PY) benchmarks/bench_mpm.py

# ---- sweeps (issue 8): MPM parameter sweeps on dask.distributed ---------------
# sweep-example: six tether lengths, about 5 minutes on 2 idle cores; restartable (runs only
# what has no result yet). bench-sweep: N runs on 1 worker and on 2, and the ratio.
.PHONY: sweep-example bench-sweep
sweep-example: $(STAMP)
	$(SPINSAIL) sweep data/sweeps/tether_length.toml
	$(SPINSAIL) sweep plot data/sweeps/tether_length.toml --figure $(OUT)/figures/sweep_tether_length.png

bench-sweep: $(STAMP)
	$(PY) benchmarks/bench_sweep.py

# ---- MPM (issue 5): long runs, never part of the tests ------------------------
MPM_RUNS := $(OUT)/mpm
# Physical checks, including the stiffness convergence sweep and the continuous-membrane runs
# against the prestressed FMM (docs/mpm-continuous-membrane.md); about 10 minutes.
mpm-check: $(STAMP)
	$(SPINSAIL) mpm check --convergence

# The same deployment on a finer mesh (resolution 20: 1764 particles), for the refinement check.
$(MPM_RUNS)/deployment_fine.parquet: $(MPM_SOURCES) $(STAMP)
	$(SPINSAIL) mpm run $(CONFIG) --scenario deployment --resolution 20 $(MPM_PROGRESS) --out $@

# Deployment B0 against the FMM's and against the finer mesh.
mpm-validate: $(MPM_RUNS)/deployment.parquet $(MPM_RUNS)/deployment_fine.parquet
	$(SPINSAIL) mpm check --no-continuous --run $(MPM_RUNS)/deployment.parquet --refined $(MPM_RUNS)/deployment_fine.parquet

# The reorientation's wx peaks of the free motion after the firing against the FMM's B1 and B2
# (exit 1 beyond 3 %), plume on / plume off, and the torques of one firing.
.PHONY: mpm-reorientation
mpm-reorientation: $(OUT)/tables/peaks_mpm_reorientation.json $(OUT)/tables/peaks_mpm_reorientation_noplume.json
	$(SPINSAIL) mpm firing sim/configs/ikaros.toml --thrusters 3,4
	$(SPINSAIL) mpm match-fmm $(OUT)/tables/peaks_mpm_reorientation.json --reference $(OUT)/tables/peaks_mpm_reorientation_noplume.json

clean:
	rm -rf $(OUT)/telemetry $(OUT)/windows $(OUT)/spectra $(OUT)/figures $(OUT)/tables $(OUT)/report.html bench
