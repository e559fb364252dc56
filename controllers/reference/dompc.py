r"""`DoMPC` (``"do-mpc"``, the ``bench`` extra): the package NMPC's problem as a do-mpc user sets it up, with
do-mpc's own ``MPC`` and its usual settings.  See `pdip_mj.controllers.reference.problem` for the problem and
what do-mpc cannot express of it."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from pdip_mj.controllers.base import ControllerOptions
from pdip_mj.controllers.options import option
from pdip_mj.controllers.reference import bench_extra
from pdip_mj.controllers.reference.converged import ReferenceNMPC
from pdip_mj.errors import InputError, integer, real
from pdip_mj.frozen import freeze, plain
from pdip_mj.params import CART_OUTPUTS

__all__ = ["DoMPC", "DoMPCOptions"]


@dataclasses.dataclass(frozen=True)
class DoMPCOptions(ControllerOptions):
    """do-mpc's setup of the package NMPC's problem: the options do-mpc can express."""

    N: int = option(30, "prediction horizon, control steps (every move free: do-mpc has no control horizon)")
    Q: Any = option(None, "4×4 output weight (None: the paper's)")
    R: Any = option(None, "2×2 move weight, diagonal (do-mpc's rterm; None: the paper's 0.05 I)")
    terminal: str = option("riccati", "terminal weight: 'riccati' or 'output', as the NMPC's")
    soft_penalty: float = option(1e4, "ρ, the price of each soft cart limit's slack")
    substeps: int = option(4, "RK4 steps per Ts of the problem's model")
    compile: bool = option(True, "the model and its derivatives as machine code, as the converged NMPC's")
    nlpsol_opts: Mapping[str, Any] | None = option(None, "extra options for do-mpc's IPOPT")

    def __post_init__(self) -> None:
        super().__post_init__()
        self._put("N", integer("N", self.N, low=1))
        self._put("soft_penalty", real("soft_penalty", self.soft_penalty, low=0.0, strict_low=True))
        self._put("substeps", integer("substeps", self.substeps, low=1))
        if self.nlpsol_opts is not None:
            self._put("nlpsol_opts", freeze("nlpsol_opts", self.nlpsol_opts))


class DoMPC(ReferenceNMPC):
    """The package NMPC's problem as a do-mpc user sets it up (do-mpc's ``MPC``, its usual settings); see the
    module docstring for what do-mpc cannot express and the choice made.

    Options: `DoMPCOptions` (the package NMPC's problem's, R diagonal; the terminal weight P_N is its).
    """

    name = "do-mpc"
    title = "do-mpc"

    Options = DoMPCOptions
    options: DoMPCOptions

    def _nmpc_options(self) -> dict[str, Any]:
        """The package NMPC's options of this problem: the horizon's, Nu = min(8, N), the LQR tail."""
        o = self.options
        return {"params": o.params, "Ts": o.Ts, "N": o.N, "Nu": min(8, o.N), "Q": o.Q, "R": o.R,
                "terminal": o.terminal, "tail": "lqr", "soft_penalty": o.soft_penalty, "slack_weight": 1.0}

    def _design(self) -> None:
        problem = bench_extra()
        ca = problem.ca
        try:
            with warnings.catch_warnings():  # do-mpc warns on import about its optional features (ONNX, OPC UA)
                warnings.simplefilter("ignore")
                import do_mpc
        except ImportError:
            raise InputError("DoMPC needs do-mpc, of the bench extra: pip install -e '.[bench]'") from None
        super()._design()
        nlpsol_opts = self.options.nlpsol_opts
        self.ocp = ocp = problem.OCP(self.nmpc, self.options.substeps, self.options.compile)
        if np.count_nonzero(ocp.R - np.diag(np.diag(ocp.R))):
            raise InputError("do-mpc's move penalty (rterm) is diagonal: R must be diagonal")
        model = do_mpc.model.Model("discrete", "MX")  # MX: the model calls the (compiled) F
        x = model.set_variable("_x", "x", (8, 1))
        x_prev = model.set_variable("_x", "x_prev", (8, 1))
        u = model.set_variable("_u", "u", (2, 1))
        model.set_rhs("x", ocp.F_solver(x, u))
        model.set_rhs("x_prev", x)
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = ocp.N
        mpc.settings.t_step = ocp.Ts
        mpc.settings.store_full_solution = False
        mpc.settings.supress_ipopt_output()
        if nlpsol_opts:
            mpc.settings.nlpsol_opts.update(plain(nlpsol_opts))
        y = ocp.C @ x
        xt = ocp.x_tilde(x, x_prev)
        mpc.set_objective(lterm=0.5 * ca.bilin(ocp.Q, y, y), mterm=0.5 * ca.bilin(ocp.P_N, xt, xt))
        mpc.set_rterm(u=0.5 * np.diag(ocp.R))
        mpc.bounds["lower", "_u", "u"] = -ocp.u_max
        mpc.bounds["upper", "_u", "u"] = ocp.u_max
        carts = y[list(CART_OUTPUTS)]
        mpc.set_nl_cons("cart_upper", carts, ub=ocp.x_max, soft_constraint=True, penalty_term_cons=ocp.rho)
        mpc.set_nl_cons("cart_lower", -carts, ub=ocp.x_max, soft_constraint=True, penalty_term_cons=ocp.rho)
        with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)  # casadi 3.8's notice on do-mpc's numpy calls
            mpc.setup()
        self.mpc = mpc
        self._x_prev: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the last run and do-mpc's last state."""
        super().reset()
        self._x_prev = None

    def _solve(self, x_hat: np.ndarray) -> tuple[str, int, np.ndarray, np.ndarray]:
        mpc = self.mpc
        x0 = np.concatenate([x_hat, x_hat if self._x_prev is None else self._x_prev])
        if self._x_prev is None:  # a run's first step: do-mpc's history and initial guess from this state
            mpc.reset_history()
            mpc.x0, mpc.u0 = x0, np.zeros(2)
            mpc.set_initial_guess()
        self._x_prev = x_hat
        mpc.u0 = self.u_prev  # do-mpc's u(k−1), its Δu penalty's start: the input applied
        with contextlib.redirect_stdout(io.StringIO()):
            mpc.make_step(x0)
        stats = mpc.solver_stats
        U = np.array([np.asarray(mpc.opt_x_num["_u", i, 0]).ravel() for i in range(self.ocp.N)])
        X = np.array([np.asarray(mpc.opt_x_num["_x", i, 0, -1]).ravel()[:8] for i in range(self.ocp.N + 1)])
        return stats["return_status"], int(stats["iter_count"]), U, X

    def _accepted(self, status: str) -> bool:
        return status in bench_extra().ACCEPTABLE
