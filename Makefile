# cellmesh developer entry points. `make demo` and `make test` work on a fresh clone with only the
# Rust and Python toolchains installed: they create .venv, install pinned dependencies, build the
# native module with maturin and run.

SHELL := /bin/bash
.DEFAULT_GOAL := help

# Python 3.13 (dolfinx and Blender wheels need >= 3.12): pyenv's 3.13 first, then PATH.
PYTHON_BOOT ?= $(shell ls -d $$HOME/.pyenv/versions/3.13*/bin/python3.13 2>/dev/null | sort -V | tail -n 1)
ifeq ($(strip $(PYTHON_BOOT)),)
PYTHON_BOOT := $(shell command -v python3.13 2>/dev/null || command -v python3.12 2>/dev/null)
endif

VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
BUILD_STAMP := $(VENV)/.build-stamp
export CARGO_TERM_COLOR := never
export PYO3_PYTHON := $(abspath $(PY))
DEMO_OUT ?= demo-output

.PHONY: help venv build demo test test-rust test-python bench clean

help:
	@echo "make demo   set up .venv, build, run the main job on a bundled example"
	@echo "make test   set up .venv, build, run all Rust and Python tests"
	@echo "make bench  run the benchmarks (prints ratios against the baselines)"

$(STAMP): requirements/dev.txt pyproject.toml
	@if [ -z "$(PYTHON_BOOT)" ]; then \
	  echo "cellmesh needs Python 3.13 (or 3.12): none found in ~/.pyenv/versions/3.13*/bin or on PATH." >&2; \
	  echo "Install it (e.g. 'pyenv install 3.13') or run 'make PYTHON_BOOT=/path/to/python3.13 ...'." >&2; \
	  exit 1; fi
	@echo "== creating $(VENV) with $(PYTHON_BOOT)"
	@test -x $(PY) || $(PYTHON_BOOT) -m venv $(VENV)
	@$(PY) -m pip install --quiet --disable-pip-version-check --upgrade pip
	@$(PY) -m pip install --quiet --disable-pip-version-check -r requirements/dev.txt
	@touch $@

venv: $(STAMP)

# Cargo decides what to rebuild; maturin installs the module into .venv in editable mode.
build: $(STAMP)
	@echo "== building cellmesh (maturin develop --release; log in $(VENV)/maturin.log)"
	@VIRTUAL_ENV=$(abspath $(VENV)) PATH=$(abspath $(VENV))/bin:$$PATH \
	  $(VENV)/bin/maturin develop --release > $(VENV)/maturin.log 2>&1 \
	  || { cat $(VENV)/maturin.log; echo "maturin develop failed (see above)" >&2; exit 1; }
	@$(PY) -c "import cellmesh; print('== cellmesh', cellmesh.__version__, 'ready in $(VENV)')"

demo: build
	@$(VENV)/bin/python -m cellmesh.demo --out $(DEMO_OUT)

test: build
	@echo "== cargo test"
	cargo test --workspace --exclude cellmesh-py --quiet
	@echo "== pytest"
	$(PY) -m pytest -q tests

test-rust:
	cargo test --workspace --exclude cellmesh-py

bench: build
	$(PY) bench/bench_info.py
	$(PY) bench/bench_gamer_recipe.py
	$(PY) bench/sweep_gamer_recipe.py

clean:
	rm -rf $(VENV) target $(DEMO_OUT)
