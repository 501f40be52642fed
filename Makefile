# linestyle — every target builds what it needs from nothing.
#   make demo    runtime only (no torch): renders a bundled shot into out/demo/
#   make test    runtime + training + studio + dev extras, then the test suite (not the slow tests)
#   make bench   the benchmarks in bench/ (tables of medians and ratios)
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip --disable-pip-version-check -q
RUNTIME_VENV := .venv-runtime
RPY := $(RUNTIME_VENV)/bin/python
# torch is installed alone and pinned first: an unpinned torch would pull a multi-GB CUDA build.
TORCH := torch==2.13.0

.PHONY: demo test test-slow bench lint format clean

$(VENV)/.installed: pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip
	$(PIP) install $(TORCH)
	$(PIP) install -e '.[train,studio,dev]'
	@touch $@

$(RUNTIME_VENV)/.installed: pyproject.toml
	@test -x $(RPY) || $(PYTHON) -m venv $(RUNTIME_VENV)
	$(RPY) -m pip --disable-pip-version-check -q install --upgrade pip
	$(RPY) -m pip --disable-pip-version-check -q install -e .
	@touch $@

demo: $(RUNTIME_VENV)/.installed
	$(RPY) examples/demo.py

test: $(VENV)/.installed
	$(PY) -m pytest -q

test-slow: $(VENV)/.installed
	$(PY) -m pytest -q -m slow

bench: $(VENV)/.installed
	@set -e; for b in bench/bench_*.py; do echo "== $$b"; $(PY) $$b; done

lint: $(VENV)/.installed
	$(PY) -m ruff check sdk training export tests bench examples
	$(PY) -m ruff format --check sdk training export tests bench examples

format: $(VENV)/.installed
	$(PY) -m ruff format sdk training export tests bench examples

clean:
	rm -rf out build dist *.egg-info .pytest_cache .ruff_cache
