"""One run of a scorecard, simulated in isolation (`score_run`, what the executors apply to each row): a run whose
controller raises, or returns NaN, is a failed run with its error recorded, never the end of the card."""

from __future__ import annotations

import json
import math
import pickle
import threading
import time
import traceback
from typing import TYPE_CHECKING, Any

import numpy as np
from threadpoolctl import threadpool_limits

from pdip_mj import version
from pdip_mj.closed_loop import simulate
from pdip_mj.controllers.base import as_policy
from pdip_mj.controllers.registry import BUILTIN
from pdip_mj.run_description import Run
from pdip_mj.scorecard.protocol import PROTOCOL_VERSION
from pdip_mj.trajectory import Trajectory

if TYPE_CHECKING:  # for the annotations only
    from pdip_mj.controllers.base import Policy

__all__ = ["METRICS", "metrics", "score_run"]

#: The values a run's row records (each None for a run that raised): the performance criteria's.
METRICS = ("time", "energy", "peak_force", "integrated_force", "force_cost", "smoothness", "velocity_cost")
#: The longest error text a row keeps.
_ERROR_CHARS = 300
#: Each worker thread's built-in controllers, by their options (a Dask worker may run several threads).
_built = threading.local()


def metrics(tr: Trajectory) -> dict[str, float | None]:
    """The performance criteria's values of a trajectory (`pdip_mj.scorecard.protocol.PERFORMANCE`), from the force
    applied to the plant (`pdip_mj.Trajectory.applied`) and the true velocities."""
    F = tr.applied
    Ts = tr.Ts
    q_dot = tr.x[:, 4:]
    carts = q_dot[:, [0, 2]]
    steps = len(F)
    if steps == 0:
        return {name: None for name in METRICS}
    mean_cart = 0.5 * (carts[:steps] + carts[1:steps + 1])
    changes = np.diff(F, axis=0)
    return {"time": tr.settling_time(),
            "energy": float(np.sum(np.abs(F * mean_cart)) * Ts),
            "peak_force": float(np.abs(F).max()),
            "integrated_force": float(np.sum(np.abs(F)) * Ts),
            "force_cost": float(np.sum(F**2) * Ts),
            "smoothness": float(np.std(changes)) if changes.size else 0.0,
            "velocity_cost": float(np.sum(q_dot[:steps] ** 2) * Ts)}


def _policy(row: dict) -> Policy:
    """The row's controller: built once per worker thread and reset per run for a built-in controller (reset is
    bit for bit a fresh one: tests/controllers/test_contract.py); else a fresh one for every run (a plug-in's
    state, a call counter say, never carries from one run to the next, whichever worker runs it)."""
    run: Run = row["run"]
    blob = row.get("policy")
    if blob is not None:
        return as_policy(pickle.loads(blob))
    if run.controller not in BUILTIN:
        return run.make_controller()
    cache: dict[str, Policy] = _built.__dict__.setdefault("controllers", {})
    key = _identity(run)
    if key not in cache:
        cache[key] = run.make_controller()
    return cache[key]


def _identity(run: Run) -> str:
    facts = run.to_dict()
    return json.dumps([run.controller, facts["options"], run.observer, facts["observer_options"]])


def score_run(row: dict) -> dict:
    """The row's run simulated, as a line of runs.jsonl: its key, the versions, success, fell, the `METRICS`,
    and ``error`` (None, or the error's type and message: the controller raised, returned NaN, ...).  Only an
    `Exception` is caught (Ctrl-C is not)."""
    run: Run = row["run"]
    out: dict[str, Any] = {"key": row["key"], "pdip_mj": version.__version__, "protocol": PROTOCOL_VERSION}
    start = time.perf_counter()
    try:
        with threadpool_limits(1):
            policy = _policy(row)
            tr = simulate(run, policy=policy)
        values = metrics(tr)
        out.update(success=bool(tr.stabilised()), fell=bool(tr.fell_at is not None or tr.diverged), error=None,
                   **{k: (None if v is None or not math.isfinite(v) else v) for k, v in values.items()})
    except Exception as error:  # the run's failure, not the card's
        _built.__dict__.get("controllers", {}).pop(_identity(run), None)  # its state is unknown now
        text = " ".join(f"{type(error).__name__}: {error}".split())
        where = traceback.extract_tb(error.__traceback__)
        out.update(success=False, fell=False, error=text[:_ERROR_CHARS] + (f" (at {where[-1].name})" if where else ""),
                   **{k: None for k in METRICS})
    out["wall_s"] = time.perf_counter() - start
    return out

