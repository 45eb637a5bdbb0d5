# Two entry points for a newcomer: `make demo` and `make test`.
# `make demo DEMO_ARGS="--hands 48"` runs the demo on the paper's cohort size.
PYTHON    ?= python3
VENV      ?= .venv
BIN       := $(VENV)/bin
DEMO_ARGS ?=

.PHONY: demo test lint venv clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(VENV)/.installed-test: $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $@

venv: $(VENV)/.installed

demo: $(VENV)/.installed
	$(BIN)/cmcfit demo $(DEMO_ARGS)

test: $(VENV)/.installed-test
	$(BIN)/python -m pytest

# ruff and mypy (the dev extra); not part of `make test`
lint: $(VENV)/.installed-test
	$(BIN)/python -m pip install --quiet -e ".[test,dev]"
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy src/cmcfit

clean:
	rm -rf $(VENV) build src/*.egg-info
