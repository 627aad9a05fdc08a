# Two commands on a fresh machine: `make demo` and `make test`. Both bootstrap .venv.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
# torch from PyPI on Linux x86_64 is the CUDA build (its nvidia-* wheels add several GB).
# `make TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu` (or the variable in the
# environment) installs the CPU build from PyTorch's index instead; unset, pip's configured
# indexes decide.
TORCH_INDEX_URL ?=
TORCH_INDEX := $(if $(TORCH_INDEX_URL),--index-url $(TORCH_INDEX_URL),)

.PHONY: demo test test-all slow lint bench bench-test clean venv constraints

venv: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q $(TORCH_INDEX) torch==2.13.0
	$(BIN)/pip install -q -c constraints.txt -e '.[sim,rl,dev,perception,dist]'
	# Compile the belief's and the simulation's CPU kernels once (cached on disk; about
	# a minute and a quarter).
	$(BIN)/python -m hiddenkin.articulation.warmup
	$(BIN)/python -m hiddenkin.sim.warmup
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/hiddenkin demo --policy shipped --out runs/demo

# Slow tests are reported as skipped (with the reason) unless --run-slow is given.
test: $(STAMP)
	$(BIN)/python -m pytest -q --durations=15 tests

slow: $(STAMP)
	$(BIN)/python -m pytest -q --run-slow -m slow tests

test-all: $(STAMP)
	$(BIN)/python -m pytest -q --run-slow tests

# ruff (lint and format); the import contracts of pyproject.toml (import-linter: the layers,
# experiments above the package, no circle between the modules of a package); no circle
# between any two modules, through a package's __init__ too (grimp, tests/test_layers.py).
lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks experiments
	$(BIN)/ruff format --check src tests benchmarks experiments
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -q -p no:cacheprovider tests/test_layers.py -k circle

bench: $(STAMP)
	$(BIN)/hiddenkin bench belief
	$(BIN)/hiddenkin bench env

# The speed checks (tests marked bench): ratios measured side by side, on a quiet machine.
bench-test: $(STAMP)
	$(BIN)/python -m pytest -q --run-bench -m bench tests

clean:
	rm -rf $(VENV) runs .pytest_cache

# Record the versions of the current virtualenv (after the tests passed with them).
constraints: $(STAMP)
	{ sed -n '1,3p' constraints.txt; $(BIN)/pip freeze --exclude-editable \
	  | sed -E 's/\+[a-z0-9.]+$$//' | grep -v '^hiddenkin'; } > constraints.txt.new
	mv constraints.txt.new constraints.txt
