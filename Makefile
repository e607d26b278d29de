# spinsail: `make test` sets up .venv and runs the tests; `make validate` runs
# the pipeline on the bundled data and writes outputs/.
SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
SPINSAIL := $(VENV)/bin/spinsail
STAMP := $(VENV)/.installed-stamp
OUT := outputs

.PHONY: all venv test validate check data clean bench-ingest bench-plume bench-spectrum bench-mpm mpm-check mpm-validate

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

validate: $(SURROGATE_OUTPUTS) $(OUT)/tables/table2_fmm.csv $(OUT)/figures/fmm_mode_diagram.png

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
	$(PY) -m sim.surrogate --out data/ikaros

# FMM: the paper's Table 2 reproduced by one fitted (Nsc, I1/Ix) pair (exit 1 if not), and the mode diagram.
$(OUT)/tables/table2_fmm.csv: sim/fmm.py pipeline/cli/fmm_cmd.py $(STAMP)
	$(SPINSAIL) fmm table2 --out-dir $(OUT)/tables

$(OUT)/figures/fmm_mode_diagram.png: sim/fmm.py pipeline/cli/fmm_cmd.py $(STAMP)
	$(SPINSAIL) fmm sweep --csv $(OUT)/tables/fmm_sweep.csv --png $@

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
# Physical checks, including the stiffness convergence sweep (a few minutes).
mpm-check: $(STAMP)
	$(SPINSAIL) mpm check --convergence

$(MPM_RUNS)/deployment.parquet: sim/configs/ikaros.toml sim/configs/mpm_scenarios.toml $(STAMP)
	$(SPINSAIL) mpm run sim/configs/ikaros.toml --scenario deployment --out $@

# The same deployment on a finer mesh (resolution 20: 1764 particles), for the refinement check.
$(MPM_RUNS)/deployment_fine.parquet: sim/configs/ikaros.toml sim/configs/mpm_scenarios.toml $(STAMP)
	$(SPINSAIL) mpm run sim/configs/ikaros.toml --scenario deployment --resolution 20 --out $@

# Deployment B0 against the FMM's and against the finer mesh.
mpm-validate: $(MPM_RUNS)/deployment.parquet $(MPM_RUNS)/deployment_fine.parquet
	$(SPINSAIL) mpm check --run $(MPM_RUNS)/deployment.parquet --refined $(MPM_RUNS)/deployment_fine.parquet

# Reorientation (issue 6): thrusters 3 and 4 fire a spin-locked pulse train (sim/configs/mpm_scenarios.toml),
# with the plume and, for comparison, without it (reaction only); the wx peaks of the free motion after
# the firing (400-3000 s) against the FMM's B1 and B2 (exit 1 beyond 3 %), plume on / plume off.
.PHONY: mpm-reorientation
REORIENT_WINDOW := --start 400 --duration 2600
$(MPM_RUNS)/reorientation.parquet: sim/configs/ikaros.toml sim/configs/mpm_scenarios.toml $(STAMP)
	$(SPINSAIL) mpm run sim/configs/ikaros.toml --scenario reorientation --out $@

$(MPM_RUNS)/reorientation_noplume.parquet: sim/configs/ikaros.toml sim/configs/mpm_scenarios.toml $(STAMP)
	$(SPINSAIL) mpm run sim/configs/ikaros.toml --scenario reorientation --no-plume --out $@

$(OUT)/tables/peaks_mpm_reorientation.json: $(MPM_RUNS)/reorientation.parquet
	$(SPINSAIL) window $< $(REORIENT_WINDOW) --out $(OUT)/windows/mpm_reorientation.parquet
	$(SPINSAIL) spectrum $(OUT)/windows/mpm_reorientation.parquet --out $(OUT)/spectra/mpm_reorientation.parquet
	$(SPINSAIL) peaks $(OUT)/spectra/mpm_reorientation.parquet --out $@ > /dev/null

$(OUT)/tables/peaks_mpm_reorientation_noplume.json: $(MPM_RUNS)/reorientation_noplume.parquet
	$(SPINSAIL) window $< $(REORIENT_WINDOW) --out $(OUT)/windows/mpm_reorientation_noplume.parquet
	$(SPINSAIL) spectrum $(OUT)/windows/mpm_reorientation_noplume.parquet --out $(OUT)/spectra/mpm_reorientation_noplume.parquet
	$(SPINSAIL) peaks $(OUT)/spectra/mpm_reorientation_noplume.parquet --out $@ > /dev/null

mpm-reorientation: $(OUT)/tables/peaks_mpm_reorientation.json $(OUT)/tables/peaks_mpm_reorientation_noplume.json
	$(SPINSAIL) mpm firing sim/configs/ikaros.toml --thrusters 3,4
	$(SPINSAIL) mpm match-fmm $(OUT)/tables/peaks_mpm_reorientation.json --reference $(OUT)/tables/peaks_mpm_reorientation_noplume.json

clean:
	rm -rf $(OUT)/telemetry $(OUT)/windows $(OUT)/spectra $(OUT)/figures bench
