# balancing_ros: the two commands a new machine needs are `make run` and `make test`.
# Both create .venv, install the pinned packages and build the interfaces when missing.

SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
BIN := $(VENV)/bin

.PHONY: run test check lint format bench bootstrap clean

## run: bring the nodes up, optimise APR 20 case 1 with TLBO through ROS, record the bag, print the result
run:
	@tools/bootstrap.sh runtime
	@$(BIN)/balancing-run --launch

# Workers of the suite (pytest-xdist): most process tests wait on DDS and on their nodes, so a
# worker more than the cores keeps both busy; a test module stays on one worker (its module
# fixtures start once).
TEST_WORKERS ?= 3
CHECK_WORKERS ?= 2

## test: lint and type checks, then the whole test suite
test: lint
	@$(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile test

## check: the fast tier: lint, type checks and every test that starts no process
check: lint
	@$(PY) -m pytest -q -n $(CHECK_WORKERS) --dist worksteal -m "not processes and not stress" --fast-tier test

## lint: ruff, and mypy (the numerical core and the service strict, the rest checked)
lint:
	@tools/bootstrap.sh test
	@$(BIN)/ruff check . && $(BIN)/ruff format --check .
	@$(BIN)/mypy --cache-dir .mypy_cache/strict --strict --no-warn-return-any balancing_ros/models balancing_ros/optimizers balancing_ros/service
	@$(BIN)/mypy --cache-dir .mypy_cache/all balancing_ros balancing_dev

format:
	@tools/bootstrap.sh test
	@$(BIN)/ruff format . && $(BIN)/ruff check --fix .

BENCHES := apr20_published_designs puma560_table1_compare reproduce_table2 reproduce_table1 \
	peers puma560_front puma560_speed throughput load_model_node node_startup \
	exact_optimum urdf_speed urdf_springs_speed urdf_springs_compare run_path

## bench: every benchmark (about an hour on 2 cores); results in docs/ (see README)
bench:
	@tools/bootstrap.sh bench
	@for name in $(BENCHES); do echo "== bench/$$name.py"; $(PY) bench/$$name.py || exit 1; done

bootstrap:
	@tools/bootstrap.sh test

clean:
	rm -rf $(VENV) build
