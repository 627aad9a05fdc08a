# Two commands on a fresh machine: `make demo` and `make test`. Both bootstrap .venv.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl

.PHONY: demo test test-all slow lint bench clean venv

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# The CPU wheel of torch; an unpinned torch would pull a multi-GB CUDA build.
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[sim,rl,dev]'
	# Compile the belief's and the simulation's CPU kernels once (cached on disk; about
	# a minute and a quarter).
	$(BIN)/python -m hiddenkin.articulation.warmup
	$(BIN)/python -m hiddenkin.sim.warmup
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/hiddenkin demo --out runs/demo

# Slow tests are reported as skipped (with the reason) unless --run-slow is given.
test: $(STAMP)
	$(BIN)/python -m pytest -q tests

slow: $(STAMP)
	$(BIN)/python -m pytest -q --run-slow -m slow tests

test-all: $(STAMP)
	$(BIN)/python -m pytest -q --run-slow tests

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks

bench: $(STAMP)
	$(BIN)/hiddenkin bench belief
	$(BIN)/hiddenkin bench env

clean:
	rm -rf $(VENV) runs .pytest_cache
