# Two commands on a fresh machine with only Python >= 3.11 and make: `make demo` and `make test`.
# Each creates .venv when it is missing and (re)installs the project when pyproject.toml changed.

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.stella-bench-installed

.PHONY: demo test check docs ai ci-leaderboard abc-leaderboard abc-tune abc-tune-pareto abc-tuned-leaderboard disc-settings disc-leaderboard weights lint bench clean-numba clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

# The whole suite, what CI runs: one pytest worker per CPU (pytest-xdist).
test: $(STAMP)
	$(BIN)/python -m pytest -n auto

# ruff, once per change of pyproject.toml.
DEV_STAMP := $(VENV)/.stella-bench-dev-installed
$(DEV_STAMP): pyproject.toml | $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,dev]'
	touch $@

# The fast lane while developing (about 1.5 min on 2 cores): lint, then the tests not marked slow.
check: $(DEV_STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest -n auto -m "not slow" -q

# The documentation site into docs/_build/html, warnings as errors (its reference pages are
# generated from the code at each build; its `>>>` examples run in `make test`).
DOCS_STAMP := $(VENV)/.stella-bench-docs-installed
$(DOCS_STAMP): pyproject.toml | $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,docs]'
	touch $@
docs: $(DOCS_STAMP)
	$(BIN)/python -m sphinx -b html -W --keep-going -q docs docs/_build/html

# The learned detectors' extra `ai` on PyTorch's CPU build (on Linux a plain `pip install torch`
# takes a CUDA build of several GB). TORCH names what pip installs first: this project's machines
# hold the CPU wheel of torch 2.13.0; elsewhere
#   make ai TORCH="torch --index-url https://download.pytorch.org/whl/cpu"
TORCH ?= torch==2.13.0
AI_STAMP := $(VENV)/.stella-bench-ai-installed
ai: $(AI_STAMP)
$(AI_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet $(TORCH)
	$(BIN)/python -m pip install --quiet -e '.[test,ai]'
	touch $(STAMP) $@

# The demo with the learned detectors (the `ai` extra on PyTorch's CPU build).
demo: $(AI_STAMP)
	$(BIN)/stella-bench demo --out demo-output

# The CI leaderboard: abc-ci (seed 0) with the paper's 700 Hz camera beside the event sensor (the
# camera draws from its own random stream: the events are those of plain abc-ci), every registered
# pair and pipeline (trackpy on the camera frames), and the best conventional and learned chains
# with the track filters (track-quality, then uod after it), all three sequences, written to
# leaderboards/ci/. (No abc-ci sequence is in the learned detectors' training data: their weights
# come from abc's train split, another preset.) Every metric must equal the committed
# leaderboard.csv (timings excepted; the learned detectors' rows within a relative 1e-3, as their
# convolutions round differently on another CPU); a change that moves a score fails here until the
# commit also updates that file.
CI_OUT := ci-output
ci-leaderboard: $(STAMP)
	rm -rf $(CI_OUT)
	mkdir -p $(CI_OUT)
	cp leaderboards/ci/leaderboard.csv $(CI_OUT)/committed.csv
	cp leaderboards/ci/leaderboard.json $(CI_OUT)/committed.json  # its machines, which --check names
	$(BIN)/stella-bench generate abc-ci --out $(CI_OUT)/abc-ci --seed 0 --set camera=paper-700
	$(BIN)/stella-bench run $(CI_OUT)/abc-ci --out $(CI_OUT)/results --split all
	for filters in track-quality track-quality,uod; do \
	  $(BIN)/stella-bench run $(CI_OUT)/abc-ci --out $(CI_OUT)/results --split all --detectors pixelwise \
	    --trackers kalman-rts-corr --pipelines none --filters $$filters && \
	  $(BIN)/stella-bench run $(CI_OUT)/abc-ci --out $(CI_OUT)/results --split all --detectors recurrent \
	    --trackers kalman-rts --pipelines none --filters $$filters || exit 1; \
	done
	$(BIN)/stella-bench leaderboard $(CI_OUT)/results --out leaderboards/ci --split all --check $(CI_OUT)/committed.csv

# The abc data set of the learned detectors' weights and of the abc leaderboard: abc's first 48
# sequences (seed 0; splits of 48: 33 train, 5 val, 10 test), about 10 min on 2 cores, 16 GB
# (generator 0.4.0).
ABC_OUT := abc-output
ABC_DATA := $(ABC_OUT)/abc48
$(ABC_DATA)/manifest.json: | $(STAMP)
	$(BIN)/stella-bench generate abc --out $(ABC_DATA) --seed 0 --sequences 48 --workers 2

# The shipped weights of the learned detectors and their ONNX exports (default recipe, the train split of ABC_DATA; the
# two trainings side by side, one core each).
weights: $(ABC_DATA)/manifest.json ai
	$(BIN)/stella-bench train heatmap --dataset $(ABC_DATA) --out baselines/learned/weights/heatmap-abc.npz --force & \
	pid=$$!; \
	$(BIN)/stella-bench train recurrent --dataset $(ABC_DATA) --out baselines/learned/weights/recurrent-abc.npz --force \
	&& wait $$pid

# The abc leaderboard, on demand (not part of CI): every registered pair on the test split of the
# whole abc preset (seed 0; 142 sequences, 100 train / 14 val / 28 test: seq_114..seq_141, none of
# them in the weights' training data), written to leaderboards/abc/ and checked against the
# committed leaderboard.csv as in ci-leaderboard. The preset takes about 26 min to generate on 2 cores
# and 45 GB (generator 0.4.0); the run about 3 h on 2 cores, its results 11 GB (--keep scores: each cell's
# scores, no tracks, each detection deleted once its cells are stored). A rerun reuses every stored
# cell.
ABC_FULL := $(ABC_OUT)/abc
$(ABC_FULL)/manifest.json: | $(STAMP)
	$(BIN)/stella-bench generate abc --out $(ABC_FULL) --seed 0 --workers 2
abc-leaderboard: $(ABC_FULL)/manifest.json ai
	mkdir -p $(ABC_OUT)
	cp leaderboards/abc/leaderboard.csv $(ABC_OUT)/committed.csv
	cp leaderboards/abc/leaderboard.json $(ABC_OUT)/committed.json  # its machines, which --check names
	$(BIN)/stella-bench run $(ABC_FULL) --out $(ABC_OUT)/results --split test --workers 2 --keep scores
	$(BIN)/stella-bench leaderboard $(ABC_OUT)/results --out leaderboards/abc --split test --check $(ABC_OUT)/committed.csv

# Tuning, on demand: each direct detector with kalman and kalman-rts, tuned (`stella-bench tune`,
# TPE, seed 0, objective hota) on the first 4 val sequences of ABC_DATA (seq_033..seq_036, never its
# test split); each study's params.json is copied to leaderboards/abc/tuned/params/PAIR.json.
# About 5 to 10 min a pair on 2 cores at 20 trials.
TUNE_PAIRS ?= pixelwise+kalman-rts pixelwise+kalman kdtree+kalman-rts kdtree+kalman dbscan+kalman-rts \
	dbscan+kalman image+kalman-rts image+kalman
TUNE_TRIALS ?= 20
TUNED := leaderboards/abc/tuned
abc-tune: $(ABC_DATA)/manifest.json
	mkdir -p $(TUNED)/params
	for pair in $(TUNE_PAIRS); do \
	  $(BIN)/stella-bench tune $(ABC_DATA) --detector $${pair%%+*} --tracker $${pair#*+} \
	    --trials $(TUNE_TRIALS) --sequences 4 --seed 0 --workers 2 --out $(ABC_OUT)/tune/$$pair \
	  && cp $(ABC_OUT)/tune/$$pair/params.json $(TUNED)/params/$$pair.json || exit 1; \
	done
	# The best learned pair, its tracker alone (the network's detections computed once, about 20 min).
	$(BIN)/stella-bench tune $(ABC_DATA) --detector recurrent --tracker kalman-rts --space $(TUNED)/spaces/learned-tracker-only.json \
	  --trials $(TUNE_TRIALS) --sequences 4 --seed 0 --workers 2 --out $(ABC_OUT)/tune/recurrent+kalman-rts
	cp $(ABC_OUT)/tune/recurrent+kalman-rts/params.json $(TUNED)/params/recurrent+kalman-rts.json

# The front's members scored on the test split: every member that met the position and velocity
# targets on val (MedAE_xy <= 0.30 px, MedAE_u/|U^| <= 1 %), and the member of best coverage (9 of
# the 18 of generator 0.4.0's front; after `make abc-tune-pareto` on new data, choose them again so).
PARETO_TRIALS ?= 14 22 23 24 25 26 27 38 39
# The Pareto front of the best direct pair over the four scores of the tuning issue's target (40
# trials, 30 min on 2 cores at generator 0.4.0), its members in leaderboards/abc/tuned/pareto/params/ (labelled NAME[tuned#TRIAL]).
abc-tune-pareto: $(ABC_DATA)/manifest.json
	$(BIN)/stella-bench tune $(ABC_DATA) --detector pixelwise --tracker kalman-rts --trials 40 --sequences 4 --seed 0 \
	  --workers 2 --objective medae_xy,medae_u_rel,t_covered,n_tracks_over_n_gt --out $(ABC_OUT)/tune-pareto/pixelwise+kalman-rts
	rm -rf $(TUNED)/pareto/params && mkdir -p $(TUNED)/pareto/params
	cp $(ABC_OUT)/tune-pareto/pixelwise+kalman-rts/pareto/*.json $(TUNED)/pareto/params/

# The tuned pairs beside their default rows on the test split of ABC_DATA (the abc leaderboard's
# sequences), written to leaderboards/abc/tuned/ (--keep scores: every detection kept would take
# about 34 GB on the 10 full-size sequences).
abc-tuned-leaderboard: $(ABC_DATA)/manifest.json
	$(BIN)/stella-bench run $(ABC_DATA) --out $(ABC_OUT)/tuned-results --split test --workers 2 --keep scores \
	  --detectors dbscan,kdtree,image,pixelwise,recurrent --trackers kalman,kalman-rts --pipelines none \
	  $(foreach f,$(sort $(wildcard $(TUNED)/params/*.json)),--params $(f))
	$(BIN)/stella-bench leaderboard $(ABC_OUT)/tuned-results --out $(TUNED) --split test
	$(BIN)/stella-bench run $(ABC_DATA) --out $(ABC_OUT)/pareto-results --split test --workers 2 --keep scores \
	  --detectors pixelwise --trackers kalman-rts --pipelines none \
	  $(foreach t,$(PARETO_TRIALS),--params $(TUNED)/pareto/params/params-$(t).json)
	$(BIN)/stella-bench leaderboard $(ABC_OUT)/pareto-results --out $(TUNED)/pareto --split test
	$(BIN)/python benchmarks/pareto_front.py $(TUNED)/leaderboard.csv $(TUNED)/pareto/leaderboard.csv

# The rotating disc, on demand. Its settings (generators/presets.py) are chosen on disc-val (seed 1:
# rates disc does not hold) by a documented sweep, never on disc itself (all test); the disc
# leaderboard runs every conventional pair on the whole disc preset (seed 0) at those settings.
DISC_OUT := disc-output
DISC_DATA := $(DISC_OUT)/disc
DISC_VAL := $(DISC_OUT)/disc-val
$(DISC_DATA)/manifest.json: | $(STAMP)
	$(BIN)/stella-bench generate disc --out $(DISC_DATA) --seed 0 --workers 2
$(DISC_VAL)/manifest.json: | $(STAMP)
	$(BIN)/stella-bench generate disc-val --out $(DISC_VAL) --seed 1 --workers 2

# The sweep that chose the disc's settings (about 50 min on one core at generator 0.4.0): writes
# benchmarks/results/disc_settings_*.csv and prints the chosen table.
disc-settings: $(DISC_VAL)/manifest.json
	$(BIN)/python benchmarks/choose_disc_settings.py --data $(DISC_VAL) --out $(DISC_OUT)/settings

# The disc leaderboard (leaderboards/disc/): dbscan, kdtree, image and pixelwise with the Kalman
# trackers and the hybrids on the Kalman positions, on all 24 disc sequences (PI1-PI4 x 2.5-49.5
# Hz): 20 min 35 s with one worker beside another run (generator 0.4.0, 2026-12-24); it keeps
# only the scores (a full detection cache took 21 GB under 0.3.0's sensor, more now). Left out
# (docs/results/paper.md, "Reproducing Fig. 9"): the trackers that fit splines to every event (spline,
# hybrid-xk-us and their -corr twins: 22-64 s a cell on PI1 at 30-49.5 Hz, over 5 min on
# kdtree's clusters at 49.5 Hz; PI3 and PI4 hold 3-8 times their events), and the learned
# detectors, trained on abc.
DISC_TRACKERS := kalman,kalman-corr,kalman-rts,kalman-rts-corr,hybrid-xk-uks,hybrid-xk-uks-corr,hybrid-xks-uks,hybrid-xks-uks-corr
disc-leaderboard: $(DISC_DATA)/manifest.json
	$(BIN)/stella-bench run $(DISC_DATA) --out $(DISC_OUT)/results --split test --workers 2 \
		--detectors dbscan,kdtree,image,pixelwise --trackers $(DISC_TRACKERS) --keep scores
	$(BIN)/stella-bench leaderboard $(DISC_OUT)/results --out leaderboards/disc --split test

lint: $(DEV_STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_sequence_io.py
	$(BIN)/python benchmarks/bench_metrics.py
	$(BIN)/python benchmarks/bench_generate.py
	$(BIN)/python benchmarks/bench_baselines.py
	$(BIN)/python benchmarks/bench_formats.py

# numba's cache (in each package's __pycache__) drops a compiled function when its own file
# changes, not when a compiled function it calls from another file does: after editing a kernel,
# its callers elsewhere may still run the old one. This removes every cached function of the tree.
clean-numba:
	find . -path ./$(VENV) -prune -o \( -name '*.nbi' -o -name '*.nbc' \) -exec rm -f {} +

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .hypothesis docs/_build docs/_generated demo-output $(CI_OUT) $(ABC_OUT) $(DISC_OUT)
