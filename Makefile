# lap3 - all set-up is done by these targets; nothing is installed by hand.
#   make demo   create .venv, install lap3, run the synthetic demo (table + PNG plots)
#   make test   create .venv, install lap3 with dev tools, run ruff, mypy and the test suite
#   make bench  run the synthetic benchmark against pycma and nevergrad (slow)
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
export OMP_NUM_THREADS := 1
export OPENBLAS_NUM_THREADS := 1
export MKL_NUM_THREADS := 1

.PHONY: demo test lint bench clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[dev,plots]"
	touch $@

$(BIN)/.installed-bench: $(BIN)/.installed
	$(BIN)/python -m pip install -q -e ".[bench]"
	touch $@

demo: $(BIN)/.installed
	$(BIN)/lap3 bench synthetic-small --trials 3
	$(BIN)/lap3 report synthetic-small

lint: $(BIN)/.installed
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy

test: lint
	$(BIN)/pytest

bench: $(BIN)/.installed-bench
	$(BIN)/python benchmarks/bench_synthetic.py

clean:
	rm -rf $(VENV) lap3_results.sqlite* lap3_out .pytest_cache .mypy_cache .ruff_cache
