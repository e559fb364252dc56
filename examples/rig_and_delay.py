"""
A rig's delay, lag and noise, and a delay-aware controller
==========================================================

A real rig's force arrives late, lags the command, is noisy, and its encoders count in steps (:doc:`/rig`). Here
the OfMPC from x̿ on the ideal plant, on the ``typical`` rig, and on that rig told of its delay and lag
(``delay = input_delay + actuator_tau``, `pdip_mj.controllers.delay`).
"""

import dataclasses

import pdip_mj
from pdip_mj import controllers, paper, plots
from pdip_mj.rig import RIGS

rig = dataclasses.asdict(RIGS["typical"])
print("typical rig:", rig)
told = rig["input_delay"] + rig["actuator_tau"]
runs = {
    "ideal plant": pdip_mj.simulate(controllers.make("ofmpc"), paper.X_BARBAR, duration=6),
    "typical rig": pdip_mj.simulate(controllers.make("ofmpc"), paper.X_BARBAR, duration=6, **rig),
    f"typical rig, told delay={told:g} s": pdip_mj.simulate(controllers.make("ofmpc", delay=told), paper.X_BARBAR,
                                                            duration=6, **rig),
}
for what, trajectory in runs.items():
    s = trajectory.summary()
    print(f"{what:32s} settled at {s['settling_time_s']} s, max |u applied| {s['max_abs_u_applied_N']:.2f} N")

# %%
# The three runs' outputs, each labelled with its plant; the force each applied, after the rig's delay, lag and
# noise, is in ``u_applied``.
labelled = [dataclasses.replace(trajectory, label=what) for what, trajectory in runs.items()]
figure = plots.plot_outputs(labelled, title="OfMPC from x̿: ideal plant, typical rig, told of its delay")
