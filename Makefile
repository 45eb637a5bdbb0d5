# Two entry points for a newcomer: `make demo` and `make test`.
# `make demo DEMO_ARGS="--hands 48"` runs the demo on the paper's cohort size.
PYTHON    ?= python3
VENV      ?= .venv
BIN       := $(VENV)/bin
DEMO_ARGS ?=

.PHONY: demo test test-generic lint venv warmup clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# Each set-up ends with `cmcfit warmup`: the kernels are compiled here (about half a minute,
# once per cmcfit version and kernel source), not silently in the first fit.
$(VENV)/.installed: $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e .
	$(BIN)/cmcfit warmup
	touch $@

$(VENV)/.installed-test: $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[test]"
	$(BIN)/cmcfit warmup
	touch $@

# Compile the kernels again (after editing src/cmcfit/fitting/kernels/, say)
warmup: $(VENV)/.installed
	$(BIN)/cmcfit warmup

venv: $(VENV)/.installed

demo: $(VENV)/.installed
	$(BIN)/cmcfit demo $(DEMO_ARGS)

# One test process per core (pytest-xdist), each test file on one of them (its module
# fixtures are built once); `TEST_ARGS="-k golden"` narrows it, `TEST_ARGS="-n 0"` runs serially.
TEST_ARGS ?=
test: $(VENV)/.installed-test
	$(BIN)/python -m pytest -n auto --dist loadfile $(TEST_ARGS)

# The numerical tests as another CPU computes them: numba's portable x86-64 code (no AVX, no
# FMA), in a kernel cache of its own; they must hold within the reproducibility contract
# (docs/reproducibility.md). CI runs it after `make test`.
GENERIC_CACHE ?= $(or $(XDG_CACHE_HOME),$(HOME)/.cache)/cmcfit-generic
NUMERICAL_TESTS := tests/test_golden.py tests/test_kernels.py tests/test_admissible.py \
                   tests/test_reproducibility.py tests/test_cone.py
test-generic: $(VENV)/.installed-test
	NUMBA_CPU_NAME=generic CMCFIT_CACHE_DIR=$(GENERIC_CACHE) $(BIN)/cmcfit warmup
	NUMBA_CPU_NAME=generic CMCFIT_CACHE_DIR=$(GENERIC_CACHE) $(BIN)/python -m pytest -n auto --dist loadfile $(NUMERICAL_TESTS)

# ruff and mypy (the dev extra); not part of `make test`
lint: $(VENV)/.installed-test
	$(BIN)/python -m pip install --quiet -e ".[test,dev]"
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy src/cmcfit

clean:
	rm -rf $(VENV) build src/*.egg-info
