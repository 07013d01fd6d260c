# Two commands do everything on a fresh machine (see README):
#   make report   set up, then run the main job and write reports/ (PARAMS=plant.toml for your plant)
#   make test     set up, then run the tests
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# the tested version of every dependency (make lock refreshes it; make test-newest tries today's releases)
LOCK := requirements/constraints.txt
# pytest worker processes (pytest-xdist): the two cores of the reference machine; each worker
# runs with one BLAS thread (tests/conftest.py). JOBS=0 runs the suite in this one process.
JOBS ?= 2

.PHONY: setup report test test-fast test-faults test-extras test-newest lock docs lab bench clean

$(STAMP): pyproject.toml $(LOCK)
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet -c $(LOCK) --upgrade pip
	$(BIN)/pip install --quiet -c $(LOCK) -e '.[dev]'
	touch $(STAMP)

setup: $(STAMP)

report: $(STAMP)   # PARAMS=plant.toml: the series for that plant and its [design] move
	PARAMS="$(PARAMS)" bash scripts/report.sh

test: $(STAMP)
	$(BIN)/ruff check .
	bash scripts/wheel_smoke.sh
	$(BIN)/python -m pytest -q -n $(JOBS) --dist worksteal --durations=15

test-fast: $(STAMP)   # the unit tests only, in seconds: no rig, notebooks or browser
	$(BIN)/python -m pytest -q -m "not slow and not rig and not notebooks and not e2e"

test-faults: $(STAMP)   # every link fault at every frame of a run, both clocks, all link modes (about 3 min on two workers)
	$(BIN)/python -m pytest -q -n $(JOBS) --dist worksteal -m exhaustive tests/test_link_faults.py

test-extras: $(STAMP)   # the wheel with only [notebooks], in a fresh venv: report --quick and analyze (a few minutes)
	bash scripts/extras_smoke.sh

test-newest:   # the unit tests against the newest releases, in .venv-newest: drift seen the day it happens
	PY=$(PY) bash scripts/test_newest.sh

lock:          # refresh $(LOCK) from the newest releases; then make clean test before committing it
	PY=$(PY) bash scripts/lock.sh

docs: $(STAMP)   # the documentation site: API reference and the executed notebooks, warnings are errors
	rm -rf docs/_build docs/_executed docs/_api docs/results
	MPLBACKEND=Agg $(BIN)/python scripts/run_notebooks.py --quick --out docs/_executed --data docs/_build/data
	MPLBACKEND=Agg $(BIN)/sphinx-build -W --keep-going -q -b html docs docs/_build/html
	@echo "docs: $(CURDIR)/docs/_build/html/index.html"

lab: $(STAMP)
	$(BIN)/pip install --quiet -c $(LOCK) -e '.[dev,lab]'
	$(BIN)/jupyter lab notebooks/ $$([ "$$(id -u)" = 0 ] && echo --allow-root)   # a root container: Lab refuses root without it

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_design.py
	$(BIN)/python benchmarks/bench_design_kinds.py
	$(BIN)/python benchmarks/bench_exact.py
	$(BIN)/python benchmarks/bench_simulate.py
	$(BIN)/python benchmarks/bench_widgets.py
	$(BIN)/python benchmarks/bench_plants.py
	$(BIN)/python benchmarks/bench_kernels.py
	$(BIN)/python benchmarks/bench_rig.py
	$(BIN)/python benchmarks/bench_sweep.py
	$(BIN)/python benchmarks/bench_identify.py
	$(BIN)/python benchmarks/bench_coverage.py
	$(BIN)/python benchmarks/bench_loop.py
	$(BIN)/python benchmarks/bench_large_n.py
	$(BIN)/python benchmarks/bench_shapers.py
	$(BIN)/python benchmarks/bench_tradeoff.py
	$(BIN)/python benchmarks/bench_feedback.py

clean:
	rm -rf $(VENV) .venv-newest reports .pytest_cache data/runs data/figures data/identified.toml docs/_build docs/_executed docs/_api docs/results
