# jaxgrasp: two commands on a fresh machine with Python 3.11 and make.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(VENV)/bin/pip

.PHONY: demo test bench experiments clean

$(VENV)/bin/activate:
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need $(PYTHON) (set PYTHON=...)"; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip

$(VENV)/.demo: pyproject.toml $(VENV)/bin/activate
	$(PIP) install --quiet -e '.[plot]'
	@touch $@

$(VENV)/.test: pyproject.toml $(VENV)/bin/activate
	$(PIP) install --quiet -e '.[test]'
	@touch $@ $(VENV)/.demo

$(VENV)/.bench: pyproject.toml $(VENV)/.test
	$(PIP) install --quiet -e '.[test,bench]'
	@touch $@

demo: $(VENV)/.demo
	$(VENV)/bin/jaxgrasp demo --out demo_out

test: $(VENV)/.test
	$(PY) -m pytest

bench: $(VENV)/.bench
	$(PY) experiments/bench_kernels.py
	$(PY) experiments/bench_exhaustive.py
	$(PY) experiments/bench_ga.py --quick
	$(PY) experiments/bench_vision.py
	$(PY) experiments/bench_track.py

# the paper's tables and the GA against the exhaustive optimum (minutes each)
experiments: $(VENV)/.bench
	$(PY) experiments/table1.py
	$(PY) experiments/optimality.py
	$(PY) experiments/table2.py

clean:
	rm -rf $(VENV) demo_out results .pytest_cache .cache
