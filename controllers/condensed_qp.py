r"""The NMPC's per-step QP, condensed by recursion (`CondensedQP`), and DAQP's workspace for it; see
`pdip_mj.controllers.nmpc`.

**The QP, condensed by recursion** (`CondensedQP`).  With the closed loop Ā = Ã − B̃K of the tail gain K,
Φ_i = Ā^{i+1} (i = 0 … N−1, by repeated doubling) and Γ_j = Ā^j B̃, the predictions of
`controllers.design.prediction` are blocks of these: y(k+1+i) = C̃Φ_i x̃ + Σ_{j ≤ i} C̃Γ_{i−j} c_j, the moves
Δu(k+i) = −K Ā^i x̃ + c_i − Σ_{j < i} KΓ_{i−1−j} c_j.  H, Fᵀ, the input rows (running sums of the moves) and
the cart rows are written from them into arrays allocated once; the QP's vectors are one product
[q; l; u] = G s.  The same QP as `build_qp` on `controllers.design.prediction` to round-off (measured
≤ 2e-14 of each array's largest entry; the tests hold every step of the NMPC's tests to 1e-9).  DAQP keeps
its workspace between steps (``daqp.Model``: H and A updated in place) and starts from the last active set;
a reset drops it.

**An infeasible QP** (`CondensedQP.solve`): with the LQR tail the input limits hold over all N moves, and far from
upright no N_u free moves keep the tail's inputs within ±u_max; such a QP is solved again without the input rows
of the tail's moves (``relaxed``).

**With an input delay** (``delay``, `pdip_mj.controllers.delay`): the model linearised is discretised by the split
ZOH (two exponentials of the same 10×10 matrix, one for a whole number of periods) and put into the augmented
velocity form on ξ = [x; u(k−1); …; u(k−n_q)].  Only the 8 rows of x of [Ā | B̃] change per step ([Φ E B_x]
times the constant [[I, 0, 0], [−K, I]]); those of the queue ([0 S B_q], the same product) and of y(k−1) are
constant and written once.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import daqp
import numpy as np
import scipy.linalg

from pdip_mj import lagrangian
from pdip_mj.controllers.delay import DelayModel
from pdip_mj.controllers.design import N_INPUTS, N_OUTPUTS, N_S, N_STATES
from pdip_mj.controllers.qp import INFINITY
from pdip_mj.params import CART_OUTPUTS

__all__ = ["INFEASIBLE", "CondensedQP"]

#: DAQP's exit flag for an infeasible QP.
INFEASIBLE = -1
#: s for no motion at u(k−1) = 0: the constant column of G.
_CONSTANT = np.r_[np.zeros(N_S - 1), 1.0]


class CondensedQP:
    r"""The QP of `pdip_mj.controllers.mpc_qp.build_qp` on the model linearised at one point, condensed by
    recursion into arrays allocated once, and DAQP's workspace for it; see the module docstring.

    ``prepare(x, u)`` linearises at (x, u) and writes ``H``, ``A`` (v = [c; ε]) and ``G``, the map of
    s = [x̃; u(k−1); 1] to [q; l; u]; ``solve(s)`` forms (``q``, ``l``, ``u``) = G s and solves.  ``Ox``, ``Oc``
    are the `pdip_mj.controllers.mpc_qp.output_maps` of the prepared model; ``point`` is its (x, u) as given (None
    before the first prepare).  The arrays are overwritten in place by the next call.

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
    moves the input limits hold over; u_max, x_max, the soft penalty ρ and the slack weight w; ``delay``: the
    input delay's model (None: none), with which x̃ and s carry the inputs in flight (module docstring).
    """

    def __init__(self, model: lagrangian.ScalarModel, Ts: float, C: np.ndarray, Q: np.ndarray, R: np.ndarray,
                 P_N: np.ndarray, K: np.ndarray, N: int, Nu: int, input_rows: int, *, u_max: float, x_max: float,
                 soft_penalty: float, slack_weight: float, delay: DelayModel | None = None) -> None:
        n, m, p = N_STATES, N_INPUTS, N_OUTPUTS
        n_xi = n if delay is None else n + m * delay.n_q  # ξ = [x; u(k−1); …; u(k−n_q)]
        nx = n_xi + p  # x̃ = [Δξ; y(k−1)]
        nc, nv, J = m * Nu, m * Nu + 1, input_rows
        self.model, self.Ts, self.N, self.Nu, self.J = model, Ts, N, Nu, J
        self.P_N = P_N
        self.delay = delay
        K = np.asarray(K, float)
        C = np.hstack([C, np.zeros((p, n_xi - n))])  # C_ξ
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
        # (with a delay, the rows of x are [Φ  E  B_x] @ [[I, 0, 0], [−K_ξ, −K_y, I]], those of the queue
        # [0  S  B_q] @ the same, constant, and those of y(k−1) [C_ξ I 0])
        self._Z[n_xi:, :nx] = np.hstack([C, np.eye(p)])
        self._Z0 = self._Z[:n, :width]
        self._to_Z0 = np.zeros((n_xi + m, width))
        self._to_Z0[:n_xi, :n_xi], self._to_Z0[n_xi:, :nx], self._to_Z0[n_xi:, nx:] = np.eye(n_xi), -K, np.eye(m)
        if delay is not None:
            A_xi, B_xi, _ = delay.augmented(np.zeros((p, n)))
            self._Z[n:n_xi, :width] = np.hstack([A_xi[n:], B_xi[n:]]) @ self._to_Z0  # the queue's rows: constant
            self._M = np.zeros((n, n_xi + m))  # [Φ  E  B_x], rewritten each step
            self._late = n + m * (delay.d - 1) if delay.d >= 1 else n_xi  # the columns of Γ_0: E's block d, or B_x
            self._early = n + m * delay.d  # the columns of Γ_1: E's block d + 1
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
        n_s = nx + m + 1  # s = [x̃; u(k−1); 1]
        G = np.full((nv + 2 * n_rows + m, n_s), zero)  # the last rows: the free move Δu(k) − c_0 = −K x̃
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
        self._constant = _CONSTANT if delay is None else np.r_[np.zeros(n_s - 1), 1.0]  # the constant column of G

    def reset(self) -> None:
        """Forget the linearisation and DAQP's workspace (so that no warm start survives)."""
        self.point = None
        self._solver = None

    def prepare(self, x: Sequence[float] | np.ndarray, u: Sequence[float] | np.ndarray) -> None:
        """Linearise at (x, u), discretise, condense: H, A, G, O_x, O_c; DAQP factorises H and A."""
        self.point = (x, u)
        u1, u2 = float(u[0]), float(u[1])
        self._E_rows[:] = self.model.jacobian_rows(x.tolist() if isinstance(x, np.ndarray) else x, u1, u2, self.Ts)
        if self.delay is None:
            E = scipy.linalg.expm(self._E)
            np.matmul(E[:N_STATES], self._to_Z0, out=self._Z0)
        else:
            np.matmul(self._delayed_rows(self.delay), self._to_Z0, out=self._Z0)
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
            np.matmul(self.G, self._constant, out=self._qlu)  # any bounds: solve() sets the step's
            self._solver = daqp.Model()
            self._setup_flag = self._solver.setup(self.H, self.q, self.A, self.u, self.l)[0]
        else:
            self._setup_flag = self._solver.update(H=self.H, A=self.A)

    def _delayed_rows(self, delay: DelayModel) -> np.ndarray:
        """The x rows [Φ  E  B_x] of the linearisation in ``_E`` (= T_s [[A, B], [0, 0]]) with the delay's split
        ZOH (`pdip_mj.controllers.delay.split_zoh`): e^{(1−f)E} and e^{fE} give Φ, Γ_0 and Γ_1."""
        n, m, f, M = N_STATES, N_INPUTS, delay.f, self._M
        late = scipy.linalg.expm(self._E * (1.0 - f)) if f else scipy.linalg.expm(self._E)
        if f:
            early = scipy.linalg.expm(self._E * f)
            np.matmul(late[:n, :n], early[:n, :n], out=M[:, :n])
            np.matmul(late[:n, :n], early[:n, n:], out=M[:, self._early:self._early + m])
        else:
            M[:, :n] = late[:n, :n]
        M[:, self._late:self._late + m] = late[:n, n:]
        return M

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

