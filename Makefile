# markerflow. On a fresh machine, `make demo` or `make test` is the only command you need:
# each runs `setup` first (a .venv with pinned dependencies, then the model assets).
PYTHON ?= python3.11
VENV ?= .venv
BIN := $(VENV)/bin
INSTALLED := $(VENV)/.installed
ASSETS := models/assets/.verified
BENCH_OUT ?= bench-output

.PHONY: setup demo test lint bench clean

setup: $(INSTALLED) $(ASSETS)

$(INSTALLED): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip==26.3
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

$(ASSETS): models/manifest.toml $(INSTALLED)
	$(BIN)/markerflow models fetch
	mkdir -p $(dir $@) && touch $@

demo: setup
	$(BIN)/markerflow demo

lint: $(INSTALLED)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: setup lint
	$(BIN)/pytest

bench: setup
	mkdir -p $(BENCH_OUT)
	$(BIN)/markerflow bench accuracy --quick --json $(BENCH_OUT)/accuracy.json
	$(BIN)/python -m benchmarks.ik_speed

clean:
	rm -rf $(VENV) models/assets demo-output bench-output .pytest_cache .ruff_cache
