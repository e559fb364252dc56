r"""The reference NMPCs for the package's NMPC (`pdip_mj.controllers.nmpc`): the optimal control problem it
approximates with one QP per step, solved to convergence, in CasADi + IPOPT and in do-mpc.

Both are registered controllers of the package's ``bench`` extra (``pip install -e '.[bench]'``: do-mpc,
CasADi, pandas), ``"converged-nmpc"`` (`pdip_mj.controllers.reference.converged.ConvergedNMPC`) and
``"do-mpc"`` (`pdip_mj.controllers.reference.dompc.DoMPC`), full-state feedback by default: they run through
``pdip_mj.simulate`` and ``pdip-mj sweep --controllers converged-nmpc``; without the extra, making one is an
`InputError` saying how to install it.  So is ``"nmpc-iterated"`` (`pdip_mj.controllers.reference.iterated`),
a prototype of the package NMPC iterated.  This module holds what they share: the model in CasADi and the
problem (`OCP`).

**The model.**  ẋ = f(x, u) of `pdip_mj.lagrangian` (exact spring geometry), re-derived here in CasADi
symbolics from its Lagrangian: with T = ½ q̇ᵀM(q)q̇ and V = Σ_j m_j g l_j cos θ_j + ½ k_s (l_d − l_o)²,

.. math::  M(q)\,\ddot q = H u - D\dot q - \big(\dot M(q)\,\dot q - \partial T/\partial q\big) - \partial V/\partial q,
           \qquad \dot M \dot q = \tfrac{\partial (M \dot q)}{\partial q}\,\dot q

(M block-diagonal, cart j with pendulum j, so M⁻¹ is two 2×2 inverses; D = diag(μ1, v1, μ2, v2)).  The
tests hold it to `lagrangian.dynamics` to 1e-10.  The discrete model is its zero-order hold over T_s, x(k+1)
= F(x(k), u(k)), by classical RK4 in `RK4_SUBSTEPS` steps (as `lagrangian.ScalarModel.step`, to round-off:
tested).  At 4 steps of 12.5 ms it is within 1e-4 of the exact flow (256 steps) over |ẋ_j| ≤ 0.5 m/s,
|θ̇_j| ≤ 2 rad/s, |u_j| ≤ 5 N; 1 step is 3e-2 off, 2 steps 2e-3 (the spring's mode is fast).

**The optimal control problem** (the package NMPC's, `pdip_mj.controllers.mpc_qp` and
`pdip_mj.controllers.design`, on the
nonlinear model).  At step k, with x_0 = x̂(k), u_{−1} = u(k−1), y_i = C x_i (the four positions),
Δu_i = u_i − u_{i−1} and the velocity-form state x̃_i = [x_i − x_{i−1}; C x_{i−1}]:

.. math::

   \min_{u_0..u_{N-1},\ x_1..x_N,\ ε \ge 0}\ \tfrac12 \Big[\sum_{i=1}^{N-1} y_i^\top Q y_i
        + \tilde x_N^\top P_N \tilde x_N + \sum_{i=0}^{N-1} Δu_i^\top R\, Δu_i\Big] + ρ ε + \tfrac12 w ε^2

   \text{s.t.}\quad x_{i+1} = F(x_i, u_i),\ i = 0..N-1;\qquad Δu_i = -K \tilde x_i,\ i = N_u..N-1\ \text{(the tail)};

   \phantom{\text{s.t.}\quad} |u_i| \le u_{max},\ i < J;\qquad
   -x_{max} - ε \le x_{j,i} \le x_{max} + ε,\ i = 1..N,\ j = 1, 2.

Q, R, N, N_u, the terminal weight P_N (the Riccati-recursion weight of the upright velocity form), the tail
gain K (the Riccati gain; 0 for the paper's law), J (`pdip_mj.controllers.mpc_qp.input_rows`: N with the LQR tail),
ρ = ``soft_penalty`` and w = ``slack_weight`` are read from the package NMPC built with the same options,
so the numbers are its own.  The package's QP is this problem with F linearised at (x̂(k), u(k−1)) in
velocity form: it predicts x_{i+1} − x_i = A_k (x_i − x_{i−1}) + B_k Δu_i from the measured x̃_0 =
[x̂(k) − x̂(k−1); y(k−1)].  The tail law is the same law here, applied to the nonlinear predictions; its
moves Δu_i, i < N_u, are free in both (the QP's c_i = Δu_i + K x̃_i).  Two differences are inherent: the QP's
prediction starts from the last measured increment x̂(k) − x̂(k−1) where this one starts from x̂(k) alone
(the same to first order when the model is exact; at the first step the QP takes x̂(−1) = x̂(0), a plant at
rest, which ignores the drift of a start off the equilibrium for that one step), and a solution here is a
converged local optimum of the nonconvex problem (IPOPT), the QP's the global optimum of its convex model.

**Where the problem is infeasible.**  The cart limits are soft, the input limits hard over J moves, and with
the LQR tail (J = N) the tail's inputs −K x̃_i are bounded too: from far starts no N_u free moves keep them
within ±u_max, and the problem has no solution (IPOPT: ``Infeasible_Problem_Detected``, or no convergence
in ``max_iter``).  The package's QP is then infeasible too, for the same reason, in its linear model.  On the
antisymmetric map this is where the two differ (see ``bench/bench_reference.py``).

**`ConvergedNMPC`**: this problem by multiple shooting (the variables above; the dynamics, the tail and the
cart rows as constraints, the input limits as bounds), in CasADi (MX, the N intervals one ``map`` of F, F and
its derivatives compiled to machine code, `compiled`), solved by IPOPT (exact Hessian, MUMPS) to ``tol`` =
1e-8 with IPOPT's "acceptable" early exit switched off, so every step that reports ``solved`` has converged
to that tolerance.  Warm start: the previous solution shifted by one step (its last input and state
repeated); a run's first step starts from the tail law's rollout from x̂(0), inputs clipped (`OCP.rollout`),
which satisfies the dynamics.  A step that does not converge (any other IPOPT status) is counted
(``failures``; `Diagnostics.status` holds IPOPT's status) and never applied: the next input of the last
converged plan is (``fallback="shifted_plan"``, as the package's), or, with none, IPOPT's last iterate
(``fallback="iterate"``: after an infeasible verdict, the point of IPOPT's restoration phase, which
minimises the constraints' violation); the next step starts from the last guess shifted again.  (IPOPT
relaxes bounds by 1e-8, relative: ε may end at −1e-8, worth ρε ≈ −1e-4 in the reported cost.)

**`DoMPC`**: the same problem set up as a do-mpc user would, with do-mpc's own ``MPC`` class and its usual
settings (IPOPT through do-mpc's defaults, output suppressed, do-mpc's own warm start from its last
solution, unshifted).  The model is do-mpc's ``"discrete"`` type with the same F (RK4), because the
velocity-form terminal weight needs x_{N−1} beside x_N: the state is [x; x_prev] with x_prev(k+1) = x(k)
(a continuous do-mpc model with its default collocation could not carry it).  Costs ``lterm = ½ yᵀQy``,
``mterm = ½ x̃_NᵀP_N x̃_N``, ``rterm = ½ diag(R)`` (do-mpc's Δu penalty, from the applied u(k−1); R must be
diagonal), input bounds ±u_max at every stage.  What do-mpc cannot express, and the closest choice made:

* no control horizon: all N moves are free (the tail law is not imposed), a relaxation of the problem above;
* soft cart limits are do-mpc's ``set_nl_cons(..., soft_constraint=True, penalty_term_cons=ρ)``: one slack
  per stage and constraint, linear price ρ each (an ℓ1 penalty where the package has one ℓ∞ slack with
  ρε + ½wε²; both exact, so equal whenever the hard limits can be met), on x_0 … x_{N−1} (do-mpc's stages)
  instead of x_1 … x_N.  (On the antisymmetric map the carts stay within ±0.57 m of the ±1 m limits.)

Freeing the tail matters: with all N moves free, the velocity-form terminal weight P_N (a cost-to-go for
the tail law) no longer describes what follows.  On the antisymmetric map do-mpc holds 70 starts without
settling in 8 s (from x1 = −x2 = −9 cm, θ1 = −θ2 = 0.1 rad: |θ_j| up to 0.024 rad in the last second, every
step ``Solve_Succeeded``), and `ConvergedNMPC` with ``Nu=N`` does not settle from there either (0.2 rad):
it is the relaxed problem, not do-mpc.

A do-mpc step is accepted when IPOPT reports ``Solve_Succeeded`` or ``Solved_To_Acceptable_Level`` (do-mpc's
defaults allow the latter); other steps are handled as `ConvergedNMPC`'s.
"""

