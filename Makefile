# Two commands on a fresh machine: `make demo` and `make test`. Both build .venv first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_STAMP := $(VENV)/.installed-demo

.PHONY: venv test lint typecheck pytest demo bench clean dashboard-figure

# setup.py and the C sources: the compiled kernels (planner/_kernel/) are rebuilt with them
$(STAMP): pyproject.toml setup.py $(wildcard planner/_kernel/*.c)
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

# `make demo` installs only the demo's extra (service, agents, matplotlib); `make test` and
# `make venv` the test extra on top (pytest, schemathesis, playwright, ray, the simulator ...)
$(DEMO_STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[demo]'
	touch $(DEMO_STAMP)

venv: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck: $(STAMP)
	$(BIN)/mypy  # the packages listed in pyproject.toml [tool.mypy] files

pytest: $(STAMP) browser
	$(BIN)/pytest -q

test: lint typecheck pytest

demo: $(DEMO_STAMP)
	$(BIN)/mrcussp demo

bench: $(STAMP)
	$(BIN)/python -m bench.lcbs_movingai

# Debian's chromium for the dashboard's browser test (Playwright drives it; it never
# downloads a browser of its own). Never fails the build: without it that test skips.
CHROMIUM ?= /usr/bin/chromium
APT_CHROMIUM = DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends chromium
.PHONY: browser
browser:
	@if [ -x $(CHROMIUM) ]; then echo "browser: $(CHROMIUM) is installed"; \
	elif ! command -v apt-get >/dev/null 2>&1; then \
	  echo "browser: no $(CHROMIUM) and no apt-get: the dashboard browser test will skip"; \
	elif [ "$$(id -u)" != 0 ]; then \
	  echo "browser: no $(CHROMIUM) and not root (apt-get needs it): the dashboard browser test will skip"; \
	else echo "browser: installing Debian's chromium"; \
	  $(APT_CHROMIUM) || { apt-get update -q && $(APT_CHROMIUM); } || \
	  echo "browser: apt-get could not install chromium: the dashboard browser test will skip"; \
	fi

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache

# The paper's experiments (issue #4): bench/results/paper_*, docs/figures/*.png, docs/results.md.
# Small, bounded defaults; paper scale: BENCH_PAPER_ARGS="--budgets 120 60 30 10 5 1 --robots 5 10 15 20 25 30 35 --stage1-limit 60"
.PHONY: bench-paper
bench-paper: $(STAMP)
	$(BIN)/python -m bench.paper_experiments $(BENCH_PAPER_ARGS)

# docs/figures/demo-mission.mcap (from the committed demo replay) and the plot read back from it
.PHONY: foxglove-figure
foxglove-figure: $(STAMP)
	$(BIN)/mrcussp record docs/figures/demo-mission.replay.json --out docs/figures/demo-mission.mcap
	$(BIN)/python -m bench.foxglove_figure

# refresh the committed dashboard screenshot (the browser test writes build/dashboard.png)
dashboard-figure: $(STAMP) browser
	MRCUSSP_DASHBOARD_SCREENSHOT=$(CURDIR)/docs/figures/dashboard.png \
	  $(BIN)/pytest -q tests/test_dashboard_browser.py -k live_mission

# docs/figures/robotarium-salp-hardware.png: an exported script's own figure (Fig. 5's
# landmarks and belief panel) at the end of a run in the Robotarium simulator
.PHONY: robotarium-figure
robotarium-figure: $(STAMP)
	$(BIN)/mrcussp robotarium export --domain salp-hardware --true-context coral-sensitive \
	  --out build/robotarium-salp-hardware.py
	sed -i 's/^SIM_IN_REAL_TIME = True/SIM_IN_REAL_TIME = False/' build/robotarium-salp-hardware.py
	MPLBACKEND=Agg $(BIN)/python tests/robotarium_harness.py build/robotarium-salp-hardware.py \
	  docs/figures/robotarium-salp-hardware.png
