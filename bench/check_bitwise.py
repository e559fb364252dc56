"""Are two checkouts' trajectories equal bit for bit?  Runs 47 runs (every scenario, the balance ones' LQR twins,
every controller × observer from x̿ at 35 dB, the disturbance form) and saves x, u and measured; compares two saves.

Run: ``python bench/check_bitwise.py save OUT.npz`` under each checkout (``PYTHONPATH=<other checkout>`` for the
other), then ``python bench/check_bitwise.py compare A.npz B.npz``.
"""

from __future__ import annotations

import sys

import numpy as np


def runs() -> dict:
    from pdip_mj import Run, paper, scenarios

    out = dict(scenarios.SCENARIOS)
    for name, run in list(out.items()):
        if run.task == "balance":
            out[name + "-lqr"] = run.replace(controller="lqr", options={})
    base = Run(initial_state=tuple(paper.X_BARBAR), duration=5.0)
    for controller in ("ofmpc", "lqr", "nmpc", "nmpc-rti"):
        for observer in (None, "kalman", "disturbance", "ekf", "disturbance-ekf"):
            out[f"{controller}-{observer}"] = base.replace(controller=controller, observer=observer,
                                                           noise_snr_db=35.0 if observer else None)
    out["ofmpc-disturbance-form"] = base.replace(options={"form": "disturbance"})
    return out


def main() -> None:
    if sys.argv[1:2] == ["save"]:
        import pdip_mj

        arrays = {}
        for name, run in runs().items():
            tr = pdip_mj.simulate(run)
            arrays[f"{name}:x"], arrays[f"{name}:u"], arrays[f"{name}:measured"] = tr.x, tr.u, tr.measured
        np.savez(sys.argv[2], **arrays)
        print(f"{len(arrays) // 3} runs saved to {sys.argv[2]}")
    elif sys.argv[1:2] == ["compare"]:
        a, b = np.load(sys.argv[2]), np.load(sys.argv[3])
        differ = sorted({k.split(":")[0] for k in a.files if k not in b.files or not np.array_equal(a[k], b[k])})
        print(f"{len(a.files) // 3} runs compared; differing: {differ or 'none'}")
        sys.exit(1 if differ else 0)
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main()
