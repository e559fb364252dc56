"""
A robustness check in seconds
=============================

How far does a configuration hold a plant unlike its design model? The report of :doc:`/robustness` runs about
21,000 runs of 10 s (``make robustness``); the same command, cut down to one parameter, two noise seeds and ten
joint samples, runs in seconds. ``pdip_mj.cli.main`` runs it here as the shell would::

    pdip-mj robustness --out quick --seeds 2 --samples 10 --params M1 --configs ofmpc:robust
"""

import pathlib

from pdip_mj.cli import main

main(["robustness", "--out", "quick", "--seeds", "2", "--samples", "10", "--params", "M1",
      "--configs", "ofmpc:robust", "--quiet"])

# %%
# ``quick/report.md`` holds every step of every parameter; its first table:
report = pathlib.Path("quick/report.md").read_text()
print(report[:report.index("\n\n", report.index("|")) + 1])
