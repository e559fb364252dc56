# Two commands do all the set-up: `make demo` (the main job) and `make test` (the whole suite).
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $(STAMP)

# The headline: the paper's hard start x̿, OfMPC against saturated LQR (summaries, CSVs, paper-style plots).
demo: $(STAMP)
	$(VENV)/bin/pdip-mj check-model
	$(VENV)/bin/pdip-mj simulate --scenario fig4-5 --compare lqr --plot --out out/demo

bench: $(STAMP)
	$(PY) bench/bench_control.py

test: $(STAMP)
	$(PY) -m pytest

clean:
	rm -rf $(VENV) build dist *.egg-info
