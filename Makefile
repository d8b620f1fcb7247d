# make demo / make test: each creates or refreshes .venv, installs, then runs.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export SDL_VIDEODRIVER ?= dummy
export SDL_AUDIODRIVER ?= dummy
export MPLBACKEND ?= Agg

.PHONY: demo test test-slow test-all lint bench clean

$(BIN)/python:
	@command -v $(PY) >/dev/null 2>&1 || { echo "error: $(PY) not found; install Python 3.11 or run 'make PY=/path/to/python3.11'"; exit 1; }
	$(PY) -m venv $(VENV)

$(STAMP): pyproject.toml $(BIN)/python
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[dev,cluster]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/haru demo

# The suite on every core (pytest-xdist; tests/conftest.py says how it is split). make test: ruff
# and every test not marked slow (about 2.5 min on 2 cores); make test-slow: the slow ones (the
# end-to-end runs, about 9 min); make test-all: all of them in one run. CI runs test, then
# test-slow. One process: TEST_WORKERS=0.
TEST_WORKERS ?= auto
PYTEST := $(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup --no-loadscope-reorder
test: $(STAMP)
	$(BIN)/ruff check .
	$(PYTEST) -m "not slow"

test-slow: $(STAMP)
	$(PYTEST) -m slow

test-all: $(STAMP)
	$(BIN)/ruff check .
	$(PYTEST)

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python bench/game_loop.py

clean:
	rm -rf $(VENV) build *.egg-info
