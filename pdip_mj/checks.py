"""Cross-checks of the MuJoCo model against the analytic Lagrangian and the paper's printed numbers.

Shared by ``pdip-mj check-model`` and the tests, so the numbers a reviewer reads are the ones tested.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from pdip_mj import lagrangian, paper
from pdip_mj.model import build_model
from pdip_mj.params import Params

#: Sampling box of the acceleration check: |x| ≤ 0.8 m, |θ| ≤ 0.5 rad, |q̇| ≤ 2, |u| ≤ 5 N.
CHECK_BOX = {"x": 0.8, "theta": 0.5, "qdot": 2.0, "u": 5.0}


def sample(rng: np.random.Generator, n: int, x: float, theta: float, qdot: float, u: float):
    """``n`` uniform samples (q, q̇, u) in the box |x_j| ≤ x, |θ_j| ≤ theta, |q̇| ≤ qdot, |u_j| ≤ u."""
    qbox = np.array([x, theta, x, theta])
    return rng.uniform(-qbox, qbox, (n, 4)), rng.uniform(-qdot, qdot, (n, 4)), rng.uniform(-u, u, (n, 2))


class MujocoDynamics:
    """q̈, M(q) and energy from MuJoCo for a given (q, q̇, u), by ``mj_forward``."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.data = mujoco.MjData(model)

    def forward(self, q, qdot, u=(0.0, 0.0)) -> mujoco.MjData:
        self.data.qpos[:], self.data.qvel[:], self.data.ctrl[:] = q, qdot, u
        mujoco.mj_forward(self.model, self.data)
        return self.data

    def qacc(self, q, qdot, u) -> np.ndarray:
        return self.forward(q, qdot, u).qacc.copy()

    def mass_matrix(self, q) -> np.ndarray:
        self.forward(q, np.zeros(4))
        M = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, self.data, M)
        return M


def max_relative_qacc_error(params: Params | None = None, n: int = 200, seed: int = 0,
                            geometry: str = "exact", box: dict | None = None, model=None) -> float:
    """max over n samples of |q̈_MuJoCo − q̈_analytic| / |q̈_analytic| (2-norms)."""
    params = Params() if params is None else params
    mj = MujocoDynamics(build_model(params) if model is None else model)
    worst = 0.0
    for q, qd, u in zip(*sample(np.random.default_rng(seed), n, **(box or CHECK_BOX))):
        ref = lagrangian.qacc(q, qd, u, params, geometry)
        worst = max(worst, np.linalg.norm(mj.qacc(q, qd, u) - ref) / np.linalg.norm(ref))
    return worst


def paper_geometry_deviation(box: dict, params: Params | None = None, n: int = 500, seed: int = 0) -> float:
    """max relative q̈ difference of the paper's spring geometry from the exact one within ``box``."""
    worst = 0.0
    for q, qd, u in zip(*sample(np.random.default_rng(seed), n, **box)):
        exact = lagrangian.qacc(q, qd, u, params, "exact")
        worst = max(worst, np.linalg.norm(lagrangian.qacc(q, qd, u, params, "paper") - exact) / np.linalg.norm(exact))
    return worst


#: ERRATA 6's boxes: near the upright (~0.2 %) and further out (~6 %), both with u = 0 and q̇ = 0.
NEAR_UPRIGHT = {"x": 0.05, "theta": 0.05, "qdot": 0.0, "u": 0.0}
FAR_FROM_UPRIGHT = {"x": 0.3, "theta": 0.2, "qdot": 0.0, "u": 0.0}


def mujoco_linearization(params: Params | None = None, eps: float = 1e-6, x0=None, u0=None
                         ) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) by central finite differences of MuJoCo's continuous-time dynamics ẋ = [q̇, q̈] at (x0, u0)
    (default the upright at rest, u = 0)."""
    mj = MujocoDynamics(build_model(params))

    def f(x, u):
        return np.concatenate([x[4:], mj.qacc(x[:4], x[4:], u)])

    x0 = np.zeros(8) if x0 is None else np.asarray(x0, float)
    u0 = np.zeros(2) if u0 is None else np.asarray(u0, float)
    A = np.column_stack([(f(x0 + eps * e, u0) - f(x0 - eps * e, u0)) / (2 * eps) for e in np.eye(8)])
    B = np.column_stack([(f(x0, u0 + eps * e) - f(x0, u0 - eps * e)) / (2 * eps) for e in np.eye(2)])
    return A, B


#: ERRATA 7's criterion: each printed stiffness entry agrees within this fraction of itself, plus its rounding.
PRINTED_STIFFNESS_RTOL = 0.0025


@dataclasses.dataclass
class PaperComparison:
    """Largest |analytic − printed| on the stiffness columns, damping columns and B of the paper's A, B, and
    whether the model agrees with the print (`agrees`): each stiffness entry within `PRINTED_STIFFNESS_RTOL`
    of the printed value plus half a unit of its last printed digit, and B within its rounding.

    Why 0.25 %: the worst entry is 9.7292 against the printed 9.71 (0.20 %), and a slip in the model (a
    sign, a dropped term, the rod inertia 1/3 m l², a spring 2 % off) moves entries by 1 % or more (tested).
    """

    stiffness: float
    damping: float
    B: float
    agrees: bool


def _half_unit(value: float) -> float:
    """Half a unit of the last digit printed (19.42 -> 0.005)."""
    text = repr(float(value))
    return 0.5 * 10.0 ** -(len(text.split(".")[1]) if "." in text else 0)


def linearization_vs_paper(params: Params | None = None) -> PaperComparison:
    A, B = lagrangian.linearize(params)
    diff, diff_B = np.abs(A[4:] - paper.A_ACCEL), np.abs(B[4:] - paper.B_ACCEL)
    printed = paper.A_ACCEL[:, :4]
    agrees = bool(np.all(diff[:, :4] <= PRINTED_STIFFNESS_RTOL * np.abs(printed) + np.vectorize(_half_unit)(printed))
                  and np.all(diff_B <= np.vectorize(_half_unit)(paper.B_ACCEL)))
    return PaperComparison(stiffness=diff[:, :4].max(), damping=diff[:, 4:].max(), B=diff_B.max(), agrees=agrees)
