r"""``"nmpc-iterated"`` (the ``bench`` extra), a prototype of the package NMPC iterated: after its one QP, further
linearisations per step along the predicted trajectory, each warm-started from the last, towards the converged
NMPC's optimum (`pdip_mj.controllers.reference.converged`).

The package NMPC (`pdip_mj.controllers.nmpc`) linearises once per step, at (x̂(k), u(k−1)), and uses that one
model over the whole horizon.  `IteratedNMPC` runs that step unchanged (its QP, its fallbacks), takes the
free moves c = [Δu_0; …; Δu_{N_u−1}] of its plan (the velocity-form prediction of the linearised model under
the LQR tail) and then runs up to ``iterations − 1`` Gauss–Newton SQP iterations on the problem of
`pdip_mj.controllers.reference.problem.OCP` (single shooting in c, the tail law Δu_i = −K x̃_i, i ≥ N_u, inside
the prediction):

1. roll the nonlinear model out from x̂(k) under c and the tail (`lagrangian.ScalarModel.step`, the same RK4
   F), and linearise it at every predicted (x_i, u_i): (A_i, B_i) the zero-order hold of the analytic
   Jacobian, as the package discretises its one model (one 10×10 matrix exponential each);
2. propagate the sensitivities δx_{i+1} = A_i δx_i + B_i δu_i, δu_i = δu_{i−1} + δc_i (i < N_u) or
   δu_i = δu_{i−1} − K [δx_i − δx_{i−1}; C δx_{i−1}] (i ≥ N_u), δx_0 = 0, so that the outputs, the moves and
   x̃_N are affine in δc;
3. solve that QP (the same costs, input rows over J moves, soft cart rows with ε and its price) in (δc, ε)
   by DAQP, and step c ← c + δc;

until max |δc| ≤ ``tol`` (N), each step backtracked (lengths `LINE_SEARCH`) until it lowers the merit: the
problem's cost of the rollout plus ρ times the inputs' excess over ±u_max (full steps from a poor plan
can diverge: the nonlinear rollout of the package's plan far out costs 10³ × the optimum).  The start is
the package's plan or the last step's moves shifted, whichever the merit prefers.  ``iterations=1`` is the
package NMPC exactly (tested).  If the package's QP fails, its fallbacks act and nothing is iterated (a
step it solved without the tail's input limits, its QP infeasible, is iterated from); if a later QP fails
(its hard input rows over the tail can be infeasible, as the problem itself can), the step keeps the last
iterate.  The applied input is u(k−1) + Δu_0 of the last iterate.  The QPs use the ZOH of
the Jacobian where the exact derivative of F would make the fixed point the problem's KKT point exactly:
from ½x̿ at rest the first input is 1.4 N from the converged NMPC's after the package's QP, 0.02 N after
3 linearisations and under 1e-3 N after 8 (tested).  Not tuned for speed (each further linearisation
~3–5 ms of numpy and the floats model, most of it the rollouts and the 30 matrix exponentials): a
measurement of what iterating buys, not an implementation.
"""

from __future__ import annotations

import dataclasses
import math

import daqp
import numpy as np
import scipy.linalg

from pdip_mj.controllers.base import Diagnostics
from pdip_mj.controllers.design import N_INPUTS, S_X_TILDE
from pdip_mj.controllers.nmpc import NMPC, NMPCOptions
from pdip_mj.controllers.options import option
from pdip_mj.controllers.reference import bench_extra
from pdip_mj.errors import InputError, integer, real
from pdip_mj.params import CART_OUTPUTS

__all__ = ["LINE_SEARCH", "IteratedNMPC", "IteratedNMPCOptions"]


@dataclasses.dataclass(frozen=True)
class IteratedNMPCOptions(NMPCOptions):
    """The iterated NMPC's options: the package NMPC's and the iterations'."""

    delay: float = option(0.0, "must be 0: its model has no input delay (the package's 'nmpc' takes one)")
    iterations: int = option(3, "the linearisations (QPs) per step at most, the package's first")
    tol: float = option(1e-6, "the move change that ends them, N")
    substeps: int = option(4, "RK4 steps per Ts of the nonlinear model")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.delay:
            raise InputError(f"delay must be 0 for the iterated NMPC (its model has no input delay), got "
                             f"{self.delay!r}; the package's 'nmpc' takes one")
        self._put("iterations", integer("iterations", self.iterations, low=1))
        self._put("tol", real("tol", self.tol, low=0.0))
        self._put("substeps", integer("substeps", self.substeps, low=1))


