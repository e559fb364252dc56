"""OfMPC, LQR and the nonlinear MPC from opposite cart offsets of 3 cm, side by side in one video."""

import pdip_mj
from pdip_mj import controllers, render

start = [0.03, 0, -0.03, 0, 0, 0, 0, 0]
runs = [pdip_mj.simulate(controllers.make(name), start, duration=7) for name in ("ofmpc", "lqr", "nmpc")]
for run in runs:
    print(run.label, "fell" if abs(run.x[:, [1, 3]]).max() > 1.57 else "held")
render.write_video(runs, "compare.mp4", size=(320, 240), progress=False)
