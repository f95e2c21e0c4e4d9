# Two commands on a fresh machine: `make demo` and `make test`. Both create .venv when it is missing.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
OUT     ?= demo-out

.PHONY: venv demo test test-slow lint bench clean viewer

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/dvao demo --out $(OUT)

test: $(STAMP)
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests
	$(BIN)/python -m pytest -q -m "not slow" --durations=25

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

lint: $(STAMP)
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests

clean:
	rm -rf $(VENV) build dist src/*.egg-info .pytest_cache $(OUT)

# The web viewer's front end: install its npm packages, rebuild the committed bundle, run its tests.
viewer:
	@if command -v node >/dev/null; then \
	  cd src/dvao/viewer/frontend && npm ci --no-audit --no-fund && node build.mjs && npm test --silent; \
	else echo "node is missing: keeping the committed viewer bundle in src/dvao/viewer/static"; fi
