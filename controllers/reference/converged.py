r"""`ConvergedNMPC` (``"converged-nmpc"``, the ``bench`` extra): the package NMPC's problem by multiple
shooting in CasADi, solved by IPOPT to convergence every step; and `ReferenceNMPC`, what it shares with
`pdip_mj.controllers.reference.dompc.DoMPC`.  See `pdip_mj.controllers.reference.problem`."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from pdip_mj.controllers import registry
from pdip_mj.controllers.base import Controller, Diagnostics
from pdip_mj.controllers.nmpc import NMPCOptions
from pdip_mj.controllers.options import option
from pdip_mj.controllers.reference import bench_extra
from pdip_mj.errors import InputError, integer, real
from pdip_mj.params import CART_OUTPUTS

__all__ = ["ConvergedNMPC", "ConvergedNMPCOptions", "ReferenceNMPC"]

#: RK4 steps per T_s of the problem's model (`pdip_mj.controllers.reference.problem.RK4_SUBSTEPS`).
_RK4_SUBSTEPS = 4


@dataclasses.dataclass(frozen=True)
class ConvergedNMPCOptions(NMPCOptions):
    """The converged NMPC's options: the package NMPC's, whose problem it solves, and IPOPT's."""

    delay: float = option(0.0, "must be 0: this problem models no input delay (the package's 'nmpc' takes one)")
    tol: float = option(1e-8, "IPOPT's tolerance (its 'acceptable' early exit off)")
    max_iter: int = option(200, "IPOPT's iteration limit per step")
    substeps: int = option(_RK4_SUBSTEPS, "RK4 steps per Ts of the problem's model")
    compile: bool = option(True, "the model and its derivatives as machine code (~1 min to build, ~10x faster "
                                 "steps), else CasADi's virtual machine (ready in ~1 s)")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.delay:
            raise InputError(f"delay must be 0 for the reference NMPCs (their problem models no input delay), got "
                             f"{self.delay!r}; the package's 'nmpc' takes one")
        self._put("tol", real("tol", self.tol, low=0.0, strict_low=True))
        self._put("max_iter", integer("max_iter", self.max_iter, low=1))
        self._put("substeps", integer("substeps", self.substeps, low=1))
        if not isinstance(self.compile, bool):
            raise InputError(f"compile must be True or False, got {self.compile!r}")


