# The two set-up commands of the README's Quick start. Nothing else needs to be installed by hand.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
export NUMBA_CACHE_DIR := $(CURDIR)/.numba_cache

.PHONY: run test

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(VENV)/bin/python
	$(PY) -m pip install --quiet -e .
	touch $@

$(VENV)/.installed-dev: pyproject.toml | $(VENV)/bin/python
	$(PY) -m pip install --quiet -e ".[dev,dask,synth]"
	touch $(VENV)/.installed $@

## make run: create .venv if missing, install, run the main job on the embedded default scene
run: $(VENV)/.installed
	$(VENV)/bin/cnnchip run --out out/default

## make test: same environment plus dev extras, lint (ruff) and run the whole suite (fuzz corpus included)
test: $(VENV)/.installed-dev
	$(PY) -m ruff check .
	$(PY) -m pytest -n auto --maxprocesses 4 --dist loadfile
