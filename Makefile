# Two commands on a fresh machine: `make demo` and `make test`. Both build .venv first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv test lint typecheck pytest demo bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck: $(STAMP)
	$(BIN)/mypy planner schemas

pytest: $(STAMP)
	$(BIN)/pytest -q

test: lint typecheck pytest

demo: $(STAMP)
	$(BIN)/mrcussp demo

bench: $(STAMP)
	$(BIN)/python -m bench.lcbs_movingai

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache

# The paper's experiments (issue #4): bench/results/paper_*, docs/figures/*.png, docs/results.md.
# Small default budgets; paper-scale: BENCH_PAPER_ARGS="--budgets 120 60 30 10 5 1 --seeds 10"
.PHONY: bench-paper
bench-paper: $(STAMP)
	$(BIN)/python -m bench.paper_experiments $(BENCH_PAPER_ARGS)
