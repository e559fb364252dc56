# Two commands do all the set-up: `make demo` (the main job) and `make test` (the suite; `make test-slow` adds
# the slow tests, which CI runs too).
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: demo artefacts robustness test test-slow lint bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,sysid]"
	touch $(STAMP)

# The headline: the paper's hard start x̿, OfMPC against saturated LQR: summaries, CSVs, paper-style plots,
# and the side-by-side video (headless, EGL) with its poster frame.
demo: $(STAMP)
	$(VENV)/bin/pdip-mj check-model
	$(VENV)/bin/pdip-mj compare --controllers ofmpc,lqr --scenario fig4-5 --plot --out out/demo --overwrite \
		--video videos/ofmpc_vs_lqr_xbarbar.mp4 --poster 0.5,1.35,2.5

# Every other committed video, poster and map, each by the command that made it (tests/test_artefacts.py checks
# each file's own metadata against its command, and runs the command briefly). About 5 min on 2 cores.
artefacts: demo
	$(VENV)/bin/pdip-mj compare --controllers ofmpc,nmpc --initial-state 0.03,0,-0.03,0 --out out/artefacts/antisymmetric \
		--overwrite --quiet --video videos/ofmpc_vs_nmpc_antisymmetric.mp4 --poster 1,2.5,6.5
	$(VENV)/bin/pdip-mj simulate --scenario swingup --plot --out out/artefacts/swingup --overwrite --quiet \
		--video videos/swingup.mp4 --poster 0.5,2,3,4,8
	cp out/artefacts/swingup/outputs.png docs/swingup_outputs.png
	cp out/artefacts/swingup/control.png docs/swingup_control.png
	$(VENV)/bin/pdip-mj sweep --controllers ofmpc,lqr --axis theta1=-0.3:0.3:21 --axis theta2=-0.3:0.3:21 \
		--duration 8 --jobs 2 --out out/maps/theta --quiet
	cp out/maps/theta/roa.png docs/maps/roa_theta1_theta2.png
	$(VENV)/bin/pdip-mj sweep --controllers lqr,ofmpc,nmpc --axis x1,-x2=-0.1:0.1:21 --axis theta1,-theta2=-0.2:0.2:21 \
		--duration 8 --jobs 2 --out out/maps/antisymmetric --quiet
	cp out/maps/antisymmetric/roa.png docs/maps/roa_antisymmetric.png
	$(VENV)/bin/pdip-mj sweep --task swingup --controllers swingup --axis theta1=2.64:3.64:5 --axis theta2=2.64:3.64:5 \
		--samples 4 --spread 0.1 --duration 10 --jobs 2 --out out/maps/swingup --quiet
	cp out/maps/swingup/roa.png docs/maps/roa_swingup.png

# How far each controller and observer holds a plant unlike its design model (README, "Robust output feedback"):
# about 21,000 runs of 10 s, ~40 min on 2 shared cores; rerunning resumes.
robustness: $(STAMP)
	$(VENV)/bin/pdip-mj robustness --out out/robustness --jobs 2

bench: $(STAMP)
	$(PY) bench/bench_control.py
	$(PY) bench/bench_solvers.py
	$(PY) bench/bench_observer.py
	$(PY) bench/bench_render.py
	$(PY) bench/bench_robust.py
	$(PY) bench/bench_rig.py
	$(PY) -m pip install --quiet -e ".[bench]"
	$(PY) bench/bench_reference.py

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
