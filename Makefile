# Two commands for a newcomer:  `make run` (install, build the FMU, run the main job)
# and `make test` (install, build the FMU, run the test suite).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install fmu run test lint bench clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

build/GearRotorBearing.fmu: $(STAMP) fmu_src/*.py fmu_src/*.c gearbox_fmu/*.py
	$(BIN)/python -m fmu_src build --dest build

build/HarmonicTorque.fmu: $(STAMP) fmu_src/*.py fmu_src/*.c cosim/sources.py cosim/wind.py cosim/build_sources.py
	$(BIN)/python -m cosim.build_sources --dest build

fmu: build/GearRotorBearing.fmu build/HarmonicTorque.fmu

run: fmu
	$(BIN)/gearbox-cosim reproduce --quick --out results

test: fmu
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

lint: $(STAMP)
	$(BIN)/ruff check gearbox_fmu fmu_src cosim tests benchmarks

bench: fmu
	$(BIN)/python benchmarks/bench_kernel.py
	$(BIN)/python benchmarks/bench_fmu_overhead.py
	$(BIN)/python benchmarks/bench_cold_start.py
	$(BIN)/python benchmarks/bench_cosim_accuracy.py
	$(BIN)/python benchmarks/bench_sweep_scale.py
	$(BIN)/python benchmarks/bench_sweep.py --points 86
	$(BIN)/python benchmarks/bench_orbits.py
	$(BIN)/python benchmarks/bench_map_split.py

clean:
	rm -rf build results
