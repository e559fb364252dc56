"""The closed-loop runner: ``pdip_mj.simulate(controller, ...) -> Trajectory``.

The controller is called once per control step T_s with the dm_control ``TimeStep``; its action is held
(zero-order) over the 20 physics steps of the MuJoCo plant that follow.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import pathlib
import tempfile

import numpy as np

from pdip_mj.disturbance import Disturbance
from pdip_mj.params import Params
from pdip_mj.task import load

#: Settling band: every output within 1 cm (carts) and 0.01 rad (pendulums) of zero.
SETTLING_BAND = np.array([0.01, 0.01, 0.01, 0.01])
#: Window at the end of a run over which the steady-state offset is averaged, s.
STEADY_WINDOW = 1.0
OUTPUTS = ("x1", "theta1", "x2", "theta2")
STATES = OUTPUTS + ("x1_dot", "theta1_dot", "x2_dot", "theta2_dot")


@dataclasses.dataclass
class Trajectory:
    """One closed-loop run, sampled at the control steps.

    t: (K+1,) s.  x: (K+1, 8) true states [q, q̇].  measured: (K+1, 4) what the sensors read.
    u: (K, 2) N, applied on [t_k, t_{k+1}).  solve_time (s), iterations, status, fallback: (K,) per step.
    """

    controller: str
    t: np.ndarray
    x: np.ndarray
    measured: np.ndarray
    u: np.ndarray
    solve_time: np.ndarray
    iterations: np.ndarray
    status: list
    fallback: list
    params: Params
    info: dict = dataclasses.field(default_factory=dict)

    @property
    def label(self) -> str:
        """How plots and videos name the run: the controller's label, with the observer's if not full state."""
        return self.info.get("label", self.controller)

    @property
    def y(self) -> np.ndarray:
        """True outputs [x1, θ1, x2, θ2], (K+1, 4)."""
        return self.x[:, :4]

    def settling_time(self, band=SETTLING_BAND) -> float | None:
        """Earliest t after which every output stays within ±band until the end (None: never)."""
        outside = np.any(np.abs(self.y) > band, axis=1)
        if outside[-1]:
            return None
        last = np.flatnonzero(outside)
        return round(float(self.t[last[-1] + 1]), 9) if last.size else 0.0

    def summary(self) -> dict:
        """The numbers a reader of the paper asks for; definitions in the keys' docs (`SUMMARY_DOC`)."""
        p, dt = self.params, np.diff(self.t)
        y = self.y[:-1]
        steady = self.y[self.t >= self.t[-1] - STEADY_WINDOW]
        carts = np.abs(self.x[:, [0, 2]])
        fallbacks = [f for f in self.fallback if f]
        return {
            "controller": self.controller,
            **self.info,
            "duration_s": round(float(self.t[-1]), 9),
            "settling_time_s": self.settling_time(),
            "max_abs_u_N": float(np.abs(self.u).max()),
            "max_abs_x_m": float(carts.max()),
            "max_abs_theta_rad": float(np.abs(self.x[:, [1, 3]]).max()),
            "input_violations": int(np.sum(np.abs(self.u) > p.u_max + 1e-9)),
            "cart_limit_violations": int(np.sum(np.any(carts > p.x_max, axis=1))),
            "iae": dict(zip(OUTPUTS, (np.abs(y) * dt[:, None]).sum(axis=0).tolist())),
            "ise": dict(zip(OUTPUTS, (y**2 * dt[:, None]).sum(axis=0).tolist())),
            "steady_state_offset": dict(zip(OUTPUTS, steady.mean(axis=0).tolist())),
            "max_abs_steady_state_offset": float(np.abs(steady.mean(axis=0)).max()),
            "solve_time_us": {"median": float(np.median(self.solve_time) * 1e6),
                              "p99": float(np.percentile(self.solve_time, 99) * 1e6),
                              "max": float(self.solve_time.max() * 1e6)},
            "fallback_count": len(fallbacks),
            "fallbacks": {name: fallbacks.count(name) for name in sorted(set(fallbacks))},
            "finite": bool(np.isfinite(self.x).all() and np.isfinite(self.u).all()),
            "definitions": SUMMARY_DOC,
        }

    def to_csv(self, path) -> pathlib.Path:
        """One row per control step: t, the 8 states, the 4 measured outputs, u1, u2, solve time and status."""
        path = pathlib.Path(path)
        with path.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(["t", *STATES, *(f"{o}_measured" for o in OUTPUTS), "u1", "u2", "solve_time_s",
                             "iterations", "status", "fallback"])
            for k, t in enumerate(self.t):
                step = ([*self.u[k], self.solve_time[k], self.iterations[k], self.status[k], self.fallback[k] or ""]
                        if k < len(self.u) else [""] * 6)
                writer.writerow([f"{t:.4f}", *(f"{v:.10g}" for v in self.x[k]),
                                 *(f"{v:.10g}" for v in self.measured[k]), *step])
        return path

    def save(self, out_dir, stem: str = "") -> dict:
        """Write ``{stem}trajectory.csv`` and ``{stem}summary.json`` under ``out_dir``; return their paths."""
        out = pathlib.Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        csv_path = self.to_csv(out / f"{stem}trajectory.csv")
        json_path = out / f"{stem}summary.json"
        json_path.write_text(json.dumps(self.summary(), indent=2) + "\n")
        return {"trajectory": csv_path, "summary": json_path}


