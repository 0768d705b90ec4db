# make test: create .venv, install morphid with its test extras, lint, run the suite.
# make demo: the main job on embedded defaults (grows with the pipeline).
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
DEMO_HOME ?= $(CURDIR)/.morphid-demo

.PHONY: test lint format test-cluster demo bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 11), "morphid needs Python 3.11 (PyBullet wheels)"'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $@

test: lint
	$(BIN)/python -m pytest -q --durations=25  # the slowest tests named, to keep the suite short

# ruff's rules and format live in pyproject.toml; `make format` applies both.
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

# Only the two-node Ray cluster test (deploy/local-cluster.sh); `make test` runs it too.
test-cluster: $(STAMP)
	$(BIN)/python -m pytest -q -m cluster

demo: $(STAMP)
	$(BIN)/morphid demo --home $(DEMO_HOME)

bench: $(STAMP)
	$(BIN)/python bench/robot.py

clean:
	rm -rf $(VENV) $(DEMO_HOME) .pytest_cache
