# delaysyn: the two commands a user needs are `make install` and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: install test lint bench bench-solvers bench-scaling reference fuzz soak clean

install:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e '.[dev,plot,distributed]'

# The suite on both cores (pytest-xdist): every test is independent of the others.
test:
	$(BIN)/python -m pytest -q -n 2

lint:
	$(BIN)/ruff check delaysyn tests bench examples

bench:
	$(BIN)/python bench/analyse.py

# Every installed SDP solver on Tables 1-2 and Example 4.2 (bench/results/solvers.json).
bench-solvers:
	$(BIN)/python bench/solvers.py

# Theorem 1 time against n and kappa (bench/results/scaling.json, docs/scaling.png).
bench-scaling:
	$(BIN)/python bench/scaling.py

# High-precision reference gammas (SDPA-GMP) in a virtual environment of their own.
reference:
	$(PYTHON) -m venv .venv-gmp
	.venv-gmp/bin/python -m pip install -e . sdpa-multiprecision
	.venv-gmp/bin/python bench/reference_gmp.py

# Long fuzzing campaign of the load path (YAML -> Problem -> Decomposition); figures in README.
FUZZ_EXAMPLES ?= 10000
fuzz:
	FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) $(BIN)/python tests/fuzz_front_door.py

# Soak campaign of the command line: hostile files, options and outputs, kill -9 / SIGINT of
# analyse batches, synthesise and sweep, then a rerun or --resume (bench/results/soak.json).
SOAK_MINUTES ?= 30
SOAK_SEED ?= 0
soak:
	SOAK_MINUTES=$(SOAK_MINUTES) SOAK_SEED=$(SOAK_SEED) $(BIN)/python tests/soak.py

clean:
	rm -rf $(VENV) .venv-gmp build dist *.egg-info .pytest_cache .ruff_cache
