PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# torch and BLAS: one thread unless asked (two spinning OpenMP threads collapse on a shared core);
# `hexsitl train --threads auto` picks its own count, and the C side does not read this.
export OMP_NUM_THREADS ?= 1

.PHONY: install demo lint test bench clean

$(BIN)/hexsitl: pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[dev]'
	# MAVProxy (a real ground station for the SITL integration test) without its GUI stack (vtk, opencv)
	$(BIN)/python -m pip install -q --no-deps 'MAVProxy>=1.8.70' && $(BIN)/python -m pip install -q pyserial pynmeagps defusedxml
	touch $(BIN)/hexsitl

install: $(BIN)/hexsitl

demo: install
	$(BIN)/hexsitl demo --force

lint: install
	$(BIN)/ruff check .
	$(BIN)/mypy

test: install
	$(BIN)/python -m pytest -q

bench: install
	$(BIN)/python -m pip install -q -e '.[bench]' || echo "peer install failed; benchmarking hexsitl alone"
	$(BIN)/python benchmarks/bench_sim.py

clean:
	rm -rf $(VENV) build *.egg-info
