# spinsail: `make test` sets up .venv and runs the tests; `make validate` runs
# the pipeline on the bundled data and writes outputs/.
SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
SPINSAIL := $(VENV)/bin/spinsail
STAMP := $(VENV)/.installed-stamp
OUT := outputs

.PHONY: all venv test validate check data clean bench-ingest bench-plume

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
validate: $(OUT)/telemetry/sample_gyro.parquet $(OUT)/tables/table2_fmm.csv $(OUT)/figures/fmm_mode_diagram.png

$(OUT)/telemetry/sample_gyro.parquet: data/sample/sample_gyro.csv data/sample/sample_gyro.mapping.toml $(STAMP)
	$(SPINSAIL) ingest $< --mapping data/sample/sample_gyro.mapping.toml --out $@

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

clean:
	rm -rf $(OUT)/telemetry $(OUT)/figures bench