class ReferenceNMPC(Controller):
    """What the two reference NMPCs share: the step's bookkeeping, the failure count and the fallback.

    A subclass sets ``ocp`` (a `pdip_mj.controllers.reference.problem.OCP`) and implements ``_solve(x_hat) ->
    (status, iterations, U, X)`` (the plan u_0 … u_{N−1}, N×2, and its states x_0 … x_N, (N+1)×8, as the solver
    left them) and ``_accepted(status)``.  ``nmpc``: the package NMPC of the same options, the source of every
    number of the problem (its design).
    """

    ocp: Any

    def _design(self) -> None:
        super()._design()
        self.nmpc = registry.make("nmpc", **self._nmpc_options())

    def _nmpc_options(self) -> dict[str, Any]:
        """The package NMPC's options of this problem: the `pdip_mj.controllers.nmpc.NMPCOptions` among these."""
        given = self.options.settings()
        names = {f.name for f in dataclasses.fields(NMPCOptions)} - {"observer", "observer_options"}
        return {k: (self.options.params if k == "params" else v) for k, v in given.items() if k in names}

    def reset(self) -> None:
        super().reset()
        #: Steps of the current run whose solve was not accepted: (step, IPOPT's status).
        self.failures: list[tuple[int, str]] = []
        self._step = 0
        self._plan: tuple[np.ndarray, np.ndarray] | None = None  # the last accepted (U, X), and how far it is used
        self._used = 0

    def _control(self, x_hat: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, Diagnostics]:
        status, iterations, U, X = self._solve(x_hat)
        accepted = self._accepted(status)
        diag = Diagnostics(0.0, iterations, {"Solve_Succeeded": "solved",
                                             "Solved_To_Acceptable_Level": "solved to acceptable level"
                                             }.get(status, status))
        self._step += 1
        if accepted:
            self._plan, self._used = (U, X), 0
        else:
            self.failures.append((self._step - 1, status))
            if self._plan is not None and self._used + 1 < self.ocp.N:
                self._used += 1
                diag.fallback = "shifted_plan"
            elif np.isfinite(U).all():
                self._plan, self._used = (U, X), 0
                diag.fallback = "iterate"
            else:
                self._plan, diag.fallback = None, "zero"
                return np.zeros(2), diag
        assert self._plan is not None
        U, X = self._plan
        predicted = np.full((self.ocp.N, 4), np.nan)
        predicted[:self.ocp.N - self._used] = X[1 + self._used:] @ self.ocp.C.T
        diag.predicted_outputs = predicted
        return U[self._used].copy(), diag

    def _solve(self, x_hat: np.ndarray) -> tuple[str, int, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _accepted(self, status: str) -> bool:
        raise NotImplementedError


class ConvergedNMPC(ReferenceNMPC):
    """The package NMPC's optimal control problem on the nonlinear model, by multiple shooting in CasADi,
    solved by IPOPT to convergence every step; see the module docstring.

    Options: `ConvergedNMPCOptions`, the NMPC's (the problem is the NMPC's with these options) with IPOPT's
    tolerance and iteration limit and the model's RK4 steps and compilation.
    """

    name = "converged-nmpc"
    title = "converged NMPC"

    Options = ConvergedNMPCOptions
    options: ConvergedNMPCOptions

    def _design(self) -> None:
        problem = bench_extra()
        ca = problem.ca
        super()._design()
        o = self.options
        tol, max_iter = o.tol, o.max_iter
        self.ocp = ocp = problem.OCP(self.nmpc, o.substeps, o.compile)
        N, Nu, n, m = ocp.N, ocp.Nu, 8, 2
        U, X, eps = ca.MX.sym("U", m, N), ca.MX.sym("X", n, N), ca.MX.sym("eps")
        x0, u_prev = ca.MX.sym("x0", n), ca.MX.sym("u_prev", m)
        Xa = ca.horzcat(x0, X)  # x_0 … x_N
        g_tail = [U[:, i] - U[:, i - 1] + ocp.K @ ocp.x_tilde(Xa[:, i], Xa[:, i - 1]) for i in range(Nu, N)]
        carts = X[list(CART_OUTPUTS), :]
        # continuity, the tail, the cart rows x_j − ε ≤ x_max and x_j + ε ≥ −x_max
        g = ca.vertcat(ca.vec(ocp.F_solver.map(N)(Xa[:, :N], U) - X), *g_tail, ca.vec(carts) - eps,
                       ca.vec(carts) + eps)
        w = ca.vertcat(ca.vec(U), ca.vec(X), eps)
        self._variables = [(m, N), (n, N), (1, 1)]
        options = {"ipopt.tol": tol, "ipopt.acceptable_iter": 0, "ipopt.max_iter": max_iter,
                   "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}
        nlp = {"x": w, "p": ca.vertcat(x0, u_prev), "f": ocp.objective(Xa, U, u_prev, eps), "g": g}
        self.solver = ca.nlpsol("converged_nmpc", "ipopt", nlp, options)
        inf, nc = np.inf, 2 * N
        n_eq = g.numel() - 2 * nc
        self._lbg = np.concatenate([np.zeros(n_eq), np.full(nc, -inf), np.full(nc, -ocp.x_max)])
        self._ubg = np.concatenate([np.zeros(n_eq), np.full(nc, ocp.x_max), np.full(nc, inf)])
        u_lim = np.full((N, m), inf)
        u_lim[:ocp.J] = ocp.u_max
        self._lbx = np.concatenate([-u_lim.ravel(), np.full(n * N, -inf), [0.0]])
        self._ubx = np.concatenate([u_lim.ravel(), np.full(n * N, inf), [inf]])
        self.last: dict[str, Any] | None = None
        self._guess: np.ndarray | None = None

    def reset(self) -> None:
        super().reset()
        self._guess = None
        self.last = None

    def solve_ocp(self, x0: np.ndarray, u_prev: np.ndarray, guess: np.ndarray | None = None) -> dict[str, Any]:
        """Solve the problem at (x0, u(k−1)) from ``guess`` (the variables [vec U; vec X; ε]; default the tail
        law's clipped rollout, `OCP.rollout`): {``status`` (IPOPT's), ``iterations``, ``cost``, ``U`` (N×2),
        ``X`` ((N+1)×8, x0 first), ``eps``, ``w`` (the variables), ``g`` (the constraints' values)}."""
        N, m, n = self.ocp.N, 2, 8
        if guess is None:
            X, U = self.ocp.rollout(x0, u_prev, clip=True)
            guess = np.concatenate([U.ravel(), X[1:].ravel(), [self.ocp.slack(X)]])
        solution = self.solver(x0=guess, p=np.concatenate([x0, u_prev]), lbx=self._lbx, ubx=self._ubx,
                               lbg=self._lbg, ubg=self._ubg)
        stats = self.solver.stats()
        w = np.asarray(solution["x"]).ravel()
        U = w[:m * N].reshape(N, m)
        X = np.vstack([x0, w[m * N:(m + n) * N].reshape(N, n)])
        return {"status": stats["return_status"], "iterations": int(stats["iter_count"]),
                "cost": float(solution["f"]), "U": U, "X": X, "eps": float(w[-1]), "w": w,
                "g": np.asarray(solution["g"]).ravel()}

    def _solve(self, x_hat: np.ndarray) -> tuple[str, int, np.ndarray, np.ndarray]:
        result = self.solve_ocp(x_hat, self.u_prev, self._guess)
        self.last = result
        # the next guess: this solution shifted by one step, or after a failure the last guess shifted again
        if self._accepted(result["status"]):
            self._guess = _shift(result["w"], self._variables)
        elif self._guess is not None:
            self._guess = _shift(self._guess, self._variables)
        return result["status"], result["iterations"], result["U"], result["X"]

    def _accepted(self, status: str) -> bool:
        return status in bench_extra().CONVERGED


def _shift(values: np.ndarray, blocks: list[tuple[int, int]]) -> np.ndarray:
    """``values``, blocks of (rows, columns) stacked column-major, each shifted one column left (its last
    column repeated): a solution over the horizon moved one step on."""
    out, at = [], 0
    for rows, cols in blocks:
        block = values[at:at + rows * cols].reshape(cols, rows)
        at += rows * cols
        out.append(np.vstack([block[1:], block[-1:]]).ravel() if cols > 1 else block.ravel())
    return np.concatenate(out)
