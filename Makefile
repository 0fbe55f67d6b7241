# sphale: set-up, default run, tests. On a fresh machine:
#     make run       # creates .venv, installs sphale (pinned deps), runs the default job
#     make test      # same set-up, then the test suite
#     make docs      # the documentation site into build/docs/ (warnings are errors)
#     make validate  # the validation tier: the slow tests and the tutorials' commands (CI)
#
# Variables (make VAR=value ...):
PYTHON   ?= python3.11
VENV     ?= .venv
CASE     ?= jet-plate
# particle spacing of the jet (m), B/20 of its 0.03 m width: e_cp 0.0084, Cp(0) 0.987 in
# a few minutes on one core. Passed only to jet-plate (the other cases take their resolution
# from their case file, e.g. taylor_green.n), or to any case when given on the command line
DX       ?= 0.0015
RUN_ARGS ?=
OUT      ?= runs/$(CASE)
PYTEST_ARGS ?=
# pytest-xdist workers for `make test` (0: one process). Whole files go to a worker (--dist
# loadfile), so a module's fixtures run once; the MPI file's ranks then share the cores with the
# other worker's tests
TEST_JOBS ?= 2
# the test run compiles into a fresh Numba cache (the cache does not see edits in other files)
TEST_CACHE ?= $(CURDIR)/build/numba-cache-test

# the developer's edit-test loop reuses this cache (make test-fast); `make clean` when in doubt
DEV_CACHE ?= $(CURDIR)/build/numba-cache-dev
# `make validate` reuses the cache `make test` has just filled afresh (as .ci/run calls them);
# on its own after edits elsewhere, `make clean` first
VALIDATE_CACHE ?= $(TEST_CACHE)
VALIDATE_ARGS ?=
DOCS_OUT ?= build/docs

BIN := $(VENV)/bin
STAMP := $(VENV)/.sphale-installed
DOCS_STAMP := $(VENV)/.sphale-docs-installed
SET_DX := $(if $(or $(filter jet-plate,$(CASE)),$(filter command line,$(origin DX))),--set discretisation.dx=$(DX))

.PHONY: all venv run test test-fast validate validate-full docs clean

all: test

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -e '.[test,mpi]'
	touch $(STAMP)

venv: $(STAMP)

run: $(STAMP)
	$(BIN)/sphale run $(CASE) --out $(OUT) $(SET_DX) $(RUN_ARGS)

# CI: every Numba loop compiled afresh, so a stale cache can never hide a compile error
test: $(STAMP)
	rm -rf $(TEST_CACHE)
	NUMBA_CACHE_DIR=$(TEST_CACHE) $(BIN)/python -m pytest -n $(TEST_JOBS) --dist loadfile $(PYTEST_ARGS)

# edit-test loop: compiled loops kept between calls. Numba's cache notices edits to the file
# of a compiled function, not to the files it calls into (an inlined helper, a constant):
# after such edits `make clean`, or `make test`
test-fast: $(STAMP)
	NUMBA_CACHE_DIR=$(DEV_CACHE) $(BIN)/python -m pytest $(PYTEST_ARGS)

# the validation tier (CI): the tests marked slow (long validation runs) but not long, and every
# tutorial's commands (tests/tutorials/), about 20 minutes on 2 cores; tests that read one run
# share an xdist group (one worker makes it); --durations=0 lists each test's time
VALIDATE_MARK ?= slow and not long
validate: $(STAMP)
	NUMBA_CACHE_DIR=$(VALIDATE_CACHE) $(BIN)/python -m pytest -m "$(VALIDATE_MARK)" -n $(TEST_JOBS) \
		--dist loadgroup --durations=0 $(VALIDATE_ARGS)

# every slow test, the long ones too (3D jets, the Pelton sweep): about 25 minutes more on 2 cores
validate-full:
	$(MAKE) validate VALIDATE_MARK=slow

$(DOCS_STAMP): $(STAMP) pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[test,mpi,docs]'
	touch $(DOCS_STAMP)

# regenerate src/sphale/config/defaults.toml from the schema, then build the documentation site
# (its configuration reference is generated from the same schema), every warning an error
docs: $(DOCS_STAMP)
	$(BIN)/python -m sphale.config.docs
	$(BIN)/python -m sphinx -W --keep-going -b html docs $(DOCS_OUT)

clean:
	rm -rf build $(TEST_CACHE) $(DEV_CACHE) .pytest_cache
