"""
Reproduce Figs. 4–5: the hard start x̿
======================================

The paper's hard start x̿ under the offset-free MPC and its "conventional method", the saturated LQR, plotted as
in Figs. 4–5 (`pdip_mj.plots`). ``pdip-mj simulate --scenario fig4-5 --plot --compare lqr`` does the same from the
command line.
"""

import pdip_mj
from pdip_mj import controllers, paper, plots

mpc = pdip_mj.simulate(controllers.make("ofmpc"), paper.X_BARBAR, duration=5)
lqr = pdip_mj.simulate(controllers.make("lqr"), paper.X_BARBAR, duration=5)
for trajectory in (mpc, lqr):
    print(f"{trajectory.label}: settles in {trajectory.summary()['settling_time_s']} s")

# %%
# The outputs, as Fig. 4, both controllers on the same axes (each plot function returns its matplotlib Figure,
# and saves it when given a path):
outputs = plots.plot_outputs([mpc, lqr], "outputs.png", "OfMPC and saturated LQR from x̿")

# %%
# The inputs, as Fig. 5: both saturate at ±5 N at first.
inputs = plots.plot_controls([mpc, lqr], "control.png", "OfMPC and saturated LQR from x̿")
