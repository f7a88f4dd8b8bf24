# `make demo` and `make test` set everything up in ./.venv on first use.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export OMP_WAIT_POLICY := PASSIVE

.PHONY: demo test test-fast install benchmark clean mutants

install: $(STAMP)

$(STAMP): pyproject.toml requirements.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps -e .
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/fluidmanip demo

# Two pytest workers (pytest-xdist), one per core; a test file's tests stay on one worker, so its module fixtures are
# built once. TEST_WORKERS=0 runs everything in this process. --durations lists the slowest tests at the end.
TEST_WORKERS ?= 2
test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile --durations=15

# The inner loop: everything but the long end-to-end runs marked `slow` (about two minutes on two cores).
test-fast: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile -m "not slow"

benchmark: $(STAMP)
	$(PY) benchmarks/groundtruth.py

clean:
	rm -rf $(VENV) demo-out .pytest_cache

# Mutation testing of the core modules on their fast tests (slow; not part of `make test`). Writes
# results/mutants/README.md; MUTANTS=graph,windows runs only those groups (tests/mutation/mutants.toml).
MUTMUT_VERSION := 3.8.1
mutants: $(STAMP)
	$(PY) -c "import mutmut" 2>/dev/null || $(PY) -m pip install --quiet mutmut==$(MUTMUT_VERSION)
	nice -n 19 $(PY) tests/mutation/run.py $(if $(MUTANTS),--only $(MUTANTS))
