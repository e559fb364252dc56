"""This checkout against another commit, measured interleaved: is the code no slower?

Run: ``.venv/bin/python bench/bench_versions.py COMMIT [--rounds R]`` (default 7 rounds, about 2 min).  The
other commit is checked out into a temporary git worktree and imported from there (its ``controllers/`` and
``models/`` linked into its ``pdip_mj/`` as the installed package maps them), in this venv.  Each round runs
one child process per version, alternately, so both see the same machine; each child times, after a warm-up:

* ``simulate``: `pdip_mj.simulate` of the OfMPC and of the NMPC, 10 s from x̿ (the median of 5 runs);
* the controller steps: the median whole-step time of those runs (`Diagnostics.solve_time`);
* ``env.step``: stepping the dm_control environment by hand with the OfMPC, 10 s;
* the bare physics loop (``mujoco.mj_step(model, data, nstep=20)`` per control step), the reference.

Printed per quantity: each version's median over the rounds and their ratio (this one / the other); a ratio
within 1.05 is "no slower" on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]

#: The child's measurement: the same code for both versions (only their public API).
CHILD = r"""
import json, time, warnings
import numpy as np
import mujoco
import pdip_mj
from pdip_mj import controllers, paper
warnings.simplefilter("ignore")

def best(f, n=5):
    times = []
    for _ in range(n):
        t = time.perf_counter(); out = f(); times.append(time.perf_counter() - t)
    return float(np.median(times)), out

model = pdip_mj.build_model(); data = mujoco.MjData(model)
def bare():
    mujoco.mj_resetData(model, data)
    for _ in range(200):
        mujoco.mj_step(model, data, 20)
out = {}
for name in ("ofmpc", "nmpc"):
    c = controllers.make(name)
    pdip_mj.simulate(c, paper.X_BARBAR, 10.0)  # warm-up
    out[f"simulate {name}"], tr = best(lambda: pdip_mj.simulate(c, paper.X_BARBAR, 10.0))
    out[f"step {name}"] = float(np.median(tr.solve_time[1:]))
c = controllers.make("ofmpc")
def by_hand():
    env = pdip_mj.load(task_kwargs={"initial_state": paper.X_BARBAR, "time_limit": 10.0})
    ts = env.reset()
    while not ts.last():
        ts = env.step(c(ts))
out["env.step ofmpc"], _ = best(by_hand)
out["bare physics"], _ = best(bare)
print(json.dumps(out))
"""


def child(path: str | None) -> dict:
    env = dict(os.environ)
    if path is not None:
        env["PYTHONPATH"] = path
    result = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True,
                            cwd=tempfile.gettempdir(), check=True)
    return dict(json.loads(result.stdout.strip().splitlines()[-1]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("commit")
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        other = pathlib.Path(scratch) / "other"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(other), args.commit],
                       check=True)
        try:
            for folder in ("controllers", "models"):  # as the package's package-dir maps them
                (other / "pdip_mj" / folder).symlink_to(other / folder)
            rows: dict[str, dict[str, list[float]]] = {"this": {}, "other": {}}
            for _ in range(args.rounds):
                for version, path in (("other", str(other)), ("this", None)):
                    for key, value in child(path).items():
                        rows[version].setdefault(key, []).append(value)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(other)], check=True)
    print(f"this checkout against {args.commit}, {args.rounds} interleaved rounds (medians):")
    for key in rows["this"]:
        mine, theirs = statistics.median(rows["this"][key]), statistics.median(rows["other"][key])
        unit, scale = ("us", 1e6) if key.startswith("step") else ("ms", 1e3)
        print(f"  {key:16s} this {mine * scale:8.2f} {unit}   other {theirs * scale:8.2f} {unit}   "
              f"ratio {mine / theirs:5.3f}")


if __name__ == "__main__":
    main()
