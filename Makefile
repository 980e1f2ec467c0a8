# delaysyn: the two commands a user needs are `make install` and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: install test lint bench fuzz clean

install:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e '.[dev]'

test:
	$(BIN)/python -m pytest -q

lint:
	$(BIN)/ruff check delaysyn tests bench

bench:
	$(BIN)/python bench/analyse.py

# Long fuzzing campaign of the load path (YAML -> Problem -> Decomposition); figures in README.
FUZZ_EXAMPLES ?= 10000
fuzz:
	FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) $(BIN)/python tests/fuzz_front_door.py

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .ruff_cache
