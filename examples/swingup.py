"""
The swing-up: from hanging to balanced
======================================

Both pendulums from hanging to upright within ±5 N and ±1 m: the ``swingup`` controller pumps energy in common
mode, then hands over to the NMPC (:doc:`/swingup`). The scenario is the ``swingup`` task from its seeded start;
``pdip-mj simulate --scenario swingup --plot`` runs the same.

The committed video is made by ``make artefacts``::

    pdip-mj simulate --scenario swingup --plot --video videos/swingup.mp4 --poster 0.5,2,3,4,8
"""

from pdip_mj import plots, scenarios, simulate

trajectory = simulate(scenarios.get("swingup"))
summary = trajectory.summary()
print(f"caught and switched to balancing at {summary['switches'][-1]['t']:.2f} s; "
      f"settled at {summary['settling_time_s']} s; max |x| {summary['max_abs_x_m']:.2f} m")

# %%
# The angles and the cart positions, the switch to balancing marked:
figure = plots.plot_outputs(trajectory, "outputs.png", "swing-up")
