# Set-up and the standing jobs. Everything runs from .venv, created on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The exact pin takes the local CPU wheel; anything looser can pull a multi-GB CUDA build.
TORCH_PIN := torch==2.13.0
EXAMPLE := examples/inverted_pendulum.json
PROPS := examples/inverted_pendulum.props.toml

.PHONY: setup demo tour images test lint typecheck check bench graphviz chromium clean

$(STAMP): pyproject.toml
	@echo "$(PYTHON) -m venv $(VENV)"
	@$(PYTHON) -m venv $(VENV) || { echo "'$(PYTHON) -m venv' failed: install Python's venv module (Debian/Ubuntu: apt-get install python3-venv) or set PYTHON=/path/to/python3.11"; rm -rf $(VENV); exit 1; }
	$(BIN)/python -m pip install --quiet "$(TORCH_PIN)" -e ".[train,envs,sumo,sklearn,studio,sweep,dev]"
	touch $(STAMP)

# graphviz's `dot` renders SVG/PNG; installed with apt when we are root, else explained.
graphviz:
	@if command -v dot >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "installing graphviz (dot) with apt-get"; \
	  (apt-get update -qq && apt-get install -y -qq --no-install-recommends graphviz >/dev/null) \
	    || echo "note: apt-get could not install graphviz; SVG/PNG rendering will be unavailable"; \
	else \
	  echo "note: graphviz's dot is missing; to render SVG/PNG install it (Debian/Ubuntu: sudo apt-get install graphviz)"; \
	fi

# Debian's chromium for the studio's and the report's browser tests (Playwright drives
# /usr/bin/chromium; it never downloads a browser of its own); installed with apt when root.
chromium:
	@if command -v chromium >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "installing chromium with apt-get"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	    --no-install-recommends chromium fonts-dejavu-core >/dev/null) \
	    || echo "note: apt-get could not install chromium; the browser tests will be skipped"; \
	else \
	  echo "note: chromium is missing; the browser tests are skipped (Debian/Ubuntu: sudo apt-get install chromium)"; \
	fi

setup: $(STAMP) graphviz chromium

DEMO := build/demo
# At most this many SAC steps; training stops once a validation evaluation balances the
# pole for whole episodes (bench/results/train_recipe.md: how long that took). The demo's
# summary says what return it reached.
DEMO_STEPS ?= 20000
POINT := cart_position=0.1,pole_angle=0.05,cart_velocity=0,pole_angular_velocity=0.5
TOUR := build/tour

# The whole pipeline: train an ICCT on icct/InvertedPendulum-v5, export, render, bound,
# verify, generate C and Python and check them bit for bit against the IR.
demo: setup
	rm -rf $(DEMO)
	$(BIN)/icct demo --steps $(DEMO_STEPS) -o $(DEMO)

# Every command one by one on the shipped, hand-written example policy (no training).
tour: setup
	@mkdir -p $(TOUR)
	$(BIN)/icct info $(EXAMPLE)
	$(BIN)/icct eval $(EXAMPLE) --input $(POINT)
	$(BIN)/icct eval $(EXAMPLE) --input $(POINT) --json
	$(BIN)/icct prune $(EXAMPLE) --domain pole_angle=0.02:0.2 -o $(TOUR)/pendulum_pruned.json
	$(BIN)/icct info $(TOUR)/pendulum_pruned.json
	$(BIN)/icct specialize examples/lane_change.json --fix driver_style=0.5 --prune -o $(TOUR)/lane_change_person.json
	$(BIN)/icct info $(TOUR)/lane_change_person.json --json
	$(BIN)/icct bounds $(EXAMPLE)
	$(BIN)/icct robustness $(EXAMPLE) --point $(POINT) --allowed force=0:
	$(BIN)/icct switching $(EXAMPLE) --top 3
	@if command -v dot >/dev/null 2>&1; then \
	  $(BIN)/icct render $(EXAMPLE) --format svg --highlight $(POINT) -o $(TOUR)/pendulum.svg \
	    && echo "wrote $(TOUR)/pendulum.svg"; \
	else echo "skipping the SVG: graphviz's dot is missing"; fi
	$(BIN)/icct render $(EXAMPLE) --format paragraph
	$(BIN)/icct codegen $(EXAMPLE) --lang c --prefix pendulum -o $(TOUR)
	cc -std=c99 -Wall -Wextra -pedantic -O2 -I$(TOUR) -o $(TOUR)/run_pendulum \
	  examples/run_pendulum_controller.c $(TOUR)/pendulum.c -lm
	$(TOUR)/run_pendulum 0.1 0.05 0 0.5
	$(BIN)/icct closed-loop $(EXAMPLE) examples/cartpole_plant.toml \
	  --init cart_position=-0.05:0.05,pole_angle=-0.02:0.02,cart_velocity=-0.05:0.05,pole_angular_velocity=-0.05:0.05 \
	  --safe "-0.2 <= pole_angle <= 0.2" --horizon 20
	@# The example property file has violated properties on purpose: exit status 1 is expected.
	$(BIN)/icct verify $(EXAMPLE) $(PROPS) --json $(TOUR)/verify.json --junit $(TOUR)/verify.xml; \
	  test $$? -eq 1

# The README's pictures, drawn from the shipped examples.
images: setup
	@mkdir -p docs/images
	$(BIN)/icct render $(EXAMPLE) --format svg --highlight $(POINT) -o docs/images/inverted_pendulum.svg
	$(BIN)/icct render $(EXAMPLE) --format png --highlight $(POINT) -o docs/images/inverted_pendulum.png
	$(BIN)/icct render examples/lane_change.json --format svg -o docs/images/lane_change.svg
	$(BIN)/icct render examples/lane_change.json --format png -o docs/images/lane_change.png

test: setup
	$(BIN)/python -m pytest

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck: setup
	$(BIN)/mypy

# What CI runs: lint, types, then the whole suite.
check: lint typecheck test

bench: setup
	$(BIN)/python bench/ir_eval.py
	$(BIN)/python bench/verify_speed.py
	$(BIN)/python bench/codegen.py
	$(BIN)/python bench/leaf_arrays.py

clean:
	rm -rf $(VENV) build .pytest_cache .ruff_cache .hypothesis
