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

# The skill and behaviour tests drive fake robots in real time: sleep-bound (~0.1 core each), so four
# run at once (340 -> 100 s). The rest runs one test at a time: hardware timing tests (heartbeats,
# watchdogs) must not share the two cores with other tests.
REALTIME_TESTS := tests/test_find_object.py tests/test_behaviors.py
test: lint
	$(BIN)/python -m pytest -n 4 $(REALTIME_TESTS)
	$(BIN)/python -m pytest $(addprefix --ignore=,$(REALTIME_TESTS))

demo: setup
	rm -rf demo_out  # regenerated each run
	$(BIN)/legs mission "get a stain remover spray" --scene kitchen --out demo_out \
	  || echo "make demo: the mission did not succeed; demo_out/report.md says why"

bench: setup
	$(BIN)/python -m pytest -m slow -s tests benchmarks

clean:
	rm -rf $(VENV) demo_out .pytest_cache .ruff_cache
