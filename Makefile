# formctl — set-up and everyday commands. Every target installs into .venv when needed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# make install brings every optional stack, so the whole test suite runs
EXTRAS := dev,dask,camera,physics,interop,video

.PHONY: install run test lint bench docs clean

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[$(EXTRAS)]'
	$(BIN)/formctl compile
	@touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/formctl run column3

# the suite on every core (pytest-xdist), realtime tests included on a worker per realtime group
# beside them (tests/conftest.py); TEST_WORKERS=0 runs it serially
TEST_WORKERS ?= auto
test: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadgroup

lint: $(STAMP)
	$(BIN)/ruff check formctl tests bench tools
	$(BIN)/ruff format --check formctl tests bench tools
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python bench/bench.py
	$(BIN)/python bench/physics.py

# docs/reference/*.md from the code (scenario model, METRICS, CLI); tests/test_docs.py checks them
docs: $(STAMP)
	$(BIN)/python tools/reference.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache
