"""Simulate the paper's hard start x̿ under the offset-free MPC and plot it, as in Figs. 4-5."""

import pdip_mj
from pdip_mj import controllers, paper, plots

trajectory = pdip_mj.simulate(controllers.make("ofmpc"), paper.X_BARBAR, duration=5)
print(trajectory.summary()["settling_time_s"], "s to settle")
plots.plot_outputs(trajectory, "outputs.png", "OfMPC from x̿")  # returns the Figure too, for a notebook