from __future__ import annotations

import tempfile
from typing import Any

import casadi as ca
import numpy as np

from pdip_mj.params import CART_OUTPUTS, Params, as_params

__all__ = ["ACCEPTABLE", "CONVERGED", "OCP", "RK4_SUBSTEPS", "compiled", "continuous_dynamics", "discrete_dynamics"]

#: RK4 steps per T_s of the discrete model F.
RK4_SUBSTEPS = 4
#: IPOPT statuses `ConvergedNMPC` accepts; `DoMPC` accepts IPOPT's "acceptable" too (do-mpc's defaults).
CONVERGED = ("Solve_Succeeded",)
ACCEPTABLE = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def continuous_dynamics(params: Params | None = None) -> ca.Function:
    """``f(x, u) -> ẋ``, the Lagrangian model of `pdip_mj.lagrangian` (exact geometry) in CasADi SX, derived
    from T and V (module docstring)."""
    p = as_params(params)
    x, u = ca.SX.sym("x", 8), ca.SX.sym("u", 2)
    q, qd = x[:4], x[4:]
    x1, t1, x2, t2 = q[0], q[1], q[2], q[3]
    assert p.J1 is not None and p.J2 is not None  # Params fills them in
    M = ca.SX.zeros(4, 4)
    for k, (Mc, m, l, J, t) in enumerate(((p.M1, p.m1, p.l1, p.J1, t1), (p.M2, p.m2, p.l2, p.J2, t2))):
        i = 2 * k
        M[i, i] = Mc + m
        M[i, i + 1] = M[i + 1, i] = -m * l * ca.cos(t)
        M[i + 1, i + 1] = J + m * l**2
    T = 0.5 * ca.dot(qd, M @ qd)
    r = ca.vertcat(x2 - x1 - p.h * ca.sin(t2) + p.h * ca.sin(t1), p.d, p.h * (ca.cos(t2) - ca.cos(t1)))
    V = p.m1 * p.g * p.l1 * ca.cos(t1) + p.m2 * p.g * p.l2 * ca.cos(t2) + 0.5 * p.ks * (ca.norm_2(r) - p.lo) ** 2
    D = ca.diag(ca.vertcat(p.mu1, p.v1, p.mu2, p.v2))
    H = ca.DM([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    Mdot_qd = ca.jacobian(M @ qd, q) @ qd
    rhs = H @ u - D @ qd - (Mdot_qd - ca.gradient(T, q)) - ca.gradient(V, q)
    qdd = []
    for i in (0, 2):  # M = blkdiag(M₁, M₂): each 2×2 block inverted in closed form
        a, b, d = M[i, i], M[i, i + 1], M[i + 1, i + 1]
        det = a * d - b * b
        qdd += [(d * rhs[i] - b * rhs[i + 1]) / det, (a * rhs[i + 1] - b * rhs[i]) / det]
    return ca.Function("f", [x, u], [ca.vertcat(qd, *qdd)], ["x", "u"], ["xdot"])


def discrete_dynamics(params: Params | None = None, Ts: float = 0.05, substeps: int = RK4_SUBSTEPS) -> ca.Function:
    """``F(x, u) -> x⁺``: `continuous_dynamics` held at u over T_s, classical RK4 in ``substeps`` steps."""
    f = continuous_dynamics(params)
    x, u = ca.SX.sym("x", 8), ca.SX.sym("u", 2)
    dt, z = Ts / substeps, x
    for _ in range(substeps):
        k1 = f(z, u)
        k2 = f(z + 0.5 * dt * k1, u)
        k3 = f(z + 0.5 * dt * k2, u)
        k4 = f(z + dt * k3, u)
        z = z + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return ca.Function("F", [x, u], [z], ["x", "u"], ["x_next"])


def compiled(F: ca.Function) -> ca.Function:
    """``F`` compiled to machine code (CasADi's JIT through the system C compiler, ``-O1``), its derivatives
    too, as they are first built (so the NLP built on it compiles its Jacobian and Hessian: ~1 min).  The
    exact Hessian of F at 4 RK4 steps has ~90 000 SX instructions per interval; CasADi's virtual machine
    evaluates the NLP's 30 of them in ~11 ms, the compiled code in ~1–3 ms."""
    x, u = ca.SX.sym("x", 8), ca.SX.sym("u", 2)
    scratch = tempfile.gettempdir()  # the generated C and the objects, not the working directory
    return ca.Function(F.name() + "_jit", [x, u], [F(x, u)], ["x", "u"], ["x_next"],
                       {"jit": True, "compiler": "shell", "jit_name": "reference_nmpc",
                        "jit_options": {"flags": ["-O1"], "verbose": False, "directory": scratch}})


class OCP:
    """The problem data of the module docstring, read from the package NMPC built with the same options
    (``nmpc``): N, N_u, J, Q, R, P_N, K, u_max, x_max, ρ, w, T_s, C, and the discrete model ``F``.

    ``cost(x0, u_prev, U)`` evaluates the objective of an input sequence U (N×2) on the nonlinear model,
    with the smallest slack its cart rows need (``cost_of``: of given states, in numpy);
    ``rollout(x0, u_prev, moves)`` completes the N_u free moves with the tail law on the nonlinear
    predictions, returning (X, U): the plan a QP solution stands for in this problem.
    """

    def __init__(self, nmpc: Any, substeps: int = RK4_SUBSTEPS, compile: bool = True) -> None:
        self.nmpc = nmpc
        self.params, self.Ts = nmpc.params, nmpc.Ts
        self.N, self.Nu = nmpc.N, nmpc.Nu
        self.J = nmpc.workspace.J
        self.Q, self.R, self.P_N = np.array(nmpc.Q), np.array(nmpc.R), np.array(nmpc.P_N)
        self.K = np.array(nmpc.pred.K)
        self.C = np.array(nmpc.plant.C)
        self.u_max, self.x_max = float(nmpc.u_max), float(nmpc.params.x_max)
        self.rho, self.w = float(nmpc.soft_penalty), float(nmpc.slack_weight)
        self.F = discrete_dynamics(self.params, self.Ts, substeps)
        #: F for the solvers: `compiled` (``compile=True``), else F as it is (CasADi's virtual machine).
        self.F_solver = compiled(self.F) if compile else self.F

    def x_tilde(self, x: Any, x_prev: Any) -> Any:
        """The velocity-form state [x − x_prev; C x_prev] (numpy or CasADi)."""
        return ca.vertcat(x - x_prev, self.C @ x_prev) if isinstance(x, ca.SX | ca.MX) else \
            np.concatenate([x - x_prev, self.C @ x_prev])

    def objective(self, X: Any, U: Any, u_prev: Any, eps: Any) -> Any:
        """The objective of states X (N+1 columns x_0 … x_N), inputs U (N columns) and slack ε (CasADi)."""
        J = 0
        for i in range(1, self.N):
            y = self.C @ X[:, i]
            J += 0.5 * ca.bilin(self.Q, y, y)
        xt = self.x_tilde(X[:, self.N], X[:, self.N - 1])
        J += 0.5 * ca.bilin(self.P_N, xt, xt)
        for i in range(self.N):
            du = U[:, i] - (u_prev if i == 0 else U[:, i - 1])
            J += 0.5 * ca.bilin(self.R, du, du)
        return J + self.rho * eps + 0.5 * self.w * eps**2

    def simulate(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        """x_0 … x_N of the nonlinear model under the inputs U (N×2), as an (N+1)×8 array."""
        X = [np.asarray(x0, float)]
        for u in U:
            X.append(np.asarray(self.F(X[-1], u)).ravel())
        return np.array(X)

    def slack(self, X: np.ndarray) -> float:
        """The smallest ε ≥ 0 the cart rows of x_1 … x_N need."""
        return max(0.0, float(np.abs(X[1:, list(CART_OUTPUTS)]).max()) - self.x_max)

    def cost(self, x0: np.ndarray, u_prev: np.ndarray, U: np.ndarray) -> float:
        """The objective of inputs U (N×2) from x0 on the nonlinear model, with the smallest slack."""
        return self.cost_of(self.simulate(x0, U), U, u_prev)

    def cost_of(self, X: np.ndarray, U: np.ndarray, u_prev: np.ndarray) -> float:
        """`objective` in numpy, of states X ((N+1)×8), inputs U (N×2), with the smallest slack."""
        Y, dU = X[1:self.N] @ self.C.T, np.diff(np.vstack([u_prev, U]), axis=0)
        xt = self.x_tilde(X[self.N], X[self.N - 1])
        eps = self.slack(X)
        return float(0.5 * (np.einsum("ia,ab,ib->", Y, self.Q, Y) + xt @ self.P_N @ xt
                            + np.einsum("ia,ab,ib->", dU, self.R, dU)) + self.rho * eps + 0.5 * self.w * eps**2)

    def rollout(self, x0: np.ndarray, u_prev: np.ndarray, moves: np.ndarray | None = None, clip: bool = False
                ) -> tuple[np.ndarray, np.ndarray]:
        """(X, U): the free moves Δu_0 … Δu_{N_u−1} (N_u×2), then Δu_i = −K x̃_i on the nonlinear model.

        ``moves=None``: the tail law from the start (x_{−1} = x_0, a plant at rest, as the package's first
        step), with ``clip`` each u_i clipped to ±u_max: the cold start's guess, consistent with the dynamics."""
        X, U, u = [np.asarray(x0, float)], [], np.asarray(u_prev, float)
        for i in range(self.N):
            du = moves[i] if moves is not None and i < self.Nu else -self.K @ self.x_tilde(X[i], X[i - 1 if i else 0])
            u = np.clip(u + du, -self.u_max, self.u_max) if clip else u + du
            U.append(u)
            X.append(np.asarray(self.F(X[i], u)).ravel())
        return np.array(X), np.array(U)
