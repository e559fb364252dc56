"""Cross-checks of the MuJoCo model against the analytic Lagrangian and the paper's printed numbers.

Shared by ``pdip-mj check-model`` and the tests, so the numbers a reviewer reads are the ones tested.
"""

from __future__ import annotations

import collections.abc
import dataclasses

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from pdip_mj import lagrangian, paper
from pdip_mj.model import build_model
from pdip_mj.params import Params, as_params

__all__ = ["Box", "CHECK_BOX", "FAR_FROM_UPRIGHT", "NEAR_UPRIGHT", "PRINTED_STIFFNESS_RTOL", "MujocoDynamics",
           "PaperComparison", "describe_box", "linearization_vs_paper", "max_relative_qacc_error",
           "mujoco_linearization", "paper_geometry_deviation", "sample"]

#: A sampling box: the bound on |x_j| (m), |θ_j| (rad), each |q̇_i| and |u_j| (N), keyed as `sample` takes them.
Box = collections.abc.Mapping[str, float]

#: Sampling box of the acceleration check (`describe_box` gives it as text).
CHECK_BOX = {"x": 0.8, "theta": 0.5, "qdot": 2.0, "u": 5.0}

#: The unit of each bound of a box (q̇ mixes m/s and rad/s, so it has none).
_BOX_UNITS = {"x": " m", "theta": " rad", "qdot": "", "u": " N"}


def describe_box(box: Box = CHECK_BOX) -> str:
    """A box as text, ``"|x| <= 0.8 m, |theta| <= 0.5 rad, |qdot| <= 2, |u| <= 5 N"`` for `CHECK_BOX`; a bound
    of 0 reads ``qdot = 0`` (at rest) or ``u = 0 N`` (unforced)."""
    return ", ".join(f"|{name}| <= {bound:g}{_BOX_UNITS[name]}" if bound else f"{name} = 0{_BOX_UNITS[name]}"
                     for name, bound in box.items())


def sample(rng: np.random.Generator, n: int, x: float, theta: float, qdot: float, u: float
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` uniform samples (q, q̇, u) in the box |x_j| ≤ x, |θ_j| ≤ theta, |q̇| ≤ qdot, |u_j| ≤ u: arrays of
    shape (n, 4), (n, 4) and (n, 2)."""
    qbox = np.array([x, theta, x, theta])
    return rng.uniform(-qbox, qbox, (n, 4)), rng.uniform(-qdot, qdot, (n, 4)), rng.uniform(-u, u, (n, 2))


class MujocoDynamics:
    """q̈, M(q) and energy from MuJoCo for a given (q, q̇, u), by ``mj_forward``."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)

    def forward(self, q: ArrayLike, qdot: ArrayLike, u: ArrayLike = (0.0, 0.0)) -> mujoco.MjData:
        """The model's data after ``mj_forward`` at (q, q̇) with cart forces ``u`` (N)."""
        self.data.qpos[:], self.data.qvel[:], self.data.ctrl[:] = q, qdot, u
        mujoco.mj_forward(self.model, self.data)
        return self.data

    def qacc(self, q: ArrayLike, qdot: ArrayLike, u: ArrayLike) -> np.ndarray:
        """MuJoCo's q̈ at (q, q̇, u)."""
        return self.forward(q, qdot, u).qacc.copy()

    def mass_matrix(self, q: ArrayLike) -> np.ndarray:
        """MuJoCo's mass matrix at q (``mj_fullM``), nv × nv."""
        self.forward(q, np.zeros(4))
        M = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, self.data, M)
        return M


def max_relative_qacc_error(params: Params | None = None, n: int = 200, seed: int = 0, geometry: str = "exact",
                            box: Box | None = None, model: mujoco.MjModel | None = None) -> float:
    """max over n samples in ``box`` (default `CHECK_BOX`) of |q̈_MuJoCo − q̈_analytic| / |q̈_analytic| (2-norms),
    MuJoCo's q̈ from ``model`` (default: the one built for ``params``)."""
    params = as_params(params)
    mj = MujocoDynamics(build_model(params) if model is None else model)
    worst = 0.0
    for q, qd, u in zip(*sample(np.random.default_rng(seed), n, **(box or CHECK_BOX))):
        ref = lagrangian.qacc(q, qd, u, params, geometry)
        worst = max(worst, float(np.linalg.norm(mj.qacc(q, qd, u) - ref) / np.linalg.norm(ref)))
    return worst


def paper_geometry_deviation(box: Box, params: Params | None = None, n: int = 500, seed: int = 0) -> float:
    """max relative q̈ difference of the paper's spring geometry from the exact one within ``box``."""
    params = as_params(params)
    worst = 0.0
    for q, qd, u in zip(*sample(np.random.default_rng(seed), n, **box)):
        exact = lagrangian.qacc(q, qd, u, params, "exact")
        paper_qacc = lagrangian.qacc(q, qd, u, params, "paper")
        worst = max(worst, float(np.linalg.norm(paper_qacc - exact) / np.linalg.norm(exact)))
    return worst


#: ERRATA 6's boxes: near the upright (~0.2 %) and further out (~6 %), both with u = 0 and q̇ = 0.
NEAR_UPRIGHT = {"x": 0.05, "theta": 0.05, "qdot": 0.0, "u": 0.0}
FAR_FROM_UPRIGHT = {"x": 0.3, "theta": 0.2, "qdot": 0.0, "u": 0.0}


def mujoco_linearization(params: Params | None = None, eps: float = 1e-6, x0: ArrayLike | None = None,
                         u0: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) by central finite differences of MuJoCo's continuous-time dynamics ẋ = [q̇, q̈] at (x0, u0)
    (default the upright at rest, u = 0)."""
    mj = MujocoDynamics(build_model(params))

    def f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.concatenate([x[4:], mj.qacc(x[:4], x[4:], u)])

    x = np.zeros(8) if x0 is None else np.asarray(x0, float)
    u = np.zeros(2) if u0 is None else np.asarray(u0, float)
    A = np.column_stack([(f(x + eps * e, u) - f(x - eps * e, u)) / (2 * eps) for e in np.eye(8)])
    B = np.column_stack([(f(x, u + eps * e) - f(x, u - eps * e)) / (2 * eps) for e in np.eye(2)])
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
    """The analytic linearisation at the upright (`lagrangian.linearize`) against the paper's printed A and B."""
    A, B = lagrangian.linearize(params)
    diff, diff_B = np.abs(A[4:] - paper.A_ACCEL), np.abs(B[4:] - paper.B_ACCEL)
    printed = paper.A_ACCEL[:, :4]
    agrees = bool(np.all(diff[:, :4] <= PRINTED_STIFFNESS_RTOL * np.abs(printed) + np.vectorize(_half_unit)(printed))
                  and np.all(diff_B <= np.vectorize(_half_unit)(paper.B_ACCEL)))
    return PaperComparison(stiffness=float(diff[:, :4].max()), damping=float(diff[:, 4:].max()), B=float(diff_B.max()),
                           agrees=agrees)
