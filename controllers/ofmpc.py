r"""The paper's velocity-form offset-free MPC (Section III-B, slips fixed per ERRATA 9–11), solved with OSQP.

At each step, with :math:`\tilde x(k) = [\hat x(k) - \hat x(k-1);\ y(k-1)]` and :math:`z = [\Delta u(k); \dots;
\Delta u(k+N_u-1)]`, the QP in ``v = [z; ε]`` is

.. math::

   \min_{z,\ ε \ge 0}\ \tfrac12 z^\top H z + \tilde x^\top F z + ρ ε + \tfrac12 w ε^2

   \text{s.t.}\quad -u_{max} \le u(k-1) + \textstyle\sum_{i \le j} \Delta u(k+i) \le u_{max}, \quad j < N_u

   \phantom{\text{s.t.}\quad} -x_{max} - ε \le x_j(k+i) \le x_{max} + ε, \quad i = 1..N,\ j = 1, 2

and u(k) = u(k−1) + Δu*(k) (eq. 24).  Cost and predictions are those of `controllers.design.prediction`;
the terminal weight is the Riccati-recursion weight (``terminal="riccati"``, ERRATA 10) or the printed
S = Q (``terminal="output"``), whose loop is unstable at N = 10.

**Soft cart limits, exact penalty.**  One slack ε ≥ 0 relaxes all 2N cart-position rows, so the QP is
always feasible.  Its linear price ρ is an exact (ℓ∞) penalty: whenever the hard QP is feasible and
ρ > Σ of its cart-row multipliers, the soft QP's solution is the hard QP's with ε = 0.  The default
ρ = 1e4 is about 5× the largest multiplier sum seen on this plant (2.1e3, both carts at 0.9 m heading
out at 0.6 m/s; tested).  A larger ρ slows OSQP down (1e5 left that case unsolved after 4000 iterations).

**Per step** only q, l, u change; they are one affine map of s = [x̃; u(k−1); 1], precomputed, evaluated
into a preallocated buffer (OSQP's ±1e30 stand for ±∞).  OSQP is warm-started; its status is checked.

**When a solve fails** (any status but ``solved``), the controller never applies the non-solution and
never folds it into u(k−1).  It falls back, and records which in `Diagnostics.fallback`:

1. ``"shifted_plan"``: the next move of the last solved plan, while that plan has moves left;
2. ``"lqr"``: the saturated LQR of `controllers.lqr` on the same model and weights.
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sparse

from pdip_mj.controllers import design
from pdip_mj.controllers.base import Controller, Diagnostics
from pdip_mj.errors import InputError, integer, real
from pdip_mj.params import CART_OUTPUTS

OSQP_INFINITY = 1e30
_SOLVED = osqp.SolverStatus.OSQP_SOLVED

#: OSQP settings for this QP.  ADMM only has to find the active set: `OfMPC._refine` then solves the
#: KKT system on it and certifies the result (so OSQP's own polish, which failed on ~25 % of the paper's
#: steps with its defaults, is off).  Measured: Δu within 1e-12 of DAQP on the paper's runs (tests).
DEFAULT_SOLVER_SETTINGS = {
    "eps_abs": 1e-5,
    "eps_rel": 1e-5,
    "polishing": False,
    "check_termination": 5,
    "max_iter": 4000,
    "warm_starting": True,
    "verbose": False,
}


class OfMPC(Controller):
    """Velocity-form offset-free MPC; see the module docstring for the QP.

    Args:
      params: design model `Params` (default: nominal Table I); the plant may differ.
      Ts: sampling period, s (default 0.05).  N, Nu: prediction and control horizons (10, 3).
      Q: 4×4 output weight (default diag(1.5, 0.1, 1.5, 0.1)); R: 2×2 move weight (default 0.05 I).
      terminal: ``"riccati"`` (default) or ``"output"`` (the printed S = Q).
      soft_penalty: ρ, the exact penalty on the cart-limit slack; slack_weight: w, its small quadratic.
      solver_settings: OSQP settings overriding `DEFAULT_SOLVER_SETTINGS`.
      observer: ``"full"`` (default) or ``"kalman"``.
    """

    name = "ofmpc"
    title = "OfMPC"

    def __init__(self, *, params=None, Ts: float | None = None, N: int = 10, Nu: int = 3, Q=None, R=None,
                 terminal: str = "riccati", soft_penalty: float = 1e4, slack_weight: float = 1.0,
                 solver_settings: dict | None = None, observer: str | None = None):
        super().__init__(params, Ts, observer)
        N, Nu = integer("N", N, low=1), integer("Nu", Nu, low=1)
        if Nu > N:
            raise InputError(f"need horizons 1 <= Nu <= N, got N={N!r}, Nu={Nu!r}")
        if terminal not in ("riccati", "output"):
            raise InputError(f"terminal must be 'riccati' or 'output', got {terminal!r}")
        soft_penalty = real("soft_penalty", soft_penalty, low=0.0, strict_low=True)
        slack_weight = real("slack_weight", slack_weight, low=0.0, strict_low=True)
        self.N, self.Nu, self.terminal = N, Nu, terminal
        self.Q, self.R = design.weights(Q, R)
        self.At, self.Bt, self.Ct = design.velocity_form(self.plant)
        Qx = self.Ct.T @ self.Q @ self.Ct
        if terminal == "riccati":
            self.P_N, _ = design.riccati_terminal_weight(self.At, self.Bt, Qx, self.R)
        else:
            self.P_N = Qx
        self.pred = design.prediction(self.At, self.Bt, self.Ct, self.Q, self.R, self.P_N, self.N, self.Nu)
        self.K_mpc = design.unconstrained_gain(self.pred, 2)
        self.lqr_K, _ = design.output_lqr(self.plant, self.Q, self.R)
        self.soft_penalty, self.slack_weight = soft_penalty, slack_weight
        self.solver_settings = {**DEFAULT_SOLVER_SETTINGS, **(solver_settings or {})}
        self._build_qp()
        self.reset()

    # --- offline -------------------------------------------------------------------------------------
    def _build_qp(self) -> None:
        """P and A of the QP once; G, the affine map s = [x̃; u(k−1); 1] ↦ [q; l; u]."""
        m, Nu, N, nx = 2, self.Nu, self.N, self.At.shape[0]
        nz = m * Nu
        cart_rows = [i * 4 + c for i in range(N) for c in CART_OUTPUTS]
        Gx, Px = self.pred.Y_Gamma[cart_rows], self.pred.Y_Phi[cart_rows]
        nc = len(cart_rows)
        Lam = np.kron(np.tril(np.ones((Nu, Nu))), np.eye(m))  # u(k+j) − u(k−1) = Λ z
        T = np.kron(np.ones((Nu, 1)), np.eye(m))  # tiles u(k−1) over the moves
        one = np.ones((nz, 1))
        self.qp_P = sparse.csc_matrix(np.triu(scipy.linalg.block_diag(self.pred.H, self.slack_weight)))
        self.qp_A = sparse.csc_matrix(np.block([
            [Lam, np.zeros((nz, 1))],
            [Gx, -np.ones((nc, 1))],
            [Gx, np.ones((nc, 1))],
            [np.zeros((1, nz)), np.ones((1, 1))],
        ]))
        ns = nx + m + 1
        zero = np.zeros
        q_map = np.block([[self.pred.F.T, zero((nz, m)), zero((nz, 1))],
                          [zero((1, nx + m)), np.full((1, 1), self.soft_penalty)]])
        umax, xmax, inf = self.u_max, self.params.x_max, OSQP_INFINITY
        l_map = np.block([
            [zero((nz, nx)), -T, -umax * one],
            [zero((nc, nx + m)), np.full((nc, 1), -inf)],
            [-Px, zero((nc, m)), np.full((nc, 1), -xmax)],
            [zero((1, ns))],
        ])
        u_map = np.block([
            [zero((nz, nx)), -T, umax * one],
            [-Px, zero((nc, m)), np.full((nc, 1), xmax)],
            [zero((nc, nx + m)), np.full((nc, 1), inf)],
            [zero((1, nx + m)), np.full((1, 1), inf)],
        ])
        self._G = np.vstack([q_map, l_map, u_map])
        self._s = np.zeros(ns)
        self._s[-1] = 1.0
        self._buf = np.empty(self._G.shape[0])
        self._kkt_cache = {}  # active set -> KKT inverse; depends only on P and A
        nv, nrow = nz + 1, self.qp_A.shape[0]
        self._q, self._l, self._u = self._buf[:nv], self._buf[nv:nv + nrow], self._buf[nv + nrow:]
        np.dot(self._G, self._s, out=self._buf)
        self._P_dense = scipy.linalg.block_diag(self.pred.H, self.slack_weight)
        self._A_dense = self.qp_A.toarray()
        self.solver = osqp.OSQP()
        try:
            self.solver.setup(self.qp_P, self._q.copy(), self.qp_A, self._l.copy(), self._u.copy(),
                              **self.solver_settings)
        except ValueError as error:  # OSQP names the unrecognised settings
            raise InputError(f"bad solver_settings: {error}") from None

    def qp_data(self, x_tilde, u_prev):
        """(P, q, A, l, u) of the QP for x̃ and u(k−1): for tests and reference solvers."""
        s = np.concatenate([x_tilde, u_prev, [1.0]])
        q, l, u = np.split(self._G @ s, [len(self._q), len(self._q) + len(self._l)])
        return self.qp_P, q, self.qp_A, l, u

    def _refine(self, y: np.ndarray, tol: float = 1e-9) -> np.ndarray | None:
        r"""The exact QP solution on OSQP's active set, if it satisfies the KKT conditions; else None.

        The rows whose dual ``y`` is nonzero (OSQP: y > 0 upper, y < 0 lower bound active) are held at their
        bounds b_a and :math:`\begin{bmatrix} P & A_a^\top \\ A_a & 0 \end{bmatrix}
        \begin{bmatrix} v \\ λ \end{bmatrix} = \begin{bmatrix} -q \\ b_a \end{bmatrix}` is solved (its inverse
        is cached per active set).  v is accepted only if l ≤ A v ≤ u and λ has the bounds' signs (to ``tol``,
        relative): the KKT conditions then certify it optimal.
        """
        scale = max(1.0, np.abs(y).max())
        upper, lower = y > tol * scale, y < -tol * scale
        key = upper.tobytes() + lower.tobytes()
        cached = self._kkt_cache.get(key)
        if cached is None:
            cached = self._kkt_cache[key] = self._kkt_inverse(upper, lower)
        if cached is False:
            return None
        inverse, rows, sign = cached
        nv = self._P_dense.shape[0]
        bound = np.where(sign > 0, self._u[rows], self._l[rows])
        sol = inverse[:, :nv] @ -self._q + inverse[:, nv:] @ bound
        v, lam = sol[:nv], sol[nv:]
        Av = self._A_dense @ v
        slack = tol * (1.0 + np.abs(Av).max())
        if (Av - self._l).min() < -slack or (self._u - Av).min() < -slack:
            return None
        if lam.size and (sign * lam).min() < -tol * (1.0 + np.abs(lam).max()):
            return None
        return v

    def _kkt_inverse(self, upper: np.ndarray, lower: np.ndarray):
        """(inverse of the KKT matrix, active rows, +1/−1 for upper/lower) for an active set, or False."""
        rows = np.flatnonzero(upper | lower)
        Aa = self._A_dense[rows]
        nv, na = self._P_dense.shape[0], len(rows)
        kkt = np.block([[self._P_dense, Aa.T], [Aa, np.zeros((na, na))]])
        if na > nv or np.linalg.cond(kkt) > 1e12:
            return False
        return np.linalg.inv(kkt), rows, np.where(upper[rows], 1.0, -1.0)

    # --- online --------------------------------------------------------------------------------------
    def reset(self) -> None:
        super().reset()
        self._x_prev = None
        self._y_prev = None
        self._plan = None
        self._shift = 0

    def velocity_state(self, x_hat, y) -> np.ndarray:
        """x̃(k) = [x̂(k) − x̂(k−1); y(k−1)]; at the first step the plant is taken at rest: x(−1) = x(0)."""
        if self._x_prev is None:
            self._x_prev, self._y_prev = x_hat, y
        return np.concatenate([x_hat - self._x_prev, self._y_prev])

    def _control(self, x_hat, y):
        x_tilde = self.velocity_state(x_hat, y)
        self._x_prev, self._y_prev = x_hat, y
        self._s[:-3] = x_tilde
        self._s[-3:-1] = self.u_prev
        np.dot(self._G, self._s, out=self._buf)
        self.solver.update(q=self._q, l=self._l, u=self._u)
        result = self.solver.solve(raise_error=False)
        info = result.info
        diag = Diagnostics(0.0, int(info.iter), str(info.status))
        x = result.x
        if info.status_val == _SOLVED and x is not None and np.isfinite(x).all():
            exact = self._refine(result.y)
            self._plan, self._shift = (x[:-1] if exact is None else exact[:-1]).copy(), 0
            z = self._plan
        elif self._plan is not None and self._shift + 1 < self.Nu:
            self._shift += 1
            z = np.concatenate([self._plan[2 * self._shift:], np.zeros(2 * self._shift)])
            diag.fallback = "shifted_plan"
        else:
            self._plan = None
            diag.fallback = "lqr"
            return -self.lqr_K @ x_hat, diag
        u = self.u_prev + z[:2]
        y_pred = self.pred.Y_Phi @ x_tilde + self.pred.Y_Gamma @ z
        diag.predicted_outputs = y_pred.reshape(self.N, 4)
        return u, diag

