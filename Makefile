# make demo: set up .venv if missing, install, run the main job.
# make lint: ruff check, ruff format --check and mypy.
# make test: same set-up, then lint and the whole test suite (installs Chromium for the
# replay browser test if it is missing: scripts/ensure_chromium.sh, as root).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint clean chromium

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[test,ray,robots]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/oac-drake compare --scenarios all --controllers all --out results

chromium:
	bash scripts/ensure_chromium.sh

# The suite's processes (pytest-xdist): one per core; TEST_WORKERS=0 runs it in one.
# loadgroup keeps a module marked xdist_group (the local Ray clusters) on one worker.
TEST_WORKERS ?= auto

test: $(STAMP) chromium lint
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup

# mypy reads its settings (packages, strictness) from pyproject.toml.
lint: $(STAMP)
	$(BIN)/ruff check oac_drake tests examples
	$(BIN)/ruff format --check oac_drake tests examples
	$(BIN)/mypy

clean:
	rm -rf $(VENV) results .pytest_cache
