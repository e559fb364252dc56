# Two commands do all the set-up: `make demo` (the main job) and `make test` (the suite; `make test-slow` adds
# the slow tests, which CI runs too).
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test test-slow lint bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $(STAMP)

# The headline: the paper's hard start x̿, OfMPC against saturated LQR: summaries, CSVs, paper-style plots,
# and the side-by-side video (headless, EGL) with its poster frame.
demo: $(STAMP)
	$(VENV)/bin/pdip-mj check-model
	$(VENV)/bin/pdip-mj compare --controllers ofmpc,lqr --scenario fig4-5 --plot --out out/demo \
		--video videos/ofmpc_vs_lqr_xbarbar.mp4 --poster 1.5

bench: $(STAMP)
	$(PY) bench/bench_control.py
	$(PY) bench/bench_solvers.py
	$(PY) bench/bench_observer.py
	$(PY) bench/bench_render.py

test: $(STAMP)
	$(PY) -m pytest

# The tests marked slow (building and installing the wheel), deselected from `make test`.
test-slow: $(STAMP)
	$(PY) -m pytest -m slow

# ruff, and mypy on the package as it installs: .ci/typecheck.py checks controllers/ as pdip_mj.controllers and
# models/ as pdip_mj.models (pyproject's package-dir), which plain `mypy -p pdip_mj` cannot see.  Both always
# run, so one `make lint` lists every finding; it fails if either does.
lint: $(STAMP)
	$(VENV)/bin/ruff check .; ruff=$$?; $(PY) .ci/typecheck.py && exit $$ruff

clean:
	rm -rf $(VENV) build dist *.egg-info
