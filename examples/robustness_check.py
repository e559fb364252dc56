"""
A robustness check in seconds
=============================

How far does a configuration hold a plant unlike its design model? The report of :doc:`/robustness` runs about
21,000 runs of 10 s (``make robustness``); the same command, cut down to one parameter, two noise seeds and ten
joint samples, runs in seconds. ``pdip_mj.cli.main`` runs it here as the shell would::

    pdip-mj robustness --out quick --seeds 2 --samples 10 --params M1 --configs ofmpc:robust
"""

import json
import pathlib

import matplotlib.pyplot as plt

from pdip_mj.cli import main

main(["robustness", "--out", "quick", "--seeds", "2", "--samples", "10", "--params", "M1",
      "--configs", "ofmpc:robust", "--quiet"])

# %%
# ``quick/report.md`` holds every step of every parameter; its first table:
report = pathlib.Path("quick/report.md").read_text()
print(report[:report.index("\n\n", report.index("|")) + 1])

# %%
# ``quick/report.json`` holds the same numbers as data: the fraction of seeds stabilised at each scale of M1.
config = json.loads(pathlib.Path("quick/report.json").read_text())["configs"]["ofmpc:robust"]
m1 = config["one_at_a_time"]["M1"]
fig, ax = plt.subplots(figsize=(6, 3), layout="constrained")
ax.plot(m1["scales"], [s / n for s, n in zip(m1["stabilised"], m1["runs"])], "o-", label="in 2 cm / 0.02 rad")
ax.plot(m1["scales"], [s / n for s, n in zip(m1["stabilised_1cm_1s"], m1["runs"])], "s--", label="in 1 cm / 0.01 rad")
ax.set(xlabel="M1 of the plant / M1 of the design model", ylabel="fraction of seeds stabilised",
       title=config["label"] + " from x̿, 35 dB")
ax.legend()
