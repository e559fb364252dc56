"""`Trajectory`: one closed-loop run sampled at the control steps, its summary and its files."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import pathlib

import numpy as np
from numpy.typing import ArrayLike

from pdip_mj import output_folders
from pdip_mj.errors import InputError, real
from pdip_mj.params import CART_OUTPUTS, OUTPUTS, POLE_OUTPUTS, STATES, Params
from pdip_mj.run_description import Run
from pdip_mj.tasks import CATCH_ANGLE, CATCH_HOLD, FALL_ANGLE, task_class

__all__ = ["FALL_ANGLE", "SETTLING_BAND", "SETTLING_HOLD", "STEADY_WINDOW", "SUCCESS_DOC", "SUMMARY_DOC", "Trajectory",
           "as_band", "band_text", "output_settings", "success_doc"]

#: Settling band: every output within 1 cm (carts) and 0.01 rad (pendulums) of zero.
SETTLING_BAND = np.array([0.01, 0.01, 0.01, 0.01])
#: Window at the end of a run over which the steady-state offset is averaged, s.
STEADY_WINDOW = 1.0
#: A run has settled only if its outputs stay in the band for at least this long before its end, s (a run
#: whose last sample alone is inside has not settled): the same window, so that settled and stabilised agree.
SETTLING_HOLD = STEADY_WINDOW



def as_band(band: ArrayLike) -> np.ndarray:
    """A settling band as the four bounds of [x1, θ1, x2, θ2] (m, rad): one number is all four."""
    try:
        out = np.broadcast_to(np.asarray(band, dtype=float), SETTLING_BAND.shape).copy()
    except (TypeError, ValueError):
        out = np.full(SETTLING_BAND.shape, np.nan)
    if not np.all(np.isfinite(out) & (out > 0)):
        raise InputError(f"a settling band is 1 or 4 positive numbers (m, rad), got {band!r}")
    return out


def band_text(band: ArrayLike = SETTLING_BAND) -> str:
    """``0.01 m / 0.01 rad`` (each output's bound when they differ: ``x1 0.01 m, theta1 0.02 rad, ...``).

    >>> band_text()
    '0.01 m / 0.01 rad'
    >>> band_text([0.01, 0.02, 0.03, 0.02])
    'x1 0.01 m, theta1 0.02 rad, x2 0.03 m, theta2 0.02 rad'
    """
    b = as_band(band)
    carts, poles = b[list(CART_OUTPUTS)], b[list(POLE_OUTPUTS)]
    if np.all(carts == carts[0]) and np.all(poles == poles[0]):
        return f"{carts[0]:g} m / {poles[0]:g} rad"
    return ", ".join(f"{name} {v:g} {'m' if i in CART_OUTPUTS else 'rad'}" for i, (name, v) in
                     enumerate(zip(OUTPUTS, b)))


def success_doc(band: ArrayLike = SETTLING_BAND, hold: float = STEADY_WINDOW) -> str:
    """What `Trajectory.stabilised` means for ``band`` (m, rad) held over the last ``hold`` s."""
    return (f"ran its whole duration, never fell (|theta_j| < {FALL_ANGLE:.4f} rad), no cart past the rail end "
            f"(|x_j| <= x_max), and every output within {band_text(band)} over the last {hold:g} s")


_BAND = band_text(SETTLING_BAND)
#: What `Trajectory.stabilised` means with its defaults (1 cm / 0.01 rad over the last 1 s): the success of a
#: sweep's run unless the sweep gives another band or hold (`success_doc`).
SUCCESS_DOC = success_doc()

SUMMARY_DOC = {
    "settling_time_s": "earliest t after which every output stays within settling_band (m, rad) of the goal until "
                       "the end, held for at least settling_hold_s; null: never",
    "settling_band": f"the band of settling_time_s: |x_j| and |theta_j| bounds (default {_BAND})",
    "settling_hold_s": "how long the outputs must stay in the band before the end for the run to count as settled",
    "off_rails_at_s": "first control step at which a cart is past its rail end, |x_j| > x_max; null: never",
    "input_violations": "control steps with |u_j| > u_max",
    "cart_limit_violations": "control steps with |x_j| > x_max",
    "iae": "integral of |y_i| dt over the run (rectangle rule at T_s)",
    "ise": "integral of y_i^2 dt over the run",
    "steady_state_offset": f"mean of y_i over the last {STEADY_WINDOW:g} s (angles modulo 2 pi for the swing-up)",
    "solve_time_us": "wall time of the whole controller step (estimate, QP data, solve, fallback), microseconds",
    "run": "what ran, whole (pdip_mj.Run.from_dict reads it back; pdip_mj.closed_loop.rerun simulates it again)",
    "controller_settings": "every setting of the controller in effect, defaults resolved (null: not recorded)",
    "control_timestep_s": "the control period Ts used: consecutive samples of trajectory.csv are Ts apart",
    "simulated_s": "time simulated: the run's duration, unless it diverged or stop_on_fall ended it earlier",
    "diverged_at_s": "time at which MuJoCo found the physics diverged and the run was ended; null: it did not",
    "stopped_at_s": "time at which stop_on_fall ended the run (a pendulum fell or a cart left the rails)",
    "fell_at_s": f"first control step at which a pendulum is past horizontal, |theta_j| >= {FALL_ANGLE:.4f} rad "
                 f"(swing-up: after both were held within {CATCH_ANGLE:g} rad of upright for {CATCH_HOLD:g} s, "
                 "or the end if they never were); null: never",
    "stabilised": SUCCESS_DOC,
    "switches": "where a switching controller (the swing-up) changed law: {t (s), to (mode)}, its first included",
    "rig": "the rig's effects on the plant: input_delay (s), actuator_tau (s), force_noise_std (N), "
           "encoder_resolution ([m, rad], null: exact); all zero: the ideal plant",
    "max_abs_u_applied_N": "max |force the actuator applied|, N, each control step's mean over its physics steps "
                           "(after the delay, lag, noise and the ±u_max clip); the ideal actuator applies u clipped",
}


@dataclasses.dataclass
class Trajectory:
    """One closed-loop run, sampled at the control steps t_k = k T_s.

    run: the `Run` that was simulated (its controller options as they were in effect).  label: how plots,
    videos and the CLI name it (``OfMPC + Kalman``).  Ts: the control period used, s.
    t: (K+1,) s.  x: (K+1, 8) true states [q, q̇].  measured: (K+1, 4) what the sensors read.
    u: (K, 2) N, commanded at t_k and held until t_{k+1}.  u_applied: (K, 2) N, the force the rig's actuator
    applied over [t_k, t_{k+1}), its mean over the physics steps (after the delay, lag, noise and clip;
    `pdip_mj.rig`), or None for the ideal actuator, which applies u (`applied`).
    solve_time (s), iterations, status, fallback: (K,) per step.
    x_hat: (K, 8) the state estimate x̂(k) the controller used at each step (NaN if it reports none);
    d_hat: (K, 2) its estimate of constant cart forces, N (NaN without a disturbance observer).
    diverged_at_s, divergence: when and why MuJoCo found the physics diverged (the arrays end there), or None.
    stopped_at_s: when ``run.stop_on_fall`` ended the run early, or None.  versions: of what it ran on.
    mode: (K,) which law acted at each step, for a controller that switches (`Diagnostics.mode`), else None.
    controller_settings: every setting of the controller in effect, its defaults resolved (weights, horizons,
    law, solver settings, observer covariances), as `pdip_mj.controllers.make` records them; None for others.
    """

    run: Run
    label: str
    Ts: float
    t: np.ndarray
    x: np.ndarray
    measured: np.ndarray
    u: np.ndarray
    solve_time: np.ndarray
    iterations: np.ndarray
    status: list
    fallback: list
    x_hat: np.ndarray
    d_hat: np.ndarray
    diverged_at_s: float | None = None
    divergence: str | None = None
    stopped_at_s: float | None = None
    versions: dict = dataclasses.field(default_factory=dict)
    controller_settings: dict | None = None
    mode: list = dataclasses.field(default_factory=list)
    u_applied: np.ndarray | None = None

    @property
    def applied(self) -> np.ndarray:
        """(K, 2) the force applied, N: `u_applied`, or for the ideal actuator u within ±u_max."""
        if self.u_applied is not None:
            return self.u_applied
        return np.clip(self.u, -self.params.u_max, self.params.u_max)

    @property
    def controller(self) -> str:
        """The controller's registered name (``run.controller``)."""
        return self.run.controller

    @property
    def params(self) -> Params:
        """The plant (``run.params``)."""
        return self.run.params

    @property
    def estimation_error(self) -> np.ndarray:
        """x̂(k) − x(k) at the control steps, (K, 8) (NaN where no estimate was reported)."""
        return self.x_hat - self.x[:len(self.x_hat)]

    @property
    def y(self) -> np.ndarray:
        """True outputs [x1, θ1, x2, θ2], (K+1, 4)."""
        return self.x[:, :len(OUTPUTS)]

    @property
    def switches(self) -> list[dict]:
        """Each change of `mode`: ``{"t": s, "to": mode}``, the first step's mode included (empty if none)."""
        out, previous = [], None
        for k, mode in enumerate(self.mode):
            if mode is not None and mode != previous:
                out.append({"t": round(float(self.t[k]), 9), "to": mode})
            previous = mode
        return out

    @property
    def goal_error(self) -> np.ndarray:
        """The outputs relative to the task's goal, (K+1, 4): y itself for the balance task, with the angles
        modulo 2π for the swing-up (`pdip_mj.tasks.Balance.goal_error`).  The settling band bounds these."""
        return task_class(self.run.task).goal_error(self.y)

    @property
    def diverged(self) -> bool:
        """Whether MuJoCo found the physics diverged (`diverged_at_s`)."""
        return self.diverged_at_s is not None

    @property
    def fell_at(self) -> float | None:
        """When the run fell by its task's rule (`pdip_mj.tasks.Balance.fall_rule`): the first sample at which a
        pendulum is past `FALL_ANGLE` (for the swing-up, after the catch, or the last sample if it never came
        up), s; None if it did not fall."""
        rule = task_class(self.run.task).fall_rule()
        for k, y in enumerate(self.y):
            if rule(self.t[k], y):
                return round(float(self.t[k]), 9)
        return round(float(self.t[-1]), 9) if rule.at_end() else None

    def settling_time(self, band: ArrayLike = SETTLING_BAND, hold: float = SETTLING_HOLD) -> float | None:
        """Earliest t after which every output stays within ±band of the goal until the end, for at least
        ``hold`` s (default `SETTLING_HOLD`) (None: never, held too short, or diverged)."""
        outside = np.any(np.abs(self.goal_error) > as_band(band), axis=1)
        if outside[-1] or self.diverged:
            return None
        last = np.flatnonzero(outside)
        settled = round(float(self.t[last[-1] + 1]), 9) if last.size else 0.0
        return settled if self.t[-1] - settled >= _hold(hold) - 1e-9 else None

    @property
    def off_rails_at(self) -> float | None:
        """The first sampled time at which a cart is past its rail end (|x_j| > x_max), s; None if never."""
        off = np.flatnonzero(np.abs(self.x[:, list(CART_OUTPUTS)]).max(axis=1) > self.params.x_max)
        return round(float(self.t[off[0]]), 9) if off.size else None

    def stabilised(self, band: ArrayLike = SETTLING_BAND, hold: float = STEADY_WINDOW) -> bool:
        """The run held and settled: it ran its whole duration, never fell, kept its carts on the rails, and
        every output was within ``band`` (m, rad; one number or 4) over the last ``hold`` s
        (`success_doc`; defaults `SUCCESS_DOC`: 1 cm / 0.01 rad over the last 1 s)."""
        complete = abs(self.t[-1] - self.run.duration) < 1e-9
        carts = np.abs(self.x[:, list(CART_OUTPUTS)]).max(axis=1)
        window = self.t >= self.t[-1] - _hold(hold) - 1e-9
        inside = np.all(np.abs(self.goal_error[window]) <= as_band(band))
        return bool(complete and not self.diverged and self.fell_at is None
                    and not np.any(carts > self.params.x_max) and inside)

    def summary(self, band: ArrayLike = SETTLING_BAND, hold: float = SETTLING_HOLD) -> dict:
        """The numbers a reader of the paper asks for; definitions in the keys' docs (`SUMMARY_DOC`).

        band: the settling band (m and rad; a number for all four outputs), default `SETTLING_BAND`.  hold: how
        long, s, the outputs must stay in it before the end, both for ``settling_time_s`` and ``stabilised``
        (default `SETTLING_HOLD`)."""
        band, hold = as_band(band), _hold(hold)
        p, dt = self.params, np.diff(self.t)
        y = self.y[:-1]
        steady = self.goal_error[self.t >= self.t[-1] - STEADY_WINDOW]
        fell_at = self.fell_at
        carts = np.abs(self.x[:, list(CART_OUTPUTS)])
        fallbacks = [f for f in self.fallback if f]
        solve = self.solve_time if self.solve_time.size else np.full(1, np.nan)
        return {
            "run": self.run.to_dict(),
            "label": self.label,
            "control_timestep_s": self.Ts,
            "controller_settings": self.controller_settings,
            "versions": self.versions,
            "simulated_s": round(float(self.t[-1]), 9),
            "diverged_at_s": self.diverged_at_s,
            "divergence": self.divergence,
            "stopped_at_s": self.stopped_at_s,
            "settling_time_s": self.settling_time(band, hold),
            "settling_band": band.tolist(),
            "settling_hold_s": hold,
            "max_abs_u_N": float(np.abs(self.u).max(initial=0.0)),
            "rig": {**dataclasses.asdict(self.run.effects), "encoder_resolution": None
                    if self.run.encoder_resolution is None else list(self.run.encoder_resolution)},
            "max_abs_u_applied_N": float(np.abs(self.applied).max(initial=0.0)),
            "max_abs_x_m": float(carts.max()),
            "max_abs_theta_rad": float(np.abs(self.x[:, list(POLE_OUTPUTS)]).max()),
            "fell": fell_at is not None,
            "fell_at_s": fell_at,
            "off_rails_at_s": self.off_rails_at,
            "stabilised": self.stabilised(band, hold),
            "switches": self.switches,
            "input_violations": int(np.sum(np.abs(self.u) > p.u_max + 1e-9)),
            "cart_limit_violations": int(np.sum(np.any(carts > p.x_max, axis=1))),
            "iae": dict(zip(OUTPUTS, (np.abs(y) * dt[:, None]).sum(axis=0).tolist())),
            "ise": dict(zip(OUTPUTS, (y**2 * dt[:, None]).sum(axis=0).tolist())),
            "steady_state_offset": dict(zip(OUTPUTS, steady.mean(axis=0).tolist())),
            "max_abs_steady_state_offset": float(np.abs(steady.mean(axis=0)).max()),
            "solve_time_us": {"median": float(np.median(solve) * 1e6),
                              "p99": float(np.percentile(solve, 99) * 1e6),
                              "max": float(solve.max() * 1e6)},
            "fallback_count": len(fallbacks),
            "fallbacks": {name: fallbacks.count(name) for name in sorted(set(fallbacks))},
            "finite": bool(np.isfinite(self.x).all() and np.isfinite(self.u).all()),
            "definitions": {**SUMMARY_DOC, "stabilised": success_doc(band, hold)},
        }

    #: The columns of trajectory.csv.
    COLUMNS = ("t", *STATES, *(f"{o}_measured" for o in OUTPUTS), "u1", "u2", "solve_time_s", "iterations",
               "status", "fallback", "mode", *(f"{s}_hat" for s in STATES), "d1_hat", "d2_hat", "u1_applied",
               "u2_applied")

    def to_csv(self, path: str | os.PathLike[str]) -> pathlib.Path:
        """One row per control step (`COLUMNS`): t, the 8 states, the 4 measured outputs, u1, u2, solve time,
        status, fallback, the law that acted (``mode``: ``pump``/``balance`` for the swing-up, else empty), and the
        controller's estimates x̂ (``x1_hat`` …) and d̂ (``d1_hat``, ``d2_hat``; ``nan`` where there are none),
        and the force applied (``u1_applied``, ``u2_applied``: `applied`)."""
        path = pathlib.Path(path)
        with path.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(self.COLUMNS)
            per_step = len(self.COLUMNS) - 1 - len(STATES) - len(OUTPUTS)  # empty on the last sample
            applied = self.applied
            for k, t in enumerate(self.t):
                mode = self.mode[k] if k < len(self.mode) else None
                step = ([*self.u[k], self.solve_time[k], self.iterations[k], self.status[k], self.fallback[k] or "",
                         mode or "",
                         *(f"{v:.10g}" for v in self.x_hat[k]), *(f"{v:.10g}" for v in self.d_hat[k]),
                         *(f"{v:.10g}" for v in applied[k])]
                        if k < len(self.u) else [""] * per_step)
                writer.writerow([f"{t:.4f}", *(f"{v:.10g}" for v in self.x[k]),
                                 *(f"{v:.10g}" for v in self.measured[k]), *step])
        return path

    def __repr__(self) -> str:
        """Short: the run and its outcome, not its arrays."""
        outcome = (f"fell at {self.fell_at:g} s" if self.fell_at is not None else
                   "settled" if self.settling_time() is not None else "not settled")
        return (f"<Trajectory {self.label}, {self.run.task}, {len(self.u)} steps of {self.Ts:g} s, "
                f"{outcome}>")

    def save(self, out_dir: str | os.PathLike[str], stem: str = "", band: ArrayLike = SETTLING_BAND,
             hold: float = SETTLING_HOLD, overwrite: bool = False) -> dict:
        """Write ``{stem}trajectory.csv`` and ``{stem}summary.json`` (its settling for ``band`` held ``hold`` s,
        at most the run's duration or the default hold) under ``out_dir``; return their paths.

        The folder is guarded as the CLI's are (`pdip_mj.output_folders.staged`): it must be new, empty, or hold
        the outputs of this same save (which are replaced whole); a folder holding other outputs is refused
        unless ``overwrite``, which replaces them whole, so a folder never mixes runs.  The files are written
        aside and moved in together: an error or Ctrl-C leaves the folder as it was."""
        if not isinstance(stem, str) or any(bad in stem for bad in ("/", "\\", "..", "\0")):
            raise InputError(f"stem is a prefix of the file names (no folder, no '..'), got {stem!r}")
        band, hold = as_band(band), _hold(hold, max(self.run.duration, SETTLING_HOLD))
        names = [f"{stem}trajectory.csv", f"{stem}summary.json"]
        with output_folders.staged(out_dir, [self.run.to_dict()], names, output_settings(band, hold),
                                   overwrite) as stage:
            self.write_files(stage.folder, stem, band, hold)
        out = pathlib.Path(out_dir)
        return {"trajectory": out / names[0], "summary": out / names[1]}

    def write_files(self, out_dir: str | os.PathLike[str], stem: str = "", band: ArrayLike = SETTLING_BAND,
                    hold: float = SETTLING_HOLD) -> dict:
        """`save` without the guard, into a folder the caller made for these outputs (the CLI writes a
        comparison's runs into one `pdip_mj.output_folders.staged` folder)."""
        out = pathlib.Path(out_dir)
        csv_path = self.to_csv(out / f"{stem}trajectory.csv")
        json_path = out / f"{stem}summary.json"
        json_path.write_text(json.dumps(self.summary(band, hold), indent=2) + "\n")
        return {"trajectory": csv_path, "summary": json_path}


def output_settings(band: ArrayLike, hold: float) -> dict:
    """What an output folder's list records of how its summaries were made: the band (m, rad) and the hold (s)."""
    return {"settling_band": as_band(band).tolist(), "settling_hold_s": float(hold)}


def _hold(hold: float, duration: float | None = None) -> float:
    """A hold (window) in s: a number >= 0, at most ``duration`` (the run's) when given."""
    return real("hold", hold, low=0.0, high=duration, unit="s")
