# lap3 - all set-up is done by these targets; nothing is installed by hand.
#   make demo   create .venv, install lap3, plan MazeS3 (seed 0) with LaP3: success, return,
#               time, and the path picture lap3_out/MazeS3_seed0.png
#   make demo-synthetic  the synthetic table demo (table + PNG curves)
#   make test   create .venv, install lap3 with dev tools and every extra the tests use, run
#               ruff, mypy and the whole test suite (a test skipped for a missing extra fails)
#   make bench  run the synthetic benchmark against pycma and nevergrad (slow)
#   make toolchain  install LLVM 19 (clang, opt, llc) and valgrind for the compiler task, with
#               apt-get, when they are missing (run as root, or with sudo available)
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
export OMP_NUM_THREADS := 1
export OPENBLAS_NUM_THREADS := 1
export MKL_NUM_THREADS := 1

.PHONY: demo demo-synthetic test lint bench bench-nav bench-minigrid toolchain clean

# Installed without their pinned (old) dependencies: the MOSES data of the molecule task, and
# GuacaMol, the tests' reference for the molecule objectives (its scoring runs on RDKit alone).
NODEPS := molsets==0.3.1 guacamol==0.5.5

# The compiler task's programs (docs/tasks.md §9); installed only when one is missing.
TOOLS := clang-19 opt-19 llc-19 valgrind
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[dev,plots]"
	$(BIN)/python -m pip install -q --no-deps $(NODEPS)
	touch $@

$(BIN)/.installed-bench: $(BIN)/.installed
	$(BIN)/python -m pip install -q -e ".[bench]"
	touch $@

demo: $(BIN)/.installed
	mkdir -p lap3_out
	$(BIN)/lap3 plan MazeS3 --seed 0 --preset recommended --progress --out lap3_out/MazeS3_seed0.png

demo-synthetic: $(BIN)/.installed
	$(BIN)/lap3 bench synthetic-small --trials 3
	$(BIN)/lap3 report synthetic-small

lint: $(BIN)/.installed
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy

# LAP3_REQUIRE_EXTRAS=1: a test that importorskip would skip for a missing module fails instead
# (tests/conftest.py), so CI cannot pass with an extra silently missing.
test: lint toolchain
	LAP3_REQUIRE_EXTRAS=1 $(BIN)/pytest

toolchain:
	@missing=""; for t in $(TOOLS); do command -v $$t >/dev/null 2>&1 || missing="$$missing $$t"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing the compiler toolchain (missing:$$missing)"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq clang-19 llvm-19 valgrind >/dev/null; \
	fi

bench: $(BIN)/.installed-bench
	$(BIN)/python benchmarks/bench_synthetic.py

bench-nav: $(BIN)/.installed
	$(BIN)/python benchmarks/bench_nav.py --seeds 64

bench-minigrid: $(BIN)/.installed
	$(BIN)/python benchmarks/bench_minigrid.py --seeds 64

clean:
	rm -rf $(VENV) lap3_results.sqlite* lap3_out .pytest_cache .mypy_cache .ruff_cache
