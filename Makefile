# Two commands on a fresh machine with only Python >= 3.11 and make: `make demo` and `make test`.
# Each creates .venv when it is missing and (re)installs the project when pyproject.toml changed.

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.stella-bench-installed

.PHONY: demo test lint bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

test: $(STAMP)
	$(BIN)/python -m pytest

demo: $(STAMP)
	$(BIN)/stella-bench --version
	$(BIN)/stella-bench generate abc-ci --out demo-output/abc-ci
	$(BIN)/stella-bench info demo-output/abc-ci
	$(BIN)/stella-bench verify demo-output/abc-ci

lint: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,dev]'
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_sequence_io.py
	$(BIN)/python benchmarks/bench_metrics.py
	$(BIN)/python benchmarks/bench_generate.py
	$(BIN)/python benchmarks/bench_baselines.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .hypothesis demo-output
