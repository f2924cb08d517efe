# The README's two commands: `make demo` and `make test`. On a fresh Debian machine with python3
# they do all the set-up: system libraries open3d needs, a virtual environment, the package.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.pointalign-installed
# The demo needs the package and its runtime dependencies only; the tests add the test and dev extras
# (pytest, the peers they compare with, ruff, mypy: most of the environment's size).
RUNTIME_STAMP := $(VENV)/.pointalign-runtime

.PHONY: demo test test-long lint typecheck bench sample-data setup runtime system-libs venv clean

demo: runtime
	$(BIN)/pointalign demo

# `make test`: ruff and every test but the long ones (docs/ci.md's rule: more than 5 s, or a full registration of
# real scans), on every core (pytest-xdist); `make test-long`: the long ones. CI runs both (.ci/run).
TEST_JOBS ?= auto
test: setup
	$(BIN)/ruff check .
	$(BIN)/pytest -q -n $(TEST_JOBS) -m "not long"

test-long: setup
	$(BIN)/pytest -q -n $(TEST_JOBS) -m long

lint: setup
	$(BIN)/ruff check .
	$(BIN)/mypy

# Mutated files of every format through the CLI (tests/fuzz): FUZZ_CASES=10000 FUZZ_JOBS=2 FUZZ_SEED=0
FUZZ_CASES ?= 10000
FUZZ_JOBS  ?= 2
FUZZ_SEED  ?= 0
.PHONY: fuzz
fuzz: setup
	$(BIN)/python -m tests.fuzz.run --cases $(FUZZ_CASES) --jobs $(FUZZ_JOBS) --seed $(FUZZ_SEED)

bench: setup
	$(BIN)/python benchmarks/run_all.py

sample-data: setup
	$(BIN)/python scripts/make_sample_data.py

setup: system-libs $(STAMP)

runtime: system-libs $(RUNTIME_STAMP)

system-libs:
	@sh scripts/system_libs.sh

venv:
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV) || { sh scripts/system_libs.sh venv && $(PYTHON) -m venv $(VENV); }
	@test -f $(VENV)/.pip-upgraded || { $(BIN)/python -m pip install --quiet --upgrade pip && touch $(VENV)/.pip-upgraded; }

$(RUNTIME_STAMP): pyproject.toml
	@$(MAKE) --no-print-directory venv
	@test -f $(STAMP) -a $(STAMP) -nt pyproject.toml || $(BIN)/python -m pip install --quiet -e .
	@touch $(RUNTIME_STAMP)

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory venv
	$(BIN)/python -m pip install --quiet -e ".[test,dev]"
	@touch $(STAMP) $(RUNTIME_STAMP)

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .mypy_cache .hypothesis
