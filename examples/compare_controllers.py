"""
Three controllers side by side in one video
===========================================

The OfMPC, the saturated LQR and the nonlinear MPC from opposite cart offsets of 3 cm, where the linear designs
fall and the NMPC holds (:doc:`the NMPC's page </controllers/nmpc>`), written as one side-by-side video
(`pdip_mj.render.write_video`) and shown here as a strip of its frames.

The committed video of the OfMPC and the NMPC from this start is made by ``make artefacts``::

    pdip-mj compare --controllers ofmpc,nmpc --initial-state 0.03,0,-0.03,0 \\
        --video videos/ofmpc_vs_nmpc_antisymmetric.mp4 --poster 1,2.5,6.5
"""

import matplotlib.pyplot as plt

import pdip_mj
from pdip_mj import controllers, render

start = [0.03, 0, -0.03, 0, 0, 0, 0, 0]
runs = [pdip_mj.simulate(controllers.make(name), start, duration=7) for name in ("ofmpc", "lqr", "nmpc")]
for run in runs:
    print(run.label, "fell" if abs(run.x[:, [1, 3]]).max() > 1.57 else "held")
render.write_video(runs, "compare.mp4", size=(320, 240), progress=False)

# %%
# Three frames of the video, at 1, 3 and 6 s (OfMPC, LQR and NMPC from left to right):
frames = render.frames(runs, size=(320, 240), fps=1)
fig, axes = plt.subplots(3, 1, figsize=(9, 7), layout="constrained")
for ax, second in zip(axes, (1, 3, 6)):
    ax.imshow(frames[second])
    ax.set_title(f"t = {second} s")
    ax.axis("off")
