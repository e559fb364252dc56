r"""An input delay in the design and prediction models: the inputs in flight as known states.

A controller with ``delay`` = τ_d (s, any value in [0, `MAX_DELAY`]) knows that the force it commands at
t_k = k T_s acts on the plant from t_k + τ_d.  Write τ_d = (d + f) T_s with d = ⌊τ_d / T_s⌋ whole periods and
0 ≤ f < 1.  Over the period [t_k, t_{k+1}) the plant then feels u(k−d−1) for the first f T_s and u(k−d) for the
rest, so the ZOH discretisation of ẋ = A x + B u is exactly

.. math::  x(k+1) = Φ x(k) + Γ_1 u(k-d-1) + Γ_0 u(k-d), \qquad Φ = e^{A T_s},

           Γ_0 = Γ((1-f) T_s), \quad Γ_1 = e^{A (1-f) T_s}\, Γ(f T_s), \quad Γ(h) = \int_0^h e^{A σ} dσ\, B,

and Γ_0 + Γ_1 = Γ(T_s) = B_d, the ZOH matrix of the whole period (`split_zoh`).  The inputs in flight,
z(k) = [u(k−1); u(k−2); …; u(k−n_q)] with n_q = d + 1 if f > 0, else d, are known exactly to the controller (it
issued them), and make the model finite-dimensional again: on ξ = [x; z],

.. math::  ξ(k+1) = A_ξ ξ(k) + B_ξ u(k), \quad y = C_ξ ξ, \qquad
           A_ξ = \begin{bmatrix} Φ & E \\ 0 & S \end{bmatrix}, \quad
           B_ξ = \begin{bmatrix} B_x \\ I \\ 0 \end{bmatrix}, \quad C_ξ = [C\ \ 0],

with S the block shift (z's block i+1 is block i of the step before), E holding Γ_0 in block d (d ≥ 1) and Γ_1
in block d+1 (f > 0), and B_x = Γ_0 if d = 0, else 0.  With τ_d = 0 (n_q = 0) this is (Φ, B_d, C) itself, the
same arrays: a controller with delay = 0 runs exactly its undelayed code.

A disturbance force on a cart (an estimated push) is not delayed: over a period it enters as B_d d.  An
actuator lag is best told to a controller as more delay, ``delay = input_delay + actuator_tau``: on the rigs
measured that is more robust than modelling the lag exactly (the prototype's report, §3).

`DelayModel` holds these matrices and the time pieces of a period; `InputHistory` the issued inputs at run time.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import scipy.linalg

from pdip_mj import lagrangian
from pdip_mj.errors import real
from pdip_mj.params import Params

__all__ = ["MAX_DELAY", "WHOLE_TOLERANCE", "DelayModel", "InputHistory", "check_delay", "split_zoh"]

#: The longest delay a controller takes, s (the plant's longest input delay): the design's state grows by two
#: numbers a period of it.
MAX_DELAY = 1.0
#: A delay within this fraction of a period of a whole number of periods counts as that whole number.
WHOLE_TOLERANCE = 1e-9
#: Sizes of x and u.
_N, _M = 8, 2


def check_delay(delay: object) -> float:
    """The ``delay`` option, s: a finite number in [0, `MAX_DELAY`], else an `InputError` naming it."""
    return real("delay", delay, low=0.0, high=MAX_DELAY, unit="s")


def split_zoh(A: np.ndarray, B: np.ndarray, Ts: float, f: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Φ, Γ_0, Γ_1) of the module docstring for the continuous (A, B), period T_s and fraction f ∈ [0, 1): two
    matrix exponentials of [[A, B], [0, 0]] (one if f = 0, then Γ_1 = 0)."""
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    late = scipy.linalg.expm(block * ((1.0 - f) * Ts))  # [[e^{A(1−f)T}, Γ((1−f)T)], [0, I]]
    if f == 0.0:
        return late[:n, :n], late[:n, n:], np.zeros((n, m))
    early = scipy.linalg.expm(block * (f * Ts))
    return late[:n, :n] @ early[:n, :n], late[:n, n:], late[:n, :n] @ early[:n, n:]


