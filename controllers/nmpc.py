r"""A nonlinear offset-free MPC: the velocity-form OfMPC re-linearised every step.

At step k the analytic model (`pdip_mj.lagrangian`, checked against MuJoCo) is linearised at a point
(x̄, ū) and discretised (ZOH at T_s): x(k+1) ≈ A_k x + B_k u + c_k.  In the velocity form the affine term
cancels, Δx(k+1) = A_k Δx(k) + B_k Δu(k), so the QP of `controllers.ofmpc` (`build_qp`) is built on
(A_k, B_k) and stays offset-free without a disturbance model: at a steady state Δx = 0 and y = 0 whatever
the push.  The weights, the terminal weight P_N and the tail gain are the upright design's.  One QP per
step, solved by DAQP (its Hessian changes every step, so the certified active-set maps of the OfMPC do not
apply).

**Where it linearises.**  `NMPC` (``"nmpc"``, the default) linearises at the measured state, (x̄, ū) =
(x̂(k), u(k−1)), and builds and solves the QP when y(k) arrives.  `RTINMPC` (``"nmpc-rti"``) splits the step
as the real-time iteration of acados' SQP-RTI does: after u(k) is known it *prepares* the next QP at the
model's prediction, (x̄, ū) = (x̂(k+1|k), u(k)) with x̂(k+1|k) from the nonlinear model (RK4,
`PREDICTION_SUBSTEPS`): the linearisation, the condensing and DAQP's factorisation of H and A.  When y(k+1)
arrives, the *feedback* phase forms the QP's vectors (one matrix-vector product) and solves it.
`Diagnostics.feedback_time` is the measurement-to-input latency, ``solve_time`` the whole step (in this
synchronous loop the preparation runs inside the call, after u(k) is fixed).  The split changes the
controller only through the point: on the README's antisymmetric plane it stabilises 401 of 441 starts
(0.0802 m·rad) against 399 (0.0798) at the measured state, 1548 against 1541 of 1681 on a 41 × 41 grid of
it (0.4 %, boundary cells); both settle at the same times from the README's starts, and the whole step costs
~16 % more, so the measured state stays the default; ``bench/bench_control.py`` measures both.

**The QP, condensed by recursion** (`CondensedQP`).  With the closed loop Ā = Ã − B̃K of the tail gain K,
Φ_i = Ā^{i+1} (i = 0 … N−1, by repeated doubling) and Γ_j = Ā^j B̃, the predictions of
`controllers.design.prediction` are blocks of these: y(k+1+i) = C̃Φ_i x̃ + Σ_{j ≤ i} C̃Γ_{i−j} c_j, the moves
Δu(k+i) = −K Ā^i x̃ + c_i − Σ_{j < i} KΓ_{i−1−j} c_j.  H, Fᵀ, the input rows (running sums of the moves) and
the cart rows are written from them into arrays allocated once; the QP's vectors are one product
[q; l; u] = G s.  The same QP as `build_qp` on `controllers.design.prediction` to round-off (measured
≤ 2e-14 of each array's largest entry; the tests hold every step of the NMPC's tests to 1e-9).  DAQP keeps
its workspace between steps (``daqp.Model``: H and A updated in place) and starts from the last active set;
a reset drops it.

Why linearise at all: the upright model underestimates the spring's pull between the pendulum tops, which
the current state's linearisation sees; for the trials behind the method and its settings, see the README.

**An infeasible QP.**  With the LQR tail the input limits hold over all N moves (J = N), and far from upright
no N_u free moves keep the tail's inputs −K x̃ within ±u_max: the QP has no solution (the soft cart rows do
not help).  Such a step is solved again with the input rows of the tail's moves N_u … J−1 dropped;
the free moves, and so the applied u(k), stay within the limits.  It is recorded as
`Diagnostics.fallback` = ``"tail_limits_dropped"`` (`TAIL_LIMITS_DROPPED`), the first of the fallbacks; where
the QP is feasible nothing changes.  A converged NMPC on the same problem (``bench/reference_nmpc.py``) applies
IPOPT's least-infeasible iterate there instead.  On the README's antisymmetric plane this holds 399 of 441
starts against 293 with the shifted plan and the LQR taking such steps (the converged NMPC: 432).

Weights, input limits, soft cart limits, observers, diagnostics and the other fallbacks are the OfMPC's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import daqp
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from pdip_mj import lagrangian
from pdip_mj.controllers.base import Diagnostics
from pdip_mj.controllers.design import N_INPUTS, N_OUTPUTS, N_S, N_STATES, N_VELOCITY_STATE, S_X_TILDE
from pdip_mj.controllers.ofmpc import MAX_PARAMETER, MPCOptions, VelocityMPC, input_rows
from pdip_mj.controllers.qp import INFINITY
from pdip_mj.params import CART_OUTPUTS, Params

__all__ = ["PREDICTION_SUBSTEPS", "TAIL_LIMITS_DROPPED", "NMPC", "CondensedQP", "RTINMPC"]

#: RK4 steps per T_s of the real-time iteration's prediction x̂(k+1|k) (2: ~5e-5 from the exact solution at 50 ms).
PREDICTION_SUBSTEPS = 2
#: `Diagnostics.fallback` of a step whose QP was infeasible and was solved without the tail's input limits.
TAIL_LIMITS_DROPPED = "tail_limits_dropped"


class CondensedQP:
    r"""The QP of `controllers.ofmpc.build_qp` on the model linearised at one point, condensed by recursion into
    arrays allocated once, and DAQP's workspace for it; see the module docstring.

    ``prepare(x, u)`` linearises at (x, u) and writes ``H``, ``A`` (v = [c; ε]) and ``G``, the map of
    s = [x̃; u(k−1); 1] to [q; l; u]; ``solve(s)`` forms (``q``, ``l``, ``u``) = G s and solves.  ``Ox``, ``Oc``
    are the `controllers.ofmpc.output_maps` of the prepared model; ``point`` is its (x, u) as given (None before
    the first prepare).  The arrays are overwritten in place by the next call.

    How (per prepare, ~20 numpy calls whatever N): the blocks [Φ_i | Γ_i] = [Ā^{i+1} | Ā^i B̃] side by side in
    one array ``Z``, by doubling (Z's blocks n…2n−1 are Ā^n times blocks 0…n−1: one product each); one product
    ``W Z`` with the stacked maps W = [C̃; −K; Q C̃; −R K; −C̃_carts] gives every block the QP is made of
    (C̃Φ_i, −KΦ_i, C̃Γ_j, −KΓ_j, Q C̃Γ_j, …); one product with a triangle of ones gives the running sums of the
    input rows.  One gather (indices built once) lays these out as block-Toeplitz matrices, row-aligned:
    B₁ = [U_c; Y_c; X_c,N−1], B₂ = [R U_c; Q Y_c (0 for y(k+N)); P_N X_c,N−1] and D = [U_x; Y_x; Φ_{N−1}]
    (the first 2 + 4N rows of B₁ and D are O_c and O_x), and A and G whole; then H = B₁ᵀB₂ and Fᵀ = B₂ᵀD,
    one product each (H is symmetric to round-off, ~1e-16 of its entries; DAQP factorises its upper triangle).

    Args: the ScalarModel linearised; T_s; the output map C (4×8, the velocity form's C̃ = [C I]); the weights
    Q, R, P_N; the tail gain K (2×12, zero for the paper's law); the horizons N, N_u; ``input_rows``: J, the
    moves the input limits hold over; u_max, x_max, the soft penalty ρ and the slack weight w.
    """

    def __init__(self, model: lagrangian.ScalarModel, Ts: float, C: np.ndarray, Q: np.ndarray, R: np.ndarray,
                 P_N: np.ndarray, K: np.ndarray, N: int, Nu: int, input_rows: int, *, u_max: float, x_max: float,
                 soft_penalty: float, slack_weight: float) -> None:
        n, m, p, nx = N_STATES, N_INPUTS, N_OUTPUTS, N_VELOCITY_STATE
        nc, nv, J = m * Nu, m * Nu + 1, input_rows
        self.model, self.Ts, self.N, self.Nu, self.J = model, Ts, N, Nu, J
        self.P_N = P_N
        K = np.asarray(K, float)
        Ct = np.hstack([C, np.eye(p)])
        # ZOH: expm(T_s [[A, B], [0, 0]]); the rows of q̇ are [0, T_s I, 0], those of q̈ the model's, rewritten
        self._E = np.zeros((n + m, n + m))
        self._E[:4, 4:8] = Ts * np.eye(4)
        self._E_rows = self._E[4:8].reshape(-1)  # a view: 40 entries, row-major
        # --- the source of the gather: Z, W Z, the input rows' sums, constants --------------------------------
        width = nx + m  # a block [Φ_i | Γ_i] of Z
        W = np.vstack([Ct, -K, Q @ Ct, -R @ K, -Ct[list(CART_OUTPUTS)]])
        self._W = W
        nw = len(W)
        constants = {"0": 0.0, "1": 1.0, "-1": -1.0, "inf": INFINITY, "-inf": -INFINITY, "u_max": u_max,
                     "-u_max": -u_max, "x_max": x_max, "-x_max": -x_max, "rho": soft_penalty}
        sizes = [("Z", nx * N * width), ("WZ", nw * N * width), ("X", J * width * 2 * m),
                 ("const", len(constants) + 2 * m * m + 2 * m * nx)]
        offset, at = 0, {}
        for name, size in sizes:
            at[name] = offset
            offset += size
        self._src = np.zeros(offset)
        self._Z = self._src[at["Z"]:at["WZ"]].reshape(nx, N * width)
        self._WZ = self._src[at["WZ"]:at["X"]].reshape(nw, N * width)
        # the running sums over the blocks t < i of [−K; K] Z, from [−K | I; K | −I], as one product with a
        # triangle of ones: X_i = [In_x,i | S_i; −In_x,i | −S_i] with u(k+i) − u(k−1) = In_x,i x̃ + Σ_j S_{i−j} c_j
        # (S_0 = I, S_d = I − Σ_{t<d} KΓ_t); X is laid out (i, column of Z's block, row of [−K; K])
        X = self._src[at["X"]:at["const"]].reshape(J, width, 2 * m)
        self._X = X.reshape(J, -1)
        self._X_terms = np.zeros((J, width, 2 * m))
        self._X_terms[0, :nx], self._X_terms[0, nx:] = np.hstack([-K.T, K.T]), np.hstack([np.eye(m), -np.eye(m)])
        self._X_tail = self._X_terms[1:].reshape((J - 1) * width, 2 * m)
        self._Z_sums, self._W_sums = self._Z[:, :width * (J - 1)].T, np.vstack([-K, K]).T
        self._ones = np.tril(np.ones((J, J)))
        # Z's block 0 is [Ā | B̃]: rows 0…7 are [A_d  B_d] @ [[I, 0, 0], [−K_x, −K_y, I]], the rows of y(k−1) [C I 0]
        self._Z[n:, :nx] = np.hstack([C, np.eye(p)])
        self._Z0 = self._Z[:n, :width]
        self._to_Z0 = np.zeros((n + m, width))
        self._to_Z0[:n, :n], self._to_Z0[n:, :nx], self._to_Z0[n:, nx:] = np.eye(n), -K, np.eye(m)
        const = self._src[at["const"]:]
        const[:len(constants)] = list(constants.values())
        c0 = at["const"] + len(constants)
        const[len(constants):] = np.concatenate([np.eye(m).ravel(), R.ravel(), -K.ravel(), K.ravel()])
        index = {name: at["const"] + i for i, name in enumerate(constants)}
        I_idx = (c0 + np.arange(m * m)).reshape(m, m)
        R_idx = I_idx + m * m
        negK_idx = (c0 + 2 * m * m + np.arange(m * nx)).reshape(m, nx)
        Zi = at["Z"] + np.arange(nx * N * width).reshape(nx, N, width)  # Z[a, (t, col)]
        WZi = at["WZ"] + np.arange(nw * N * width).reshape(nw, N, width)
        Xi = at["X"] + np.arange(J * width * 2 * m).reshape(J, width, 2 * m).transpose(2, 0, 1)  # [row, i, col]
        zero = index["0"]
        # the sources of the blocks, (T, rows, cols), by lag t
        Yg, KG = WZi[0:4, :, nx:].transpose(1, 0, 2), WZi[4:6, :, nx:].transpose(1, 0, 2)
        QYg, RKG = WZi[6:10, :, nx:].transpose(1, 0, 2), WZi[10:12, :, nx:].transpose(1, 0, 2)
        Yx, Ux = WZi[0:4, :, :nx].transpose(1, 0, 2), WZi[4:6, :, :nx].transpose(1, 0, 2)
        neg_cart_Yx = WZi[12:14, :, :nx].transpose(1, 0, 2)
        Gamma = Zi[:, :, nx:].transpose(1, 0, 2)
        Yc_cart = Yg[:, list(CART_OUTPUTS)]
        S_blocks, NIx_blocks = Xi[:m, :, nx:].transpose(1, 0, 2), Xi[m:, :, :nx].transpose(1, 0, 2).reshape(J * m, nx)
        i_row, j_col = np.arange(N)[:, None], np.arange(Nu)[None, :]

        def toeplitz(source: np.ndarray, lag: np.ndarray, diagonal: np.ndarray | None = None) -> np.ndarray:
            """Indices of the block matrix with block (i, j) = source[lag[i, j]] (lag ≥ 0), ``diagonal`` where
            lag = −1 (if given), else 0."""
            blocks = source[np.clip(lag, 0, len(source) - 1)]
            blocks = np.where((lag >= 0)[:, :, None, None], blocks, zero)
            if diagonal is not None:
                blocks = np.where((lag == -1)[:, :, None, None], diagonal, blocks)
            rows, cols = lag.shape
            return blocks.transpose(0, 2, 1, 3).reshape(rows * source.shape[1], cols * source.shape[2])

        Uc0 = np.where(j_col[:, :, None, None] == 0, I_idx, zero)[0].transpose(1, 0, 2).reshape(m, nc)
        RUc0 = np.where(j_col[:, :, None, None] == 0, R_idx, zero)[0].transpose(1, 0, 2).reshape(m, nc)
        lag_y, lag_u = i_row - j_col, i_row[1:] - 1 - j_col
        QYc = toeplitz(QYg, np.where(i_row < N - 1, lag_y, -2))  # Q weighs y(k+1 … k+N−1), P_N the last state
        Xc_last = Gamma[(N - 1 - np.arange(Nu))].transpose(1, 0, 2).reshape(nx, nc)
        B1 = np.vstack([Uc0, toeplitz(Yg, lag_y), toeplitz(KG, lag_u, I_idx), Xc_last])
        B2 = np.vstack([RUc0, QYc, toeplitz(RKG, lag_u, R_idx), np.full((nx, nc), zero)])
        D = np.vstack([negK_idx, Yx.reshape(N * p, nx), Ux[:N - 1].reshape((N - 1) * m, nx), Zi[:, N - 1, :nx]])
        # A: the input rows (running sums S_{i−j} of the moves), the cart rows, the slack row
        n_in, n_cart = m * J, 2 * N
        n_rows = n_in + 2 * n_cart + 1
        A = np.full((n_rows, nv), zero)
        A[:n_in, :nc] = toeplitz(S_blocks, (i_row - j_col)[:J])
        A[n_in:n_in + n_cart, :nc] = A[n_in + n_cart:n_in + 2 * n_cart, :nc] = toeplitz(Yc_cart, lag_y)
        A[n_in:n_in + n_cart, nc], A[n_in + n_cart:, nc] = index["-1"], index["1"]
        # G: q = Fᵀx̃ (written after the gather) and ρ; l, u as build_qp's G_l s, G_u s
        tiles = np.tile(np.where(np.eye(m) > 0, index["-1"], zero), (J, 1))
        cart_x = neg_cart_Yx.reshape(n_cart, nx)
        G = np.full((nv + 2 * n_rows + m, N_S), zero)  # the last rows: the free move Δu(k) − c_0 = −K x̃
        G[-m:, :nx] = negK_idx
        G[nc, -1] = index["rho"]
        Gl, Gu = G[nv:nv + n_rows], G[nv + n_rows:nv + 2 * n_rows]
        Gl[:n_in, :nx], Gl[:n_in, nx:nx + m], Gl[:n_in, -1] = NIx_blocks, tiles, index["-u_max"]
        Gu[:n_in, :nx], Gu[:n_in, nx:nx + m], Gu[:n_in, -1] = NIx_blocks, tiles, index["u_max"]
        Gl[n_in:n_in + n_cart, -1] = index["-inf"]
        Gu[n_in:n_in + n_cart, :nx], Gu[n_in:n_in + n_cart, -1] = cart_x, index["x_max"]
        Gl[n_in + n_cart:n_in + 2 * n_cart, :nx], Gl[n_in + n_cart:n_in + 2 * n_cart, -1] = cart_x, index["-x_max"]
        Gu[n_in + n_cart:, -1] = index["inf"]
        # --- the destination: one buffer holding B₁, B₂, D, A and G, filled by one gather --------------------
        parts = [B1, B2, D, A, G]
        self._index = np.concatenate([part.ravel() for part in parts]).astype(np.intp)
        self._dst = np.empty(len(self._index))
        views, offset = [], 0
        for part in parts:
            views.append(self._dst[offset:offset + part.size].reshape(part.shape))
            offset += part.size
        self._B1, self._B2, self._D, self.A, self.G = views
        self._Xc, self._PXc = self._B1[-nx:], self._B2[-nx:]
        self.Ox, self.Oc = self._D[:m + p * N], self._B1[:m + p * N]
        self._Gq_x = self.G[:nc, :nx]
        self.H = np.zeros((nv, nv))
        self.H[nc, nc] = slack_weight
        self._Hc = self.H[:nc, :nc]
        self.rows = {"input": slice(0, n_in), "cart_upper": slice(n_in, n_in + n_cart),
                     "cart_lower": slice(n_in + n_cart, n_in + 2 * n_cart), "slack": slice(n_in + 2 * n_cart, None)}
        self._qlu = np.zeros(nv + 2 * n_rows + m)
        self.q, self.l, self.u = self._qlu[:nv], self._qlu[nv:nv + n_rows], self._qlu[nv + n_rows:nv + 2 * n_rows]
        #: −K x̃ of the last `solve`: Δu(k) = −K x̃ + c_0.
        self.free_move = self._qlu[nv + 2 * n_rows:]
        self._doubling = []  # (power's block, source blocks, target blocks) of each doubling step
        done = 1
        while done < N:
            more = min(done, N - done)
            self._doubling.append((self._Z[:, width * (done - 1):width * (done - 1) + nx],
                                   self._Z[:, :width * more], self._Z[:, width * done:width * (done + more)]))
            done += more
        self.point: tuple[Sequence[float] | np.ndarray, Sequence[float] | np.ndarray] | None = None
        self._tail_rows = slice(m * Nu, n_in)
        self.relaxed = False
        self._solver: Any = None
        self._setup_flag = 0

    def reset(self) -> None:
        """Forget the linearisation and DAQP's workspace (so that no warm start survives)."""
        self.point = None
        self._solver = None

    def prepare(self, x: Sequence[float] | np.ndarray, u: Sequence[float] | np.ndarray) -> None:
        """Linearise at (x, u), discretise, condense: H, A, G, O_x, O_c; DAQP factorises H and A."""
        self.point = (x, u)
        u1, u2 = float(u[0]), float(u[1])
        self._E_rows[:] = self.model.jacobian_rows(x.tolist() if isinstance(x, np.ndarray) else x, u1, u2, self.Ts)
        E = scipy.linalg.expm(self._E)
        np.matmul(E[:N_STATES], self._to_Z0, out=self._Z0)
        for power, source, target in self._doubling:
            np.matmul(power, source, out=target)
        np.matmul(self._W, self._Z, out=self._WZ)
        np.matmul(self._Z_sums, self._W_sums, out=self._X_tail)
        np.matmul(self._ones, self._X_terms.reshape(self.J, -1), out=self._X)
        self._src.take(self._index, out=self._dst, mode="clip")
        np.matmul(self.P_N, self._Xc, out=self._PXc)
        np.matmul(self._B1.T, self._B2, out=self._Hc)  # symmetric to round-off; DAQP reads the upper triangle
        np.matmul(self._B2.T, self._D, out=self._Gq_x)
        if self._solver is None:
            np.matmul(self.G, _CONSTANT, out=self._qlu)  # any bounds: solve() sets the step's
            self._solver = daqp.Model()
            self._setup_flag = self._solver.setup(self.H, self.q, self.A, self.u, self.l)[0]
        else:
            self._setup_flag = self._solver.update(H=self.H, A=self.A)

    def solve(self, s: np.ndarray) -> tuple[np.ndarray | None, int, int]:
        """(v, DAQP's exit flag, iterations) of the prepared QP at parameter s, and `free_move`; v is None unless
        the flag is ≥ 1.  An infeasible QP is solved again without the input rows of the tail's moves (J > N_u;
        ``relaxed`` says so; if that fails too, the step fails with the infeasible flag and the QP's own
        bounds).  After a failure (of the solve, or of DAQP's set-up or update of H and A, e.g. an
        H that is not positive definite), DAQP's workspace is dropped: the next `prepare` builds it afresh."""
        np.matmul(self.G, s, out=self._qlu)
        self.relaxed = False
        flag = self._setup_flag
        if flag >= 0:
            flag = self._solver.update(f=self.q, bupper=self.u, blower=self.l)
        if flag < 0:
            self._solver = None
            return None, flag, 0
        v, _, flag, info = self._solver.solve()
        iterations = int(info["iterations"])
        if flag == INFEASIBLE and self.J > self.Nu:  # DAQP's workspace after an infeasible solve is not reused
            self.l[self._tail_rows], self.u[self._tail_rows] = -INFINITY, INFINITY
            solver = daqp.Model()
            relaxed_flag = solver.setup(self.H, self.q, self.A, self.u, self.l)[0]
            if relaxed_flag >= 0:
                v, _, relaxed_flag, info = solver.solve()
                iterations += int(info["iterations"])
            if relaxed_flag >= 1:
                self._solver, flag, self.relaxed = solver, relaxed_flag, True
            else:  # the step fails as infeasible, with the QP's own bounds: (q, l, u) = G s
                np.matmul(self.G, s, out=self._qlu)
        if flag < 1:
            self._solver = None
            return None, flag, iterations
        return v, flag, iterations


#: s for no motion at u(k−1) = 0: the constant column of G.
_CONSTANT = np.r_[np.zeros(N_S - 1), 1.0]
#: DAQP's exit flag for an infeasible QP.
INFEASIBLE = -1


class NMPC(VelocityMPC):
    """Successive-linearisation offset-free MPC, linearised at the measured state; see the module docstring.

    Args: as `OfMPC` (``params`` is the design model it linearises), with the horizons N = 30, N_u = 8 and
    the LQR tail by default; the solver is DAQP.  ``qp``, ``K_mpc`` and ``condition_number`` describe the
    upright design, which the per-step QP (``workspace``, a `CondensedQP`) replaces.
    """

    name = "nmpc"
    title = "NMPC"
    #: Where step k's QP is linearised: False at (x̂(k), u(k−1)), True at the prediction made after step k−1.
    real_time_iteration = False

    def __init__(self, *, params: Params | None = None, Ts: float | None = None, N: int = 30, Nu: int = 8,
                 Q: ArrayLike | None = None, R: ArrayLike | None = None, terminal: str = "riccati",
                 tail: str | None = "lqr", soft_penalty: float = 1e4, slack_weight: float = 1.0,
                 input_horizon: int | None = None, observer: str | None = None,
                 observer_options: Mapping[str, Any] | None = None) -> None:
        options = MPCOptions(N=N, Nu=Nu, Q=Q, R=R, terminal=terminal, tail=tail, soft_penalty=soft_penalty,
                             slack_weight=slack_weight, input_horizon=input_horizon)
        super().__init__(options, params=params, Ts=Ts, observer=observer, observer_options=observer_options)
        self.model = lagrangian.ScalarModel(self.params)
        self.workspace = CondensedQP(self.model, self.Ts, self.plant.C, self.Q, self.R, self.P_N, self.pred.K,
                                     self.N, self.Nu, input_rows(self.N, self.Nu, self.tail, self.input_horizon),
                                     u_max=self.u_max,
                                     x_max=self.params.x_max, soft_penalty=self.soft_penalty,
                                     slack_weight=self.slack_weight)
        #: True while the workspace holds the QP prepared for the coming step.
        self._prepared = False
        #: (outputs, x̃, plan) of the step's solution, whose predictions _prepare fills in.
        self._predictions: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        super().reset()
        self.workspace.reset()
        self._prepared = False
        self._predictions = None

    def _prediction_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """The `output_maps` of the last linearised model (a shifted plan is predicted with them)."""
        if self.workspace.point is None:
            return super()._prediction_maps()
        return self.workspace.Ox, self.workspace.Oc

    def _solve(self, s: np.ndarray, s_scale: float, x_hat: np.ndarray
               ) -> tuple[np.ndarray | None, np.ndarray | None, Diagnostics]:
        if max(map(abs, x_hat.tolist())) > MAX_PARAMETER:  # (finite: checked by the caller)
            return None, None, Diagnostics(0.0, 0, f"state beyond the QP's range (|x̃| > {MAX_PARAMETER:.0e})")
        if not self._prepared:
            self.workspace.prepare(x_hat, self.u_prev)
        self._prepared = False
        v, flag, iterations = self.workspace.solve(s)
        diag = Diagnostics(0.0, iterations, "solved" if flag >= 1 else f"DAQP exit flag {flag}")
        if v is None:
            return None, None, diag
        if self.workspace.relaxed:
            diag.fallback = TAIL_LIMITS_DROPPED
        plan = v[:-1]
        # [Δu(k); y(k+1 … k+N)]: Δu(k) = −K x̃ + c_0 now, the predictions in _prepare, once u(k) is out
        out = np.empty(len(self.workspace.Ox))
        np.add(self.workspace.free_move, plan[:N_INPUTS], out=out[:N_INPUTS])
        self._predictions = (out, s[S_X_TILDE], plan)
        return plan, out, diag

    def _prepare(self, x_hat: np.ndarray, u: np.ndarray) -> None:
        """The predicted outputs of the plan applied; with the real-time iteration, the next QP, at (x̂(k+1|k),
        u(k)), x̂(k+1|k) the model's RK4 prediction (for a state beyond the QP's range, none: the next step
        prepares at its own estimate)."""
        if self._predictions is not None:  # the applied plan's predicted outputs (Diagnostics.predicted_outputs)
            out, x_tilde, plan = self._predictions
            self._predictions = None
            np.matmul(self.workspace.Ox[N_INPUTS:], x_tilde, out=out[N_INPUTS:])
            out[N_INPUTS:] += self.workspace.Oc[N_INPUTS:] @ plan
        self._prepared = False
        if not self.real_time_iteration or not np.abs(x_hat).max() <= MAX_PARAMETER:  # also NaN
            return
        u1, u2 = u.tolist()
        x_next = self.model.step(x_hat.tolist(), u1, u2, self.Ts, PREDICTION_SUBSTEPS)
        if all(map(math.isfinite, x_next)) and max(map(abs, x_next)) <= MAX_PARAMETER:
            self.workspace.prepare(x_next, u)
            self._prepared = True


class RTINMPC(NMPC):
    """Real-time-iteration NMPC: the next QP prepared at the predicted state; see the module docstring.

    Args: as `NMPC`.  `Diagnostics.feedback_time` is the measurement-to-input latency.
    """

    name = "nmpc-rti"
    title = "NMPC-RTI"
    real_time_iteration = True
