"""
Write your own controller and compare it
========================================

A controller is any callable ``u = f(time_step)``, or a class with ``name``, ``label`` and ``reset()``
(`pdip_mj.controllers.Policy`). Here a naive decoupled PD on each pendulum angle, beside the saturated LQR.

To make it available by name (``controllers.make("pd")``, ``pdip-mj simulate --controller pd``), register it
under the entry-point group ``pdip_mj.controllers`` in your package: ``pd = "mypackage.module:PD"``.
"""

import numpy as np

import pdip_mj
from pdip_mj import controllers, paper, plots


class PD:
    """A naive decoupled PD on each pendulum angle (it does not hold the carts: a baseline, not a design)."""

    name, label = "pd", "PD"

    def __init__(self, kp=60.0, kd=8.0):
        self.kp, self.kd = kp, kd

    def reset(self):
        pass

    def __call__(self, time_step):
        theta = time_step.observation["position"][[1, 3]]
        omega = time_step.observation["velocity"][[1, 3]]
        return np.clip(-(self.kp * theta + self.kd * omega), -5, 5)  # push the cart under the pendulum


runs = [pdip_mj.simulate(c, paper.X_BAR, duration=2) for c in (PD(), controllers.make("lqr"))]
for trajectory in runs:
    print(trajectory.label, "max |theta| =", abs(trajectory.x[:, [1, 3]]).max())

# %%
# The PD keeps the pendulums up for these 2 s but lets the carts drift; the LQR brings everything back.
figure = plots.plot_outputs(runs, title="a PD of your own against the saturated LQR, from x̄")
