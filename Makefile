# The two commands: `make demo` (the main job) and `make test` (the whole suite). Both set up first.
VENV := .venv
BIN := $(VENV)/bin
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl
export OMP_WAIT_POLICY ?= PASSIVE  # spinning OpenMP workers starve everything else on 2 cores

.PHONY: setup test lint demo bench clean

setup:
	@bash scripts/setup.sh

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	$(BIN)/python -m pytest

demo: setup
	rm -rf demo_out  # regenerated each run
	$(BIN)/legs mission "get a stain remover spray" --scene kitchen --out demo_out \
	  || echo "make demo: the mission did not succeed; demo_out/report.md says why"

bench: setup
	$(BIN)/python -m pytest -m slow -s tests benchmarks

clean:
	rm -rf $(VENV) demo_out .pytest_cache .ruff_cache
