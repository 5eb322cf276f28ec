# balancing_ros: the two commands a new machine needs are `make run` and `make test`.
# Both create .venv, install the pinned packages and build the interfaces when missing.

SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
BIN := $(VENV)/bin

.PHONY: run test lint format bench bootstrap clean

## run: bring the nodes up, optimise APR 20 case 1 with TLBO through ROS, record the bag, print the result
run:
	@tools/bootstrap.sh runtime
	@$(BIN)/balancing-run --launch

## test: lint, then the whole test suite
test:
	@tools/bootstrap.sh test
	@$(BIN)/ruff check . && $(BIN)/ruff format --check .
	@$(PY) -m pytest test

lint:
	@tools/bootstrap.sh test
	@$(BIN)/ruff check . && $(BIN)/ruff format --check .

format:
	@tools/bootstrap.sh test
	@$(BIN)/ruff format . && $(BIN)/ruff check --fix .

## bench: every benchmark; results in docs/ (see README)
bench:
	@tools/bootstrap.sh bench
	@for script in bench/*.py; do echo "== $$script"; $(PY) $$script || exit 1; done

bootstrap:
	@tools/bootstrap.sh test

clean:
	rm -rf $(VENV) build
