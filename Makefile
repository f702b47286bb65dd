# Two commands set everything up: `make train` and `make test`. Each creates .venv on first use with
# the versions pinned in constraints.txt and skips the install when nothing changed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
EXTRAS := dev,vmas,bench,video,sweep,dashboard
RECIPE ?= quickstart
export SDL_VIDEODRIVER ?= dummy
export MPLBACKEND ?= Agg

.PHONY: help venv train test lint format docs lock clean

help:
	@echo "make train   train the quickstart recipe (RECIPE=... to choose another)"
	@echo "make test    run the whole test suite, docstring examples included"
	@echo "make lint    ruff format check and lint"
	@echo "make docs    regenerate docs/recipes.md and docs/commands.md from the code"

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[$(EXTRAS)]"
	@touch $(STAMP)

venv: $(STAMP)

train: $(STAMP)
	$(BIN)/marl-gn train $(RECIPE)

test: $(STAMP)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff format --check .
	$(BIN)/ruff check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

docs: $(STAMP)
	$(BIN)/python -m marl_gn.config.docs > docs/recipes.md
	$(BIN)/python -m marl_gn.cli_reference > docs/commands.md

lock: $(STAMP)
	@{ head -n 2 constraints.txt; $(BIN)/python -m pip freeze --exclude-editable; } > constraints.new
	@mv constraints.new constraints.txt

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
