# Quick start: `make demo` and `make test`. Both create .venv on first use.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
DEMO_SCENARIO ?= missions/fig12_terrain_3d.toml

.PHONY: demo test clean

$(BIN)/python:
	$(PYTHON) -c 'import sys; sys.exit("Python >= 3.11 is required") if sys.version_info < (3, 11) else None'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(VENV)/.installed-test: $(VENV)/.installed
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

demo: $(VENV)/.installed
	$(BIN)/uavpath-mission plan $(DEMO_SCENARIO) --seed 1 --out out/demo --upload sim --fly

test: $(VENV)/.installed-test
	HYPOTHESIS_PROFILE=derandomized $(BIN)/python -m pytest

clean:
	rm -rf $(VENV) out .pytest_cache .hypothesis
