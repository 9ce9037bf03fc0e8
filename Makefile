# Everything from nothing into .venv: `make demo` runs the app, `make test` the tests, `make bench` the benchmarks,
# `make lint` ruff (its rules in pyproject.toml).
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# jsPsych for the exported browser experiment, at the versions package-lock.json pins (never copied into the repository).
JSPSYCH := node_modules/.package-lock.json

.PHONY: setup demo test bench lint clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	# The CPU wheel first: an open torch range would otherwise pull a multi-GB CUDA build.
	$(BIN)/pip install torch==2.13.0
	$(BIN)/pip install -e '.[test]'
	touch $(STAMP)

$(JSPSYCH): package.json package-lock.json
	npm ci --no-audit --no-fund

setup: $(STAMP) $(JSPSYCH)

demo: $(STAMP) $(JSPSYCH)
	$(BIN)/kinencode serve

# One worker per core (at most 4), each test file on one worker (its module fixtures computed once), one BLAS/torch
# thread per worker (tests/conftest.py).
test: $(STAMP) $(JSPSYCH)
	$(BIN)/python -m pytest -q -rs -n auto --maxprocesses 4 --dist loadfile

bench: $(STAMP)
	$(BIN)/kinencode bench --json bench.json

lint: $(STAMP)
	$(BIN)/ruff check kinencode app tests examples docs

clean:
	rm -rf $(VENV) node_modules