def writable_dir(path) -> pathlib.Path:
    """``path`` as a folder, created if needed and checked writable (so a run never ends unable to save)."""
    out = pathlib.Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out):
            pass
    except OSError as error:
        raise ValueError(f"cannot write to output folder {str(out)!r}: {error.strerror or error}") from None
    return out


SUMMARY_DOC = {
    "settling_time_s": "earliest t after which |x_j| <= 0.01 m and |theta_j| <= 0.01 rad until the end; null: never",
    "input_violations": "control steps with |u_j| > u_max",
    "cart_limit_violations": "control steps with |x_j| > x_max",
    "iae": "integral of |y_i| dt over the run (rectangle rule at T_s)",
    "ise": "integral of y_i^2 dt over the run",
    "steady_state_offset": f"mean of y_i over the last {STEADY_WINDOW} s",
    "solve_time_us": "wall time of the whole controller step (estimate, QP data, solve, fallback), microseconds",
}


def simulate(controller, initial_state=None, duration: float = 10.0, params: Params | None = None,
             noise_snr_db: float | None = None, noise_std: float | None = None,
             disturbance: Disturbance | None = None, seed: int = 0, progress: bool = False,
             info: dict | None = None) -> Trajectory:
    """Run ``controller`` on the MuJoCo plant for ``duration`` s and return the `Trajectory`.

    ``params`` is the *plant* (default Table I), which may differ from the controller's design model.
    ``seed`` seeds the task (random start if ``initial_state`` is None, and the measurement noise).
    """
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    plant = Params() if params is None else params
    env = load(task_kwargs={"params": plant, "initial_state": initial_state, "random": seed,
                            "noise_snr_db": noise_snr_db, "noise_std": noise_std, "disturbance": disturbance},
               environment_kwargs={"time_limit": duration})
    steps = int(round(duration / env.control_timestep()))
    t, x, measured, u, solve, iters, status, fallback = [], [], [], [], [], [], [], []
    bar = progress_bar(steps, progress, f"simulating {getattr(controller, 'name', 'controller')}", "step")
    ts = env.reset()
    while True:
        t.append(env.physics.data.time)
        x.append(env.physics.state())
        measured.append(ts.observation["measured"])
        if ts.last():
            break
        action = np.asarray(controller(ts), dtype=float)
        diag = getattr(controller, "diagnostics", None)
        u.append(action)
        solve.append(diag.solve_time if diag else np.nan)
        iters.append(diag.iterations if diag else 0)
        status.append(diag.status if diag else "")
        fallback.append(diag.fallback if diag else None)
        ts = env.step(action)
        bar.update(1)
    bar.close()
    observer = getattr(controller, "observer", None)
    label = getattr(controller, "label", getattr(controller, "name", type(controller).__name__))
    if getattr(observer, "name", "full") != "full":
        label += f" + {getattr(observer, 'label', observer.name)}"
    meta = {"label": label, "observer": getattr(observer, "name", None), "noise_snr_db": noise_snr_db,
            "noise_std": env.task.noise_std, "seed": seed,
            "initial_state": np.asarray(x[0]).tolist(),
            "disturbance": dataclasses.asdict(disturbance) if disturbance else None, **(info or {})}
    return Trajectory(getattr(controller, "name", type(controller).__name__), np.array(t), np.array(x),
                      np.array(measured), np.array(u).reshape(-1, 2), np.array(solve), np.array(iters),
                      status, fallback, plant, meta)


def progress_bar(total: int, enabled: bool, desc: str, unit: str):
    """A tqdm bar of ``total`` ``unit``s, or none if not ``enabled``."""
    from tqdm import tqdm

    # disable=None: shown on a terminal only, so logs and CI output stay clean.
    return tqdm(total=total, desc=desc, unit=unit, disable=None if enabled else True, leave=False)
