# markerflow. On a fresh machine, `make demo` or `make test` is the only command you need:
# each runs `setup` first (a .venv with pinned dependencies, then the model assets).
PYTHON ?= python3.11
VENV ?= .venv
BIN := $(VENV)/bin
INSTALLED := $(VENV)/.installed
# Optional dependencies: `dev` (tests, lint, torch for training); the Docker image sets none.
EXTRAS ?= dev
ASSETS := models/assets/.verified
BENCH_OUT ?= bench-output
WEB := services/dashboard/web
DASHBOARD := services/dashboard/static/index.html

.PHONY: setup demo test lint bench bench-enhancers clean train-enhancer

setup: $(INSTALLED) $(ASSETS) $(DASHBOARD)

$(INSTALLED): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip==26.3
	$(BIN)/python -m pip install --quiet -e '$(if $(EXTRAS),.[$(EXTRAS)],.)'
	touch $@

# The converter is a prerequisite too: a new converter version re-converts the TFLite models.
$(ASSETS): models/manifest.toml pipeline/pose/tflite_onnx.py pipeline/pose/conversions.py $(INSTALLED)
	$(BIN)/markerflow models fetch
	mkdir -p $(dir $@) && touch $@

# The dashboard's front end: three.js from npm (pinned by package-lock.json), no CDN.
$(WEB)/node_modules/.package-lock.json: $(WEB)/package-lock.json
	cd $(WEB) && npm ci --no-audit --no-fund

$(DASHBOARD): $(WEB)/node_modules/.package-lock.json $(shell find $(WEB)/src $(WEB)/index.html $(WEB)/styles.css $(WEB)/build.mjs -type f 2>/dev/null)
	cd $(WEB) && npm run build

# The main job end to end on the embedded service (API + a queued worker), over REST: first
# the real Pose2Sim sample (four videos, installed by setup) with the real pose model, then a
# synthetic two-camera session compared with its truth; last the dashboard's URL and a token.
# `make demo KEEP=1` keeps the server (and the dashboard) up until Ctrl-C; PORT=N moves it.
demo: setup
	$(BIN)/markerflow demo --service $(if $(KEEP),--keep,) $(if $(PORT),--port $(PORT),)

lint: $(INSTALLED)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: setup lint
	$(BIN)/pytest

bench: setup
	mkdir -p $(BENCH_OUT)
	$(BIN)/markerflow bench accuracy --quick --json $(BENCH_OUT)/accuracy.json
	$(BIN)/python -m benchmarks.ik_speed

# Train our own marker enhancer: data synthesis, training, ONNX export, evaluation.
# PRESET=small fits a 2-core CPU in under 45 minutes; PRESET=full is sized for a GPU.
PRESET ?= small
TRAIN_OUT ?= training-output
CMU_C3D := $(wildcard ../shared/mocap/cmu/*.c3d)
train-enhancer: setup
	$(BIN)/markerflow train run --preset $(PRESET) --out $(TRAIN_OUT)/$(PRESET) $(foreach f,$(CMU_C3D),--c3d $(f))

# Every registered enhancer side by side (synthetic, placements, the real sample and, where
# ../shared/mocap/cmu exists, real marker-based motion).
bench-enhancers: setup
	mkdir -p $(BENCH_OUT)
	$(BIN)/markerflow bench enhancers $(foreach f,$(CMU_C3D),--c3d $(f)) --json $(BENCH_OUT)/enhancers.json

clean:
	rm -rf $(VENV) models/assets demo-output bench-output .pytest_cache .ruff_cache \
		services/dashboard/static $(WEB)/node_modules tests/artifacts training-output
