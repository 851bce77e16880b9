# Set-up and the two main commands. `make demo` runs the main job, `make test` the tests (ruff,
# the layer contracts of pyproject.toml with import-linter, pytest);
# both create .venv (Python ≥ 3.11) and install hrca into it first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup system browser demo test lint bench fuzz lasa soak clean

setup: system $(STAMP)

# Headless rendering needs libEGL (or OSMesa), pyrealsense2 needs libusb; install them from
# Debian when missing and root.
system:
	@if ! ldconfig -p | grep -q 'libEGL_mesa.so\|libOSMesa.so' || ! ldconfig -p | grep -q 'libusb-1.0.so'; then \
		if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
			apt-get update -qq && apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6 libusb-1.0-0 >/dev/null; \
		else \
			echo "warning: no libEGL or libOSMesa; install libegl1 (or libosmesa6) to render"; \
		fi; \
	fi

# The panel's browser test drives Debian's Chromium through Playwright (never a downloaded
# browser).
browser:
	@if [ ! -x /usr/bin/chromium ]; then \
		if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
			apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; \
		else \
			echo "warning: no /usr/bin/chromium; install Debian's chromium for the panel's browser test"; \
		fi; \
	fi

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' || \
		{ echo "hrca needs Python >= 3.11; set PYTHON=python3.11"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,lasa,panel,rerun]'
	touch $@

demo: setup
	$(BIN)/hrca demo --out out

test: setup browser
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports
	$(BIN)/python -m pytest

lint: setup
	$(BIN)/ruff check . && $(BIN)/ruff format --check . && $(BIN)/lint-imports

bench: setup
	$(BIN)/python -m pip install --quiet -e '.[test,lasa,bench]'
	$(BIN)/python benchmarks/dmp_vs_peers.py
	$(BIN)/python benchmarks/sim_speed.py
	$(BIN)/python benchmarks/ktc_step.py
	$(BIN)/python benchmarks/vision_speed.py
	$(BIN)/python benchmarks/localization_accuracy.py

# Fuzz the readers of untrusted bytes and files (fuzz/, atheris), FUZZ_TIME seconds per target,
# one target after another; prints each one's executions, seconds, corpus size and crashes.
FUZZ_TIME ?= 120

fuzz: setup
	$(BIN)/python -m pip install --quiet -e '.[test,lasa,panel,rerun,fuzz]'
	$(BIN)/python fuzz/run_all.py --time $(FUZZ_TIME)

lasa: setup
	$(BIN)/hrca lasa

# The control loop for SOAK_MINUTES against the protocol twin (hrca twin-server on loopback),
# F/T streaming and recording on; figures in out/soak/results.json (docs/reliability.md).
SOAK_MINUTES ?= 10
soak: setup
	@$(BIN)/hrca twin-server --config configs/twin-cell.toml > /tmp/hrca-soak-server.log 2>&1 & \
	server=$$!; sleep 10; \
	$(BIN)/hrca experiment soak --config configs/twin-cell.toml --minutes $(SOAK_MINUTES) \
		--out out/soak; status=$$?; kill -TERM $$server; wait $$server; exit $$status

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache
