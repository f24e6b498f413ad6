# A fresh clone needs only `make test` or `make run`: each sets up .venv first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup test lint bench run clean

$(STAMP): pyproject.toml setup.py
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

setup: $(STAMP)

test: $(STAMP)
	$(BIN)/ruff check workers backend tests scripts
	node --test frontend/tests/*.test.js
	sh scripts/ensure-chromium.sh || echo "make test: no browser, so tests/test_dashboard.py is skipped"
	sh scripts/ensure-egl.sh $(BIN)/python || echo "make test: MuJoCo cannot render here, so the rendering tests are skipped"
	$(BIN)/pytest -q --durations=40

lint: $(STAMP)
	$(BIN)/ruff check workers backend tests scripts

bench: $(STAMP)
	$(BIN)/stepstone bench --out docs/bench/evaluator.json
	$(BIN)/python -m stepstone.bench_ray
	$(BIN)/python -m stepstone_service.bench_api --out docs/bench/api.json

run: $(STAMP)
	$(BIN)/stepstone serve

clean:
	rm -rf $(VENV) .pytest_cache
