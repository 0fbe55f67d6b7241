# sphale: set-up, default run, tests. On a fresh machine:
#     make run     # creates .venv, installs sphale (pinned deps), runs the default job
#     make test    # same set-up, then the test suite
#
# Variables (make VAR=value ...):
PYTHON   ?= python3.11
VENV     ?= .venv
CASE     ?= jet-plate
# particle spacing of the default job (m): the jet is 0.03 m wide; 0.003 finishes in minutes
DX       ?= 0.003
RUN_ARGS ?=
OUT      ?= runs/$(CASE)
PYTEST_ARGS ?=
# the test run compiles into a fresh Numba cache (the cache does not see edits in other files)
TEST_CACHE ?= $(CURDIR)/build/numba-cache-test

BIN := $(VENV)/bin
STAMP := $(VENV)/.sphale-installed

.PHONY: all venv run test docs clean

all: test

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

run: $(STAMP)
	$(BIN)/sphale run $(CASE) --out $(OUT) --set discretisation.dx=$(DX) $(RUN_ARGS)

test: $(STAMP)
	rm -rf $(TEST_CACHE)
	NUMBA_CACHE_DIR=$(TEST_CACHE) $(BIN)/python -m pytest $(PYTEST_ARGS)

# regenerate src/sphale/config/defaults.toml and the README key table from the schema
docs: $(STAMP)
	$(BIN)/python -m sphale.config.docs

clean:
	rm -rf build $(TEST_CACHE) .pytest_cache
