# rayso: the two commands a newcomer needs are `make sweep` (the main job) and `make test`.
VENV    ?= .venv
PYTHON  ?= python3
PROFILE ?= quick
BIN     := $(VENV)/bin

.PHONY: install test test-all lint format sweep results search bench bench-all clean
SEARCH  ?= tier1_calibration

install: $(VENV)/.installed

# Re-install whenever the package metadata changes. torch first, with pip, pinned to the CPU
# build that lies on local disk, so that no multi-GB CUDA build is ever pulled; then the rest
# with uv, which resolves and downloads in parallel (about 1 minute on a fresh machine, against
# pip's 2.5) and keeps the installed torch, since it satisfies the project's range.
$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip uv
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/uv pip install -q --python $(BIN)/python -e '.[test]'
	touch $@

# The fast tests (CI); `make test-all` adds the learning tests and the long end-to-end runs
# (marks `learning` and `slow`). Two pytest workers, one test file each at a time (a file's
# module fixtures, such as a tiny sweep, are built once): the tests run one torch thread each,
# so two keep both cores busy. `make test PYTEST_WORKERS=0` runs them in one process.
# pytest exits 5 when it collects nothing, and make fails on it.
PYTEST_WORKERS ?= 2
PYTEST := $(BIN)/python -m pytest -q -p no:cacheprovider --durations=15 -n $(PYTEST_WORKERS) --dist loadfile

test: install
	$(PYTEST) -m "not slow and not learning" tests

test-all: install
	$(PYTEST) tests

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports

format: install
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

sweep: install
	$(BIN)/rayso sweep --profile $(PROFILE)

# Publish a finished sweep (results/$(PROFILE)/) under docs/results/$(PROFILE)/.
results: install
	$(BIN)/rayso results --profile $(PROFILE)

search: install
	$(BIN)/rayso search --config tune_configs/search/$(SEARCH).yaml

bench: install
	$(BIN)/python bench/stages.py
	$(BIN)/python bench/precision.py  # fp32 against bf16: the two stacked updates and both matmul rates

bench-all: install
	for b in bench/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) results
