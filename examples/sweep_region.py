"""Where do OfMPC and LQR hold? A small θ1 × θ2 map (the README has the 21 × 21 one)."""

from pdip_mj.sweep import Sweep

sweep = Sweep.build("ofmpc,lqr", ["theta1=-0.2:0.2:5", "theta2=-0.2:0.2:5"], duration=4.0)
summary = sweep.run("sweep_out", jobs=1, progress=False)
for name, entry in summary["controllers"].items():
    print(name, f"{entry['fraction_stabilised']:.0%} of the grid stabilised")
