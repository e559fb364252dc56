"""
Map a region of attraction, locally and on Dask
===============================================

Where do the OfMPC and the LQR hold? A small θ1 × θ2 map (`pdip_mj.sweep.Sweep`), run in this process, then the
same sweep on a Dask cluster (``pip install 'pdip-mj[cluster]'``). Both give the same bytes.

The 21 × 21 map of :doc:`/sweeps` is made by ``make artefacts``::

    pdip-mj sweep --controllers ofmpc,lqr --axis theta1=-0.3:0.3:21 --axis theta2=-0.3:0.3:21 \\
        --duration 8 --jobs 2 --out out/maps/theta
"""

import pathlib

import matplotlib.pyplot as plt

from pdip_mj.sweep import Sweep

sweep = Sweep.build("ofmpc,lqr", ["theta1=-0.2:0.2:5", "theta2=-0.2:0.2:5"], duration=4.0)
summary = sweep.run("sweep_out", jobs=1, progress=False)
for name, entry in summary["controllers"].items():
    print(name, f"{entry['fraction_stabilised']:.0%} of the grid stabilised")

# %%
# The map the sweep drew, ``sweep_out/roa.png``: each cell's colour is its settling time, grey where it fell.
fig, ax = plt.subplots(figsize=(9, 4.5), layout="constrained")
ax.imshow(plt.imread("sweep_out/roa.png"))
ax.axis("off")

# %%
# The same sweep on a Dask cluster: here a scheduler and one worker inside this process (a real cluster's
# scheduler address is ``tcp://host:8786``, as ``pdip-mj sweep --scheduler`` takes it):
from dask.distributed import LocalCluster  # noqa: E402  (pip install 'pdip-mj[cluster]')

with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
    sweep.run("sweep_dask", scheduler=cluster.scheduler_address, progress=False)
same = pathlib.Path("sweep_out/results.csv").read_bytes() == pathlib.Path("sweep_dask/results.csv").read_bytes()
print("results.csv identical on Dask:", same)
