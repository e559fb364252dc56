"""The synthetic rig of the identification floors (issue 28): plants drawn as the floors say, and their logs,
recorded on the package's plant with its rig effects (`pdip_mj.Run`'s ``input_delay``, ``noise_std``) under a
recording controller plus the package's excitation (`pdip_mj.identify.Excitation`).

Not part of the package: the recording controller knows the plant (`RecordingLQG` is designed on each plant's
true parameters and delay, standing for the rig's own tuned controller, an idealisation the prototype made too:
the package's delay-aware controllers are another issue's).  `bench/bench_identify.py` uses it.

* `draw_plant`: cart masses and ks ×[0.8, 1.25] (log-uniform), the four viscous frictions ×[0.5, 2]
  (log-uniform), dry cart frictions Fc1, Fc2 uniform in [0, 0.2] N, an input delay of 0 … 20 whole physics
  steps (0 … 50 ms); the pendulums as Table I.
* `record`: 60 s at 20 Hz from rest at the upright, 35 dB noise on the measured positions only (σ = 1.680
  mm / mrad: rms of x̿'s outputs / 10^(35/20), the package's convention), the commanded force logged
  (controller + excitation, clipped to ±5 N), written as the package's trajectory.csv.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import scipy.linalg

import pdip_mj
from pdip_mj import Params, Trajectory, lagrangian, paper
from pdip_mj.controllers.base import Action
from pdip_mj.identify import Excitation
from pdip_mj.params import CONTROL_TIMESTEP, PHYSICS_TIMESTEP

#: 35 dB on the measured positions, m and rad.
SIGMA_35DB = float(np.sqrt(np.mean(np.asarray(paper.X_BARBAR[:4]) ** 2)) / 10 ** (35 / 20))


def draw_plant(rng: np.random.Generator) -> tuple[Params, float]:
    """A plant unlike Table I (module docstring) and its input delay, s."""
    nominal = Params()

    def factor(low: float, high: float) -> float:
        return float(np.exp(rng.uniform(np.log(low), np.log(high))))

    plant = nominal.replace(M1=nominal.M1 * factor(0.8, 1.25), M2=nominal.M2 * factor(0.8, 1.25),
                            ks=nominal.ks * factor(0.8, 1.25), mu1=nominal.mu1 * factor(0.5, 2),
                            mu2=nominal.mu2 * factor(0.5, 2), v1=nominal.v1 * factor(0.5, 2),
                            v2=nominal.v2 * factor(0.5, 2), Fc1=float(rng.uniform(0, 0.2)),
                            Fc2=float(rng.uniform(0, 0.2)))
    return plant, int(rng.integers(0, 21)) * PHYSICS_TIMESTEP


class RecordingLQG:
    """The recording controller: LQR on the linear model augmented with the input in flight, and a
    steady-state Kalman filter on the measured positions that also estimates a constant force per cart (the dry
    friction and the model's error as an equivalent force), cancelled in the command; the excitation is added
    to its command and is a known input to its filter.  Designed for the delay ``tau`` (s, ≤ Ts) on ``params``.
    Q = diag(1.5, 300, 1.5, 300, 0.1 ×4), R = 0.05 I (the prototype had 100; lighter pendulum weights let the
    spring-held antisymmetric oscillation take over on 2–5 of 15 runs)."""

    name = "recording-lqg"
    label = "recording LQG"

    def __init__(self, params: Params, tau: float, excitation: Excitation, q_pole: float = 300.0,
                 r: float = 0.05, q_x: float = 1.5, Rn: float = 0.01, Qd: float = 1.0, q_anti: float = 0.0,
                 q_anti_rate: float = 0.0) -> None:
        A, B = lagrangian.linearize(params)
        Ts = CONTROL_TIMESTEP
        self.Ts, self.u_max = Ts, params.u_max
        f = tau / Ts

        def zoh(T: float) -> tuple[np.ndarray, np.ndarray]:
            M = np.zeros((10, 10))
            M[:8, :8], M[:8, 8:] = A * T, B * T
            E = scipy.linalg.expm(M)
            return E[:8, :8], E[:8, 8:]

        Phi, _ = zoh(Ts)
        E0, G0 = zoh((1 - f) * Ts)
        _, Gf = zoh(f * Ts)
        G1 = E0 @ Gf
        self.Phi, self.G0, self.G1 = Phi, G0, G1
        Pa = np.block([[Phi, G1], [np.zeros((2, 8)), np.zeros((2, 2))]])
        Ga = np.vstack([G0, np.eye(2)])
        Q = np.diag([q_x, q_pole, q_x, q_pole, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0])
        anti = np.zeros(10)
        anti[[1, 3]] = 1.0, -1.0
        anti_rate = np.zeros(10)
        anti_rate[[5, 7]] = 1.0, -1.0
        Q += q_anti * np.outer(anti, anti) + q_anti_rate * np.outer(anti_rate, anti_rate)
        R = r * np.eye(2)
        P = scipy.linalg.solve_discrete_are(Pa, Ga, Q, R)
        self.K = np.linalg.solve(R + Ga.T @ P @ Ga, Ga.T @ P @ Pa)
        self.F = np.block([[Phi, G0 + G1], [np.zeros((2, 8)), np.eye(2)]])
        self.C = np.hstack([np.eye(4), np.zeros((4, 6))])
        Pk = scipy.linalg.solve_discrete_are(self.F.T, self.C.T, np.diag([1.0] * 8 + [Qd] * 2), Rn * np.eye(4))
        self.L = Pk @ self.C.T @ np.linalg.inv(self.C @ Pk @ self.C.T + Rn * np.eye(4))
        self.excitation = excitation
        self.signal = np.zeros((0, 2))
        self.reset()

    def reset(self) -> None:
        self.w_pred: np.ndarray | None = None
        self.u_prev = np.zeros(2)
        self.k = 0

    def __call__(self, time_step: Any) -> Action:
        if time_step.first() or self.w_pred is None:
            self.reset()
        y = np.asarray(time_step.observation["measured"], dtype=float)
        if self.w_pred is None:
            self.w_pred = np.concatenate([y, np.zeros(6)])
        w = self.w_pred + self.L @ (y - self.C @ self.w_pred)
        d = w[8:]
        u = -self.K @ np.concatenate([w[:8], self.u_prev + d]) - d
        if self.k >= len(self.signal):
            self.signal = self.excitation.signal(max(2048, 2 * len(self.signal)), self.Ts)
        sent = np.clip(u + self.signal[self.k], -self.u_max, self.u_max)
        self.k += 1
        x_next = self.Phi @ w[:8] + self.G1 @ (self.u_prev + d) + self.G0 @ (sent + d)
        self.w_pred = np.concatenate([x_next, d])
        self.u_prev = sent
        return Action.of(sent, self.Ts)


@dataclasses.dataclass
class Recording:
    plant: Params
    delay: float
    trajectory: Trajectory

    @property
    def fell(self) -> bool:
        return self.trajectory.fell_at is not None or self.trajectory.off_rails_at is not None

    def truth(self) -> dict:
        return {"params": dataclasses.asdict(self.plant), "input_delay": self.delay,
                "delay_steps": round(self.delay / PHYSICS_TIMESTEP), "sigma": SIGMA_35DB}


def record(plant: Params, delay: float, seed: int, duration: float = 60.0,
           excitation: Excitation | None = None) -> Recording:
    """One log of the floors (module docstring) on ``plant`` with the input delay ``delay`` (s), noise and
    excitation from ``seed``."""
    excitation = excitation or Excitation(seed=seed)
    policy = RecordingLQG(plant, delay, excitation)
    trajectory = pdip_mj.simulate(policy, initial_state=np.zeros(8), duration=duration, params=plant,
                                  noise_std=SIGMA_35DB, seed=seed, input_delay=delay)
    return Recording(plant, delay, trajectory)
