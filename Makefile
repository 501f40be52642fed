# linestyle — every target builds what it needs from nothing.
#   make demo    runtime only (no torch): renders a bundled shot into out/demo/
#   make test    runtime + training + studio + dev extras, then the test suite (not the slow tests)
#   make bench   the benchmarks in bench/ (tables of medians and ratios)
#   make test-blender   the Blender extension's tests, in a Python 3.13 venv with bpy (slow)
#   make blender-extension   the installable Blender extension zip (with wheels) in dist/
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip --disable-pip-version-check -q
RUNTIME_VENV := .venv-runtime
RPY := $(RUNTIME_VENV)/bin/python
MIN_VENV := .venv-min
MPY := $(MIN_VENV)/bin/python
# torch is installed alone and pinned first: an unpinned torch would pull a multi-GB CUDA build.
TORCH := torch==2.13.0

.PHONY: demo test test-min test-slow test-blender blender-extension bench bench-blender lint format docs clean

# Blender: the `bpy` module from PyPI runs only on the Python that Blender ships (3.13 for 5.3).
# The first Python 3.13 that runs: on PATH, else a pyenv-installed 3.13 (CI images keep it there;
# pyenv's shim on PATH refuses when 3.13 is not the selected version).
BLENDER_PYTHON ?= $(or $(shell for p in python3.13 $$(pyenv root 2>/dev/null)/versions/3.13*/bin/python3.13; do $$p -c 'import sys; assert sys.version_info[:2] == (3, 13)' 2>/dev/null && { command -v $$p; break; }; done),python3.13)
BPY := bpy==5.3.0
BLENDER_VENV ?= .venv-blender
BLPY := $(BLENDER_VENV)/bin/python
# The SDK's runtime dependencies without usd-core (Blender's own pxr is used) and numpy (bpy's).
BLENDER_REQS = $(shell $(BLENDER_PYTHON) -c "import sys; sys.path.insert(0, 'integrations/blender'); import build_extension as b; print(' '.join(repr(r) for r in b.runtime_requirements()))" 2>/dev/null)

$(VENV)/.installed: pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip
	$(PIP) install $(TORCH)
	$(PIP) install -e '.[train,studio,dev]'
	@touch $@

$(RUNTIME_VENV)/.installed: pyproject.toml
	@test -x $(RPY) || $(PYTHON) -m venv $(RUNTIME_VENV)
	$(RPY) -m pip --disable-pip-version-check -q install --upgrade pip
	$(RPY) -m pip --disable-pip-version-check -q install -e '.[usd]'
	@touch $@

# The declared floors: the lowest version of every runtime dependency (.ci/constraints-min.txt,
# equal to pyproject.toml's floors — a test holds them equal), installed from the built wheel.
$(MIN_VENV)/.installed: pyproject.toml .ci/constraints-min.txt
	@test -x $(MPY) || $(PYTHON) -m venv $(MIN_VENV)
	$(MPY) -m pip --disable-pip-version-check -q install --upgrade pip
	$(MPY) -m pip --disable-pip-version-check -q install -c .ci/constraints-min.txt '.[usd]' pytest pytest-timeout
	@touch $@

demo: $(RUNTIME_VENV)/.installed
	$(RPY) examples/demo.py

test: $(VENV)/.installed
	$(PY) -m pytest -q
	@$(BLENDER_PYTHON) -c "" 2>/dev/null \
	  && echo "note: the Blender extension's tests are not part of this run: make test-blender" \
	  || echo "note: the Blender extension's tests were skipped: $(BLENDER_PYTHON) not found (make test-blender needs Python 3.13; set BLENDER_PYTHON=...)"

# Runs from tests/ against the installed wheel (not the checkout): renders the test shot at the floors.
test-min: $(MIN_VENV)/.installed
	cd tests && LINESTYLE_TEST_MIN=1 ../$(MPY) -m pytest -q -p no:cacheprovider --rootdir=. -c /dev/null farm/test_min_floors.py

test-slow: $(VENV)/.installed
	$(PY) -m pytest -q -m slow

$(BLENDER_VENV)/.installed: pyproject.toml
	@test -x $(BLPY) || $(BLENDER_PYTHON) -m venv $(BLENDER_VENV)
	$(BLPY) -m pip --disable-pip-version-check -q install --upgrade pip
	$(BLPY) -m pip --disable-pip-version-check -q install $(BPY) $(BLENDER_REQS) pytest pytest-timeout
	@touch $@

# The SDK is used from this checkout (PYTHONPATH), never pip-installed: its wheel requires usd-core.
test-blender:
	@if ! $(BLENDER_PYTHON) -c "import sys; assert sys.version_info[:2] == (3, 13)" 2>/dev/null; then \
	  echo "test-blender: skipped, no Python 3.13 at '$(BLENDER_PYTHON)' (bpy 5.3 runs on Python 3.13 only; set BLENDER_PYTHON=...)"; \
	  exit 0; fi; \
	$(MAKE) --no-print-directory $(BLENDER_VENV)/.installed && \
	PYTHONPATH=sdk OMP_NUM_THREADS=2 $(BLPY) -m pytest tests/blender -m slow -q -rs

blender-extension:
	$(BLENDER_PYTHON) integrations/blender/build_extension.py -o dist

bench-blender:
	@$(MAKE) --no-print-directory $(BLENDER_VENV)/.installed
	PYTHONPATH=sdk OMP_NUM_THREADS=2 $(BLPY) bench/bench_blender.py

bench: $(VENV)/.installed
	@set -e; for b in bench/bench_*.py; do echo "== $$b"; $(PY) $$b; done

lint: $(VENV)/.installed
	$(PY) -m ruff check sdk training export tests bench examples integrations
	$(PY) -m ruff format --check sdk training export tests bench examples integrations

format: $(VENV)/.installed
	$(PY) -m ruff format sdk training export tests bench examples integrations

docs: $(VENV)/.installed
	$(PY) docs/api/build.py docs/api

clean:
	rm -rf out build dist *.egg-info .pytest_cache .ruff_cache
