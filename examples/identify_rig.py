"""
Identify a rig from its log
===========================

A log of a rig under a stabilising controller with an excitation added, fitted by :doc:`/identify`: the cart
masses, the spring and the dry frictions, each with its 95 % interval, and what the log cannot tell (here the
viscous cart friction, swamped by the dry one) said instead of fitted as noise. The "rig" is the package's own
plant set off Table I, recorded for 12 s; the floors of :doc:`/identify` need 60 s. The input delay is given
here to keep the example within seconds; adding ``delay`` to the fit searches it over whole physics steps (about
a minute more). On a real rig, record the same way (``pdip-mj simulate ... --excite``) and fit its CSV::

    pdip-mj identify rig.csv --fit M1,M2,ks,Fc1,Fc2,mu1,delay --out fit
"""

import pdip_mj
from pdip_mj import Excitation, Params, Run
from pdip_mj.identification import plot_heldout

rig = Params().replace(M1=1.2, M2=1.0, ks=27.0, Fc1=0.1, Fc2=0.1)  # unknown to the fit
run = Run("lqr", options={"preset": "robust", "delay": 0.01}, params=rig, initial_state=(0.0,) * 8,
          duration=12.0, noise_std=1.68e-3, seed=3, input_delay=0.01, excitation=Excitation(seed=3))
pdip_mj.simulate(run).save("log")  # log/trajectory.csv: what a rig's log holds

fit = pdip_mj.identify("log/trajectory.csv", fit="M1,M2,ks,Fc1,Fc2,mu1", holdout=4.0, input_delay=0.01)
for name, estimate in fit.estimates.items():
    print(f"{name:>5}: {estimate.value:.4g} ± {estimate.half_width:.2g} (truth {getattr(rig, name):.4g})")
for name, why in fit.not_identifiable.items():
    print(f"not identifiable from this log: {name} ({why})")
print(f"held out: RMS {fit.heldout.rms_over_sigma:.2f} x the noise; fitted in {fit.wall_s:.0f} s")

# %%
# The fitted model predicts the last 4 s of the log, which the fit never saw, window by window:
figure = plot_heldout(fit)
