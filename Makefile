# Quick start:  make demo   (set-up + synthetic world + OR-C2P + encoder stage + train + evaluate; about 40 min on a 2-core AMD EPYC with AVX512-BF16, README)
#               make test   (set-up + the test suite)
#               make lint   (ruff: the linter, then the formatter's check)
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup demo test test-fast lint figures bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	WANDB_MODE=offline $(PY) -m wild_drive.demo

# One worker per core (pytest-xdist), each on one thread (tests/conftest.py); a worker takes the next test when it
# is free, so the long end-to-end runs spread over both.
TEST_WORKERS ?= auto
test: $(STAMP)
	WANDB_MODE=offline $(PY) -m pytest -n $(TEST_WORKERS) --dist worksteal

# Everything but the slow end-to-end runs (CI runs them all).
test-fast: $(STAMP)
	WANDB_MODE=offline $(PY) -m pytest -n $(TEST_WORKERS) --dist worksteal -m "not slow"

# The folders ruff covers (pyproject.toml's [tool.ruff] holds the rules; the notebooks stay out, see there).
LINT_PATHS := src tests benchmarks scripts plugins
lint: $(STAMP)
	$(VENV)/bin/ruff check $(LINT_PATHS)
	$(VENV)/bin/ruff format --check $(LINT_PATHS)

# The docs' prediction pictures (docs/images/, the README's among them) redrawn from a checkpoint: CKPT is a .ckpt file
# or a training run's folder (its final checkpoint); the default is the demo's run.
CKPT ?= logs/demo/train
DATA_DIR ?= data
figures: $(STAMP)
	WANDB_MODE=offline $(PY) -m wild_drive.figures --ckpt '$(CKPT)' --data-dir '$(DATA_DIR)' --out docs/images

clean:
	rm -rf $(VENV) logs outputs multirun .pytest_cache .ruff_cache
