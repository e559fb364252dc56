# Two commands do all the set-up: `make demo` (the main job) and `make test` (the suite; `make test-slow` adds
# the slow tests, which CI runs too).
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
DOCS_STAMP := $(VENV)/.docs-installed-stamp

.PHONY: demo artefacts robustness rig-floors leaderboard test test-slow lint bench docs docs-linkcheck clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,sysid]"
	touch $(STAMP)

$(DOCS_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e ".[test,docs]"
	touch $(DOCS_STAMP)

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

# How far each controller and observer holds a plant unlike its design model (docs/robustness.md):
# about 21,000 runs of 10 s, ~40 min on 2 shared cores; rerunning resumes.
robustness: $(STAMP)
	$(VENV)/bin/pdip-mj robustness --out out/robustness --jobs 2

# The typical rig's floors of the delay-aware presets (docs/controllers/delay.md): about 3,000 runs,
# ~30 min on 2 shared cores.
rig-floors: $(STAMP)
	$(PY) bench/bench_delay.py rig

# The scorecards' leaderboard (docs/leaderboard.md, docs/scorecard.md): every built-in controller with its presets
# on both tasks, 14 cards of about 1000 runs each: 48 min on 2 shared cores; rerunning resumes.  The copies are what
# the repository commits (tests/scorecard/test_committed.py checks them against this command); the package's
# leaderboard.json is what every card's score.png draws beside its own bars.
leaderboard: $(STAMP)
	$(VENV)/bin/pdip-mj leaderboard --out out/leaderboard --jobs 2 --quiet
	cp out/leaderboard/leaderboard.md docs/leaderboard.md
	cp out/leaderboard/leaderboard_balance.png docs/leaderboard_balance.png
	cp out/leaderboard/leaderboard_swingup.png docs/leaderboard_swingup.png
	cp out/leaderboard/leaderboard.json pdip_mj/scorecard/leaderboard.json

bench: $(STAMP)
	$(PY) bench/bench_control.py
	$(PY) bench/bench_solvers.py
	$(PY) bench/bench_observer.py
	$(PY) bench/bench_render.py
	$(PY) bench/bench_robust.py
	$(PY) bench/bench_rig.py
	$(PY) bench/bench_delay.py table
	$(PY) bench/bench_delay.py robust
	$(PY) bench/bench_score.py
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

# The documentation site, docs/_build/html (open index.html): warnings are errors, every gallery example runs
# (examples/), then tests/docs checks the site: its pages in headless Chromium offline (screenshots in
# docs/_build/screenshots), its internal links, every public function, option and CLI flag on it.  No network.
docs: $(DOCS_STAMP)
	rm -rf docs/api  # autosummary's pages, made again: none left of a module since renamed or removed
	$(VENV)/bin/sphinx-build -E -W --keep-going -b html docs docs/_build/html
	$(PY) -m pytest -m docs tests/docs

# The external links (needs the network; CI has none, so it does not run this).
docs-linkcheck: $(DOCS_STAMP)
	$(VENV)/bin/sphinx-build -b linkcheck -D plot_gallery=0 docs docs/_build/linkcheck

clean:
	rm -rf $(VENV) build dist *.egg-info docs/_build docs/api docs/auto_examples