#: The step lengths the line search tries, in order.
LINE_SEARCH = (1.0, 0.5, 0.25, 0.125, 0.0625)


class IteratedNMPC(NMPC):
    """The package NMPC's step, then up to ``iterations − 1`` further linearisations along the predicted
    trajectory (Gauss–Newton SQP, each warm-started from the last); see the module docstring.

    Options: `IteratedNMPCOptions`, the NMPC's with the linearisations per step at most, the move change that
    ends them and the RK4 steps of the nonlinear model.
    """

    name = "nmpc-iterated"
    title = "NMPC, iterated"

    Options = IteratedNMPCOptions
    options: IteratedNMPCOptions

    def _design(self) -> None:
        problem = bench_extra()
        super()._design()
        o = self.options
        self.ocp = problem.OCP(self, o.substeps, compile=False)
        self.iterations, self.tol, self.substeps = o.iterations, o.tol, o.substeps
        self._E = np.zeros((10, 10))
        self._E[:4, 4:8] = self.Ts * np.eye(4)

    def reset(self) -> None:
        super().reset()
        self._moves: np.ndarray | None = None

    def _solve(self, s: np.ndarray, s_scale: float, x_hat: np.ndarray
               ) -> tuple[np.ndarray | None, np.ndarray | None, Diagnostics]:
        plan, out, diag = super()._solve(s, s_scale, x_hat)
        if plan is None or out is None or self.iterations <= 1:
            self._moves = None
            return plan, out, diag
        # the start: the package's plan or the last step's moves shifted, whichever the merit prefers
        starts = [self._package_moves(s[S_X_TILDE], plan)] + ([] if self._moves is None else [self._moves])
        merits = [self._merit(x_hat, moves) for moves in starts]
        moves, merit = starts[int(np.argmin(merits))], min(merits)
        if not np.isfinite(merit):  # the nonlinear model diverges under every start: the package's step alone
            self._moves = None
            return plan, out, diag
        done = 1
        for _ in range(self.iterations - 1):
            X, U, A, B = self._rollout(x_hat, moves)
            step = self._qp_step(X, U, A, B)
            if step is None:
                break
            done += 1
            step = step.reshape(self.Nu, N_INPUTS)
            for alpha in LINE_SEARCH:  # backtracking: the first step length that lowers the merit
                trial = self._merit(x_hat, moves + alpha * step)
                if trial < merit:
                    moves, merit = moves + alpha * step, trial
                    break
            else:
                break
            if np.abs(alpha * step).max() <= self.tol:
                break
        X, U, _, _ = self._rollout(x_hat, moves, jacobians=False)
        self._moves = np.vstack([moves[1:], U[self.Nu] - U[self.Nu - 1]])  # shifted, the tail's first move added
        out = out.copy()
        out[:N_INPUTS] = moves[0]
        out[N_INPUTS:] = (X[1:] @ self.ocp.C.T).ravel()
        diag.iterations = done
        return plan, out, diag

    def _merit(self, x0: np.ndarray, moves: np.ndarray) -> float:
        """The problem's cost of the moves' rollout plus ρ times the inputs' excess over ±u_max (ℓ1); ∞ if the
        rollout diverges (the package's plan after a step solved without the tail's input limits can)."""
        try:
            X, U, _, _ = self._rollout(x0, moves, jacobians=False)
        except (ValueError, OverflowError):  # math.sin of an infinite angle
            return math.inf
        excess = np.maximum(np.abs(U[:self.ocp.J]) - self.ocp.u_max, 0.0).sum()
        merit = self.ocp.cost_of(X, U, self.u_prev) + self.ocp.rho * float(excess)
        return merit if math.isfinite(merit) else math.inf

    def _package_moves(self, x_tilde: np.ndarray, c: np.ndarray) -> np.ndarray:
        """Δu_0 … Δu_{N_u−1} of the package QP's plan c: Δu_i = −K x̃_i + c_i on its linearised velocity form."""
        assert self.workspace.point is not None
        x, u = self.workspace.point  # where the package's QP was linearised: (x̂(k), u(k−1))
        self._E[4:8] = np.reshape(self.model.jacobian_rows(list(x), float(u[0]), float(u[1]), self.Ts), (4, 10))
        Phi = scipy.linalg.expm(self._E)
        C, K = self.ocp.C, self.ocp.K
        At = np.block([[Phi[:8, :8], np.zeros((8, 4))], [C, np.eye(4)]])
        Bt = np.vstack([Phi[:8, 8:], np.zeros((4, 2))])
        moves, xt = np.zeros((self.Nu, N_INPUTS)), np.asarray(x_tilde, float)
        for i in range(self.Nu):
            moves[i] = -K @ xt + c[N_INPUTS * i:N_INPUTS * (i + 1)]
            xt = At @ xt + Bt @ moves[i]
        return moves

    def _rollout(self, x0: np.ndarray, moves: np.ndarray, jacobians: bool = True
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(X, U, A, B): the nonlinear rollout from x0 under the moves and the tail, and (``jacobians``) the
        ZOH Jacobians at each (x_i, u_i)."""
        ocp, N, Ts, E = self.ocp, self.ocp.N, self.Ts, self._E
        X, U = np.zeros((N + 1, 8)), np.zeros((N, 2))
        A, B = np.zeros((N, 8, 8)), np.zeros((N, 8, 2))
        X[0], u = x0, np.asarray(self.u_prev, float)
        for i in range(N):
            du = moves[i] if i < ocp.Nu else -ocp.K @ ocp.x_tilde(X[i], X[i - 1])
            u = u + du
            U[i] = u
            x = X[i].tolist()
            if jacobians:
                E[4:8] = np.reshape(self.model.jacobian_rows(x, u[0], u[1], Ts), (4, 10))
                Phi = scipy.linalg.expm(E)
                A[i], B[i] = Phi[:8, :8], Phi[:8, 8:]
            X[i + 1] = self.model.step(x, u[0], u[1], Ts, self.substeps)
        return X, U, A, B

    def _qp_step(self, X: np.ndarray, U: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray | None:
        """δc of the QP linearised along (X, U), or None if DAQP fails."""
        ocp, N, Nu, C, K = self.ocp, self.ocp.N, self.Nu, self.ocp.C, self.ocp.K
        nc = 2 * Nu
        Sx, Su = np.zeros((N + 1, 8, nc)), np.zeros((N, 2, nc))
        for i in range(N):
            previous = Su[i - 1] if i else np.zeros((2, nc))
            if i < Nu:
                Su[i] = previous
                Su[i, :, 2 * i:2 * i + 2] += np.eye(2)
            else:
                Su[i] = previous - K @ np.vstack([Sx[i] - Sx[i - 1], C @ Sx[i - 1]])
            Sx[i + 1] = A[i] @ Sx[i] + B[i] @ Su[i]
        # the cost ½ Σ |r + G δc|²_W: the outputs y_1 … y_{N−1}, x̃_N, the moves
        dU = np.diff(np.vstack([self.u_prev, U]), axis=0)
        dSu = np.concatenate([Su[:1], np.diff(Su, axis=0)])
        Gy, ry = C @ Sx[1:N], X[1:N] @ C.T
        Gt = np.vstack([Sx[N] - Sx[N - 1], C @ Sx[N - 1]])
        rt = ocp.x_tilde(X[N], X[N - 1])
        H = (np.einsum("iac,ab,ibd->cd", Gy, ocp.Q, Gy) + Gt.T @ ocp.P_N @ Gt
             + np.einsum("iac,ab,ibd->cd", dSu, ocp.R, dSu))
        q = (np.einsum("iac,ab,ib->c", Gy, ocp.Q, ry) + Gt.T @ ocp.P_N @ rt
             + np.einsum("iac,ab,ib->c", dSu, ocp.R, dU))
        Hv = scipy.linalg.block_diag(0.5 * (H + H.T), ocp.w)
        qv = np.append(q, ocp.rho)
        # rows: the inputs u_i (i < J), the carts x_j − ε ≤ x_max and x_j + ε ≥ −x_max, the slack ε ≥ 0
        J, carts = ocp.J, list(CART_OUTPUTS)
        Gc, xc = Sx[1:, carts].reshape(2 * N, nc), X[1:, carts].ravel()
        rows = np.block([[Su[:J].reshape(2 * J, nc), np.zeros((2 * J, 1))],
                         [Gc, -np.ones((2 * N, 1))], [Gc, np.ones((2 * N, 1))],
                         [np.zeros((1, nc)), np.ones((1, 1))]])
        inf, uJ = 1e30, U[:J].ravel()
        upper = np.concatenate([ocp.u_max - uJ, ocp.x_max - xc, np.full(2 * N, inf), [inf]])
        lower = np.concatenate([-ocp.u_max - uJ, np.full(2 * N, -inf), -ocp.x_max - xc, [0.0]])
        v, _, flag, _ = daqp.solve(Hv, qv, rows, upper, lower, np.zeros(len(upper), dtype=np.int32))
        return np.asarray(v[:-1]) if flag >= 1 else None
