# flexjoint: two commands do everything on a fresh machine.
#   make reproduce   set up .venv if missing, install, run the paper reproduction
#   make test        same set-up, then lint and the test suite (make test-long: the long checks)
# Afterwards the command is .venv/bin/flexjoint (or: source .venv/bin/activate; flexjoint ...).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
# pip prints one line per package it collects, downloads and installs (no progress bars in logs)
PIP_FLAGS := --progress-bar off

.PHONY: reproduce test test-long lint bench clean

$(PY):
	@echo "[make] creating the virtual environment $(VENV) with $(PYTHON)"
	$(PYTHON) -m venv $(VENV)
	@echo "[make] upgrading pip"
	$(PY) -m pip install $(PIP_FLAGS) --upgrade pip

$(STAMP): pyproject.toml | $(PY)
	@echo "[make] installing flexjoint and its test dependencies into $(VENV) (a few minutes on a fresh machine)"
	$(PY) -m pip install $(PIP_FLAGS) -e ".[test]"
	touch $(STAMP)
	@echo "[make] installed: the command is $(VENV)/bin/flexjoint (or: source $(VENV)/bin/activate)"

reproduce: $(STAMP)
	@echo "[make] running the reproduction into results/reproduce"
	$(VENV)/bin/flexjoint reproduce --out results/reproduce
	@echo "[make] done: results/reproduce/REPORT.md; run more with $(VENV)/bin/flexjoint --help"

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks

test: $(STAMP) lint
	$(PY) -m pytest -q -n 2 --dist worksteal --durations=20 -m "not long"

# the checks marked long (each compiles a large closed loop for minutes: the UR5's)
test-long: $(STAMP)
	$(PY) -m pytest -q -m long --durations=5

bench: $(STAMP)
	$(PY) benchmarks/bench_engine.py

clean:
	rm -rf results build dist src/*.egg-info .pytest_cache
