# Two commands do everything on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench figures lint clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/momentvs demo

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py --out bench.json
	$(BIN)/python figures/bench_table.py bench.json --out docs/bench.md

figures: $(STAMP)
	$(BIN)/python figures/convergence.py --out docs/convergence.md
	$(BIN)/python figures/cleaning.py --out docs/cleaning.md
	$(BIN)/python figures/own_setup.py --out docs/own_setup.md
	$(BIN)/python figures/capture.py --out docs/capture.md
	$(BIN)/python figures/depth_plane.py --out docs/depth_plane.md
	$(BIN)/python figures/coverage_colour.py --out docs/coverage_colour.md
	$(BIN)/python figures/dnn_activation.py --out docs/dnn_activation.md
	$(BIN)/python figures/pipeline_marker.py --out docs/pipeline_marker.md
	$(BIN)/python figures/cnn_vs_mlp.py --out docs/cnn_vs_mlp.md --budget-min 10

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks figures
	$(BIN)/ruff format --check src tests benchmarks figures

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info .pytest_cache
