# Set-up and the two main commands. `make demo` runs the main job, `make test` the tests;
# both create .venv (Python ≥ 3.11) and install hrca into it first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup demo test lint bench lasa clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' || \
		{ echo "hrca needs Python >= 3.11; set PYTHON=python3.11"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,lasa]'
	touch $@

demo: setup
	$(BIN)/hrca demo --out out

test: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest

lint: setup
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

bench: setup
	$(BIN)/python -m pip install --quiet -e '.[test,lasa,bench]'
	$(BIN)/python benchmarks/dmp_vs_peers.py

lasa: setup
	$(BIN)/hrca lasa

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache
