# jaxkin: make demo | make test | make bench | make lint
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# XLA flags for the experiment and benchmark entry points (the library never sets them):
# two host devices so a sweep uses both cores; older loop emitters (faster for our kernels, see
# PERFORMANCE.md).
XLA_ENV := XLA_FLAGS="--xla_force_host_platform_device_count=2 --xla_cpu_use_fusion_emitters=false"
PYTEST_WORKERS ?= 2

.PHONY: demo test test-slow test-all bench lint venv clean report

$(STAMP): pyproject.toml
	@command -v $(PY) >/dev/null 2>&1 || { echo "need $(PY) (Python 3.11) on PATH"; exit 1; }
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test,dist]"
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(XLA_ENV) $(BIN)/python -m experiments run all
	$(BIN)/python -m experiments report
	@echo "report: results/REPORT.md"

# the suite (under 10 minutes on 2 cores); long checks are marked slow and run by test-slow
test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) -m "not slow" --durations=15

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) -m slow --durations=15

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) --durations=15

bench: $(STAMP)
	$(XLA_ENV) $(BIN)/python -m experiments run benchmarks

report: $(STAMP)
	$(BIN)/python -m experiments report

lint: $(STAMP)
	$(BIN)/ruff format --check .
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) results .pytest_cache
