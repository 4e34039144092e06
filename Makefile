# Quick start:  make demo   (set-up + synthetic world + OR-C2P + encoder stage + train + evaluate; about 40 min on a 2-core AMD EPYC with AVX512-BF16, README)
#               make test   (set-up + the test suite)
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup demo test test-fast bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	WANDB_MODE=offline $(PY) -m wild_drive.demo

test: $(STAMP)
	WANDB_MODE=offline $(PY) -m pytest

# Everything but the slow end-to-end runs (CI runs them all).
test-fast: $(STAMP)
	WANDB_MODE=offline $(PY) -m pytest -m "not slow"

clean:
	rm -rf $(VENV) logs outputs multirun .pytest_cache
