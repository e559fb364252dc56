r"""The MPC's QP as a parametric QP, and its exact solvers.

Every step solves

.. math::  \min_v\ \tfrac12 v^\top H v + (G_q s)^\top v \quad \text{s.t.}\quad G_l s \le A v \le G_u s

for the parameter s (for the OfMPC, s = [x̃(k); u(k−1); 1]), with H ≻ 0.  ±`INFINITY` bounds are absent.

**Active sets.**  For an active set W (rows held at their upper or lower bound), the KKT system
:math:`\begin{bmatrix} H & A_W^\top \\ A_W & 0 \end{bmatrix} \begin{bmatrix} v \\ λ \end{bmatrix} =
\begin{bmatrix} -G_q s \\ G_{b,W}\, s \end{bmatrix}` makes v and λ linear in s: [v; λ] = T_W s.  W is
optimal for s exactly when that v is feasible (l ≤ A v ≤ u) and λ has the bounds' signs; since H ≻ 0
the solution is then the unique optimum, **certified** by the KKT conditions.  `ParametricQP.certify`
evaluates this in one matrix product per step; the maps T_W are cached per active set.

**Solvers.**  ``"exact"`` (the default): try the last certified active set, else let DAQP (a dual
active-set solver for small dense QPs) find one; the answer is always W's certified map, so it does not
depend on which path found W, nor on the cache.  ``"osqp"``: OSQP (ADMM) finds an approximate solution,
and its active set is certified the same way; if that fails, OSQP's own answer within its tolerances is
used.  Either way, a step that is not solved is reported, never applied.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any, Protocol, runtime_checkable

import daqp
import numpy as np
import osqp
import scipy.sparse as sparse
from numpy.typing import ArrayLike

from pdip_mj.errors import InputError, integer, real

__all__ = ["INFINITY", "KKT_TOL", "SOLVERS", "ExactSolver", "OSQPSolver", "ParametricQP", "QPSolver", "Solution"]

#: Bound magnitude that stands for ±∞ (OSQP's and DAQP's convention).
INFINITY = 1e30
#: Relative tolerance of the KKT certificate (primal feasibility and dual signs).
KKT_TOL = 1e-9


@dataclasses.dataclass
class Solution:
    """v: the solution (or None).  status: ``"solved"`` or the solver's reason.  iterations: solver iterations
    (0 when a cached active set answered).  outputs: the `ParametricQP` outputs at v."""

    v: np.ndarray | None
    status: str
    iterations: int = 0
    outputs: np.ndarray | None = None


class ParametricQP:
    """The QP data (H, A, G_q, G_l, G_u) and the certified active-set maps; see the module docstring.

    outputs: optional (O_s, O_v), quantities o = O_s s + O_v v that the caller wants with each solution (for
    the OfMPC: the applied move and the predicted outputs); on a cached active set they come from the same
    matrix product as v (`certify` returns them as ``Solution.outputs``).
    """

    def __init__(self, H: ArrayLike, A: ArrayLike, Gq: ArrayLike, Gl: ArrayLike, Gu: ArrayLike,
                 outputs: tuple[ArrayLike, ArrayLike] | None = None) -> None:
        self.H, self.A = np.asarray(H, float), np.asarray(A, float)
        self.Gq, self.Gl, self.Gu = (np.asarray(G, float) for G in (Gq, Gl, Gu))
        self.nv = self.A.shape[1]
        self.outputs = None if outputs is None else (np.asarray(outputs[0], float), np.asarray(outputs[1], float))
        self._maps: dict[bytes, tuple[np.ndarray, int, int, np.ndarray] | None] = {}

    def data(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, l, u) for parameter s."""
        return self.Gq @ s, self.Gl @ s, self.Gu @ s

    def certify(self, signs: np.ndarray, s: np.ndarray, s_scale: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(v, outputs) for s if the active set ``signs`` (+1 upper, −1 lower, 0 inactive per row) is optimal,
        else None.

        Each entry e of the certificate (multipliers with their bound's sign, then the bound slacks) must be
        ≥ 0 up to round-off: e ≥ −`KKT_TOL` ‖M_e‖₁ ``s_scale``, with ``s_scale`` = max|s|.
        """
        key = signs.tobytes()
        if key not in self._maps:
            self._maps[key] = self._map(signs)
        entry = self._maps[key]
        if entry is None:
            return None
        M, nv, no, tolerance = entry
        out = M @ s
        if (out[nv + no:] < -s_scale * tolerance).any():
            return None  # a multiplier of the wrong sign, or a bound violated
        return out[:nv], out[nv:nv + no]

    def outputs_of(self, v: np.ndarray, s: np.ndarray) -> np.ndarray:
        """o = O_s s + O_v v for a solution v not from a map (or an empty array without outputs)."""
        return np.zeros(0) if self.outputs is None else self.outputs[0] @ s + self.outputs[1] @ v

    def _map(self, signs: np.ndarray) -> tuple[np.ndarray, int, int, np.ndarray] | None:
        """(M, nv, n_outputs, tolerances) with M s = [v; outputs; sign·λ; A v − l (finite rows); u − A v (finite
        rows)], or None if the KKT matrix is singular."""
        rows = np.flatnonzero(signs)
        sign = signs[rows].astype(float)
        nv, na = self.nv, len(rows)
        if na > nv:
            return None
        A_W = self.A[rows]
        bound = np.where(sign[:, None] > 0, self.Gu[rows], self.Gl[rows])
        kkt = np.block([[self.H, A_W.T], [A_W, np.zeros((na, na))]])
        if np.linalg.cond(kkt) > 1e12:
            return None
        T = np.linalg.solve(kkt, np.vstack([-self.Gq, bound]))
        Tv, Tl = T[:nv], sign[:, None] * T[nv:]
        AT = self.A @ Tv
        lower_finite = np.abs(self.Gl[:, -1]) < INFINITY / 2  # the constant column holds the ±∞
        upper_finite = np.abs(self.Gu[:, -1]) < INFINITY / 2
        To = np.zeros((0, Tv.shape[1])) if self.outputs is None else self.outputs[0] + self.outputs[1] @ Tv
        certificate = np.vstack([Tl, (AT - self.Gl)[lower_finite], (self.Gu - AT)[upper_finite]])
        M = np.vstack([Tv, To, certificate])
        return M, nv, len(To), KKT_TOL * (1.0 + np.abs(certificate).sum(axis=1))

    def signs_from_duals(self, lam: np.ndarray) -> np.ndarray:
        """Active set from multipliers (positive: upper bound active, negative: lower), relative to their size."""
        tol = KKT_TOL * max(1.0, np.abs(lam).max())
        return np.where(lam > tol, 1, np.where(lam < -tol, -1, 0)).astype(np.int8)


@runtime_checkable
class QPSolver(Protocol):
    """What the OfMPC needs of a backend (`SOLVERS`), built as ``Backend(qp, settings)`` on a `ParametricQP`.

    name: its ``solver=`` name.  settings: the solver settings in effect (summary.json records them).
    ``solve(s, s_scale)`` returns the `Solution` for parameter s, given s_scale = max|s| (the caller has it
    from its range check; the certificate's tolerance scales with it); ``reset()`` forgets every warm start.
    """

    name: str
    settings: dict[str, Any]

    def reset(self) -> None:
        """Forget every warm start."""

    def solve(self, s: np.ndarray, s_scale: float) -> Solution:
        """The `Solution` for parameter ``s``, given ``s_scale`` = max|s|."""


class ExactSolver:
    """The last certified active set, else DAQP; the answer is the certified map of the active set found."""

    name = "exact"

    def __init__(self, qp: ParametricQP, settings: Mapping[str, Any] | None = None) -> None:
        self.qp = qp
        self.settings = _settings(settings, "DAQP")
        defaults = daqp.Model().settings
        if set(self.settings) - set(defaults):
            raise InputError(f"bad solver_settings {sorted(set(self.settings) - set(defaults))} for DAQP; "
                             f"its settings: {', '.join(sorted(defaults))}")
        for key, value in self.settings.items():  # DAQP's types: whole numbers where its default is one
            default = defaults[key]
            if isinstance(default, int):
                integer(f"DAQP setting {key}", value, low=1 if default >= 1 else 0)
            else:
                real(f"DAQP setting {key}", value, low=0.0 if default >= 0 else None)
        self.reset()

    def reset(self) -> None:
        """Forget the last active set; DAQP's workspace is rebuilt, so that no warm start survives."""
        self._last: np.ndarray | None = None
        self._model: Any = None

    def solve(self, s: np.ndarray, s_scale: float) -> Solution:
        """The `Solution` for ``s``: the last certified active set if it certifies, else DAQP's, certified."""
        if self._last is not None:
            found = self.qp.certify(self._last, s, s_scale)
            if found is not None:
                return Solution(found[0], "solved", 0, found[1])
        q, l, u = self.qp.data(s)
        if self._model is None:
            self._model = daqp.Model()
            flag = self._model.setup(self.qp.H, q, self.qp.A, u, l)[0]
            if flag < 0:  # the QP's Hessian is not positive definite in floats (weights 1e40 apart)
                self._model = None
                return Solution(None, f"DAQP setup exit flag {flag}")
            if self.settings:
                self._model.settings = self.settings
        else:
            self._model.update(f=q, bupper=u, blower=l)
        x, _, flag, info = self._model.solve()
        if flag < 1:
            self._model = None
            return Solution(None, f"DAQP exit flag {flag}", int(info.get("iterations", 0)))
        signs = self.qp.signs_from_duals(np.asarray(info["lam"]))
        found = self.qp.certify(signs, s, s_scale)
        if found is None:  # DAQP's optimum, not certifiable on this active set (degenerate): exact to DAQP's tols
            v = np.asarray(x, float)
            return Solution(v, "solved", int(info["iterations"]), self.qp.outputs_of(v, s))
        self._last = signs
        return Solution(found[0], "solved", int(info["iterations"]), found[1])


class OSQPSolver:
    """OSQP, warm-started, with its active set certified when it can be; see the module docstring."""

    name = "osqp"

    #: ADMM only has to find the active set; the certificate makes the answer exact (polish off: it failed on
    #: ~25 % of the paper's steps with its defaults).
    DEFAULTS = {"eps_abs": 1e-5, "eps_rel": 1e-5, "polishing": False, "check_termination": 5, "max_iter": 4000,
                "warm_starting": True, "verbose": False}

    def __init__(self, qp: ParametricQP, settings: Mapping[str, Any] | None = None) -> None:
        self.qp = qp
        self._given = _settings(settings, "OSQP")
        for key, value in self._given.items():  # numbers checked here: OSQP's own checks print C errors
            if not isinstance(value, bool):
                real(f"OSQP setting {key}", value, low=0.0)
        self.settings = {**self.DEFAULTS, **self._given}
        self.reset()

    def reset(self) -> None:
        """A fresh OSQP workspace, so no warm start or step-size adaptation survives."""
        q, l, u = self.qp.data(np.r_[np.zeros(self.qp.Gq.shape[1] - 1), 1.0])
        self.solver = osqp.OSQP()
        try:
            self.solver.setup(sparse.csc_matrix(np.triu(self.qp.H)), q, sparse.csc_matrix(self.qp.A),
                              l, u, **self.settings)
        except ValueError as error:  # OSQP names the unrecognised setting
            raise InputError(f"bad solver_settings: {error}") from None
        except (TypeError, osqp.OSQPException) as error:  # a value of the wrong type, or one OSQP's checks refuse
            why = "a value of the wrong type" if isinstance(error, TypeError) else "its message above names the setting"
            raise InputError(f"bad solver_settings {self._given}: OSQP refused them ({why})") from None

    def solve(self, s: np.ndarray, s_scale: float) -> Solution:
        """The `Solution` for ``s`` by OSQP, its active set certified as the exact backend's."""
        q, l, u = self.qp.data(s)
        if not (np.abs(q).max() < INFINITY and np.all(l <= u)):  # OSQP would print an error and keep old data
            return Solution(None, "QP data OSQP rejects (|q| >= 1e30 or l > u)")
        self.solver.update(q=q, l=l, u=u)
        result = self.solver.solve(raise_error=False)
        info = result.info
        if info.status_val != osqp.SolverStatus.OSQP_SOLVED or result.x is None or \
                not np.isfinite(result.x).all():
            return Solution(None, str(info.status), int(info.iter))
        found = self.qp.certify(self.qp.signs_from_duals(result.y), s, s_scale)
        if found is None:
            v = np.asarray(result.x, float)
            return Solution(v, "solved", int(info.iter), self.qp.outputs_of(v, s))
        return Solution(found[0], "solved", int(info.iter), found[1])


def _settings(settings: Mapping[str, Any] | None, solver: str) -> dict[str, Any]:
    """``solver_settings`` as a dict, else an `InputError`."""
    if settings is None:
        return {}
    if not isinstance(settings, Mapping):
        raise InputError(f"solver_settings must be a dict of {solver} settings, got {settings!r}")
    return dict(settings)


#: The backends by ``solver=`` name; each builds a `QPSolver` from (qp, settings).
SOLVERS: dict[str, Callable[[ParametricQP, Mapping[str, Any] | None], QPSolver]] = {
    ExactSolver.name: ExactSolver, OSQPSolver.name: OSQPSolver}
