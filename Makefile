# Two commands on a fresh machine with only Python >= 3.11 and make: `make demo` and `make test`.
# Each creates .venv when it is missing and (re)installs the project when pyproject.toml changed.

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.stella-bench-installed

.PHONY: demo test ci-leaderboard lint bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

test: $(STAMP)
	$(BIN)/python -m pytest

demo: $(STAMP)
	$(BIN)/stella-bench demo --out demo-output

# The CI leaderboard: abc-ci (seed 0), every registered pair, all three sequences, written to
# leaderboards/ci/. Every metric must equal the committed leaderboard.csv (timings excepted); a change
# that moves a score fails here until the commit also updates that file.
CI_OUT := ci-output
ci-leaderboard: $(STAMP)
	rm -rf $(CI_OUT)
	mkdir -p $(CI_OUT)
	cp leaderboards/ci/leaderboard.csv $(CI_OUT)/committed.csv
	$(BIN)/stella-bench generate abc-ci --out $(CI_OUT)/abc-ci --seed 0
	$(BIN)/stella-bench run $(CI_OUT)/abc-ci --out $(CI_OUT)/results --split all
	$(BIN)/stella-bench leaderboard $(CI_OUT)/results --out leaderboards/ci --split all --check $(CI_OUT)/committed.csv

lint: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,dev]'
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_sequence_io.py
	$(BIN)/python benchmarks/bench_metrics.py
	$(BIN)/python benchmarks/bench_generate.py
	$(BIN)/python benchmarks/bench_baselines.py
	$(BIN)/python benchmarks/bench_formats.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .hypothesis demo-output $(CI_OUT)