@dataclasses.dataclass(frozen=True)
class DelayModel:
    """The delay τ_d = (d + f) T_s of one controller and its discrete model; see the module docstring.

    delay, Ts: s.  d, f: whole periods and fraction.  Phi, B_d: the plant's undelayed ZOH.  Gamma0, Gamma1: the
    split of B_d.
    """

    delay: float
    Ts: float
    d: int
    f: float
    Phi: np.ndarray
    B_d: np.ndarray
    Gamma0: np.ndarray
    Gamma1: np.ndarray

    @classmethod
    def of(cls, params: Params, Ts: float, delay: float, Phi: np.ndarray, B_d: np.ndarray) -> DelayModel:
        """The model of ``delay`` for the linearisation of ``params`` at the upright, given its undelayed ZOH
        (Φ, B_d) (the design plant's, so that a whole number of periods reuses them bit for bit)."""
        delay = check_delay(delay)
        periods = delay / Ts
        d = math.floor(periods + WHOLE_TOLERANCE)
        f = periods - d
        f = 0.0 if f < WHOLE_TOLERANCE else f
        if f == 0.0:
            return cls(delay, Ts, d, 0.0, Phi, B_d, B_d, np.zeros_like(B_d))
        _, Gamma0, Gamma1 = split_zoh(*lagrangian.linearize(params), Ts, f)
        return cls(delay, Ts, d, f, Phi, B_d, Gamma0, Gamma1)

    @property
    def n_q(self) -> int:
        """How many past inputs u(k−1) … u(k−n_q) the state carries."""
        return self.d + (1 if self.f > 0.0 else 0)

    @property
    def active(self) -> bool:
        return self.delay > 0.0

    @property
    def riccati_steps(self) -> int:
        """The least number of steps a Riccati recursion on the delayed model must run before its gain may count as
        converged (`pdip_mj.controllers.design.riccati_terminal_weight`'s ``min_steps``): its first n_q gains are
        exactly 0 (no input reaches a weighted output sooner).  0 without delay."""
        return 2 * (self.n_q + 1) if self.active else 0

    def history(self) -> InputHistory:
        """A fresh `InputHistory` for this model (d + 2 inputs; none without delay)."""
        return InputHistory(self.d + 2 if self.active else 0)

    def augmented(self, C: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A_ξ, B_ξ, C_ξ) of the module docstring on ξ = [x; z]; (Φ, B_d, C) themselves without delay."""
        if not self.active:
            return self.Phi, self.B_d, C
        n, m, nq = _N, _M, self.n_q
        size = n + m * nq
        A, B = np.zeros((size, size)), np.zeros((size, m))
        A[:n, :n] = self.Phi
        pieces = [(self.d, self.Gamma0)] + ([(self.d + 1, self.Gamma1)] if self.f > 0.0 else [])
        for block, G in pieces:
            if block == 0:
                B[:n] = G
            else:
                A[:n, n + m * (block - 1):n + m * block] = G
        A[n + m:, n:n + m * (nq - 1)] = np.eye(m * (nq - 1))  # the shift S
        B[n:n + m] = np.eye(m)
        return A, B, np.hstack([C, np.zeros((C.shape[0], size - n))])

    # --- the inputs that act, at run time --------------------------------------------------------------------
    def prediction_input(self, h: InputHistory) -> np.ndarray:
        """What the inputs contributed to x(k) = Φ x(k−1) + …: Γ_0 u(k−1−d) + Γ_1 u(k−2−d), from the history
        ``h`` with u(k−1) pushed (a linear filter's prediction)."""
        out = self.Gamma0 @ h.past[self.d]
        if self.f > 0.0:
            out += self.Gamma1 @ h.past[self.d + 1]
        return out

    def known(self, h: InputHistory) -> np.ndarray:
        """z(k) = [u(k−1); …; u(k−n_q)], the known part of ξ(k), from ``h`` with u(k−1) pushed."""
        return h.past[:self.n_q].reshape(-1).copy()

    def known_before(self, h: InputHistory) -> np.ndarray:
        """z(k−1) = [u(k−2); …; u(k−1−n_q)], from ``h`` with u(k−1) pushed (a velocity form's Δz)."""
        return h.past[1:self.n_q + 1].reshape(-1).copy()

    def segments_last_period(self, past: np.ndarray) -> list[tuple[float, np.ndarray]]:
        """The period just ended, [t_{k−1}, t_k), as (duration, command) pieces in time order, from ``past`` =
        [u(k−1); u(k−2); …]: u(k−2−d) for f T_s (if f > 0), then u(k−1−d)."""
        if self.f == 0.0:
            return [(self.Ts, past[self.d])]
        return [(self.f * self.Ts, past[self.d + 1]), ((1.0 - self.f) * self.Ts, past[self.d])]

    def segments_in_flight(self, past: np.ndarray) -> list[tuple[float, np.ndarray]]:
        """From t_k to t_k + τ_d, when u(k) starts acting, as (duration, command) pieces in time order, from
        ``past`` = [u(k−1); …]: u(k−d−1) for f T_s (if f > 0), then u(k−d) … u(k−1) for T_s each."""
        out = [(self.f * self.Ts, past[self.d])] if self.f > 0.0 else []
        return out + [(self.Ts, past[j - 1]) for j in range(self.d, 0, -1)]

    def flow(self, model: lagrangian.ScalarModel, x: Sequence[float], segments: list[tuple[float, np.ndarray]],
             substeps: int, push: Sequence[float] = (0.0, 0.0)) -> list[float]:
        """The nonlinear model from x through the command ``segments``, the cart forces each piece's command +
        ``push``: RK4, ``substeps`` steps per T_s (at least one per piece)."""
        state = list(x)
        p1, p2 = push
        for duration, u in segments:
            steps = max(1, math.ceil(substeps * duration / self.Ts - WHOLE_TOLERANCE))
            state = model.step(state, float(u[0]) + p1, float(u[1]) + p2, duration, steps)
        return state


class InputHistory:
    """The last ``n`` inputs issued, newest first: ``past[i]`` = u(k−1−i) once u(k−1) is pushed; zeros before the
    first (the plant gets 0 N before the first command arrives)."""

    def __init__(self, n: int) -> None:
        self.past = np.zeros((n, _M))

    def reset(self) -> None:
        self.past[:] = 0.0

    def push(self, u: np.ndarray) -> None:
        if len(self.past):
            self.past[1:] = self.past[:-1]
            self.past[0] = u

    def set(self, other: InputHistory) -> None:
        """Take another history's inputs (newest first; the rows beyond it stay 0)."""
        self.past[:] = 0.0
        rows = min(len(other.past), len(self.past))
        self.past[:rows] = other.past[:rows]
