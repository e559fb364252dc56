r"""The paper's velocity-form offset-free MPC (Section III-B, slips fixed per ERRATA 9–11), solved exactly.

At each step, with :math:`\tilde x(k) = [\hat x(k) - \hat x(k-1);\ y(k-1)]` and the moves
:math:`\Delta u(k+i) = -K \tilde x(k+i) + c_i` (`controllers.design.prediction`; c_i = 0 for i ≥ N_u), the QP
in ``v = [c; ε]`` is

.. math::

   \min_{c,\ ε \ge 0}\ \tfrac12 c^\top H c + \tilde x^\top F c + ρ ε + \tfrac12 w ε^2

   \text{s.t.}\quad -u_{max} \le u(k-1) + \textstyle\sum_{i \le j} \Delta u(k+i) \le u_{max}, \quad j < J

   \phantom{\text{s.t.}\quad} -x_{max} - ε \le x_j(k+i) \le x_{max} + ε, \quad i = 1..N,\ j = 1, 2

and u(k) = u(k−1) + Δu(k) (eq. 24).  The terminal weight is the Riccati-recursion weight
(``terminal="riccati"``, ERRATA 10) or the printed S = Q (``terminal="output"``, unstable at N = 10).

**Two laws** (``tail``).  ``"zero"``, the paper's: K = 0, so Δu = 0 after the N_u free moves, and the inputs
are constant after them (J = N_u).  Its predictions run the open-loop-unstable plant for N steps, so its
Hessian's condition number grows with the horizon's length in time N·T_s (``bench/bench_solvers.py`` prints
them: about 1e3 at 0.5 s, the paper's N = 10 at 0.05 s, 1e5 at 1 s, 1e7 at 1.5 s, 5e10 at 2.5 s).  ``"lqr"``:
pre-stabilised predictions, K the Riccati gain, so the moves after N_u follow the LQR, and the input limits
hold over the whole horizon (J = N); its Hessian stays well conditioned at any N.  ``tail=None`` (default)
takes the paper's law while N·T_s ≤ `PAPER_LAW_HORIZON` (1 s, twice the paper's), and the LQR tail beyond,
with a warning: a rule on the horizon, the same on every machine (a threshold on the condition number, a
floating-point result, took different branches on two x86 machines at N = 30).  Beyond 1 s the paper's law
also settles more slowly (from x̿ at N = 10: 5.1 s at T_s = 0.125 s against 2.8 s with the LQR tail).  An
explicit ``tail="zero"`` beyond `REFUSED_HORIZON` (2.5 s) is refused: its QP's answers would carry few correct
digits.  Horizons are at most `MAX_HORIZON` steps.

**Soft cart limits, exact penalty.**  One slack ε ≥ 0 relaxes all 2N cart-position rows, so the cart limits
never make the QP infeasible.  With the paper's law the input limits cannot either (J = N_u free moves); with
the LQR tail (J = N) they can, far from upright, where `controllers.nmpc` drops the tail's input rows.  The
slack's linear price ρ is an exact (ℓ∞) penalty: whenever the hard QP is feasible and ρ > Σ of its cart-row
multipliers, the soft QP's solution is the hard QP's with ε = 0.  The default ρ = 1e4 is about 5× the largest
multiplier sum seen on this plant (2.1e3, both carts at 0.9 m heading out at 0.6 m/s; tested).

**Solvers** (`controllers.qp`): ``"exact"`` (default) answers from the last certified active set, else
DAQP; ``"osqp"`` is OSQP with its active set certified.  The QP data is one affine map of
s = [x̃; u(k−1); 1] (`build_qp`, a function of the `controllers.design.Prediction` alone).

**When a solve fails** (any status but ``solved``, or a state beyond the QP's range), the controller never
applies the non-solution and never folds it into u(k−1).  It falls back, and records which in
`Diagnostics.fallback`:

1. ``"shifted_plan"``: the next move of the last solved plan, while that plan has moves left;
2. ``"lqr"``: the saturated LQR of `controllers.lqr` on the same model and weights.

**Two forms** (``form``).  ``"velocity"`` (default) is this module's, the paper's.  ``"disturbance"`` is the
standard disturbance-model offset-free MPC on the same QP machinery: an observer of integrating
disturbances and a steady-state target (`controllers.offset_free`, which also shows that the velocity form
is one particular disturbance model and observer).  ``cost`` is the form's: the velocity form's is
``"moves"`` (outputs and Δu); the disturbance form's is ``"target"`` (x − x_s and u − u_s) or ``"moves"``.

**Parts shared with the NMPC** (`controllers.nmpc`): `MPCOptions` checks the options; `VelocityMPC` holds the
design on the upright model, the parameter s and the fallbacks; `build_qp` makes the QP of any
`controllers.design.Prediction`.  The OfMPC solves its one QP with a backend; the NMPC builds and solves one
per step.
"""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from pdip_mj.controllers import design
from pdip_mj.controllers.base import Controller, Diagnostics
from pdip_mj.controllers.design import N_INPUTS, N_OUTPUTS, N_S, S_DX, S_U_PREV, S_X_TILDE, S_Y_PREV
from pdip_mj.controllers.qp import INFINITY, SOLVERS, ParametricQP
from pdip_mj.errors import InputError, integer, real
from pdip_mj.params import CART_OUTPUTS, Params

__all__ = ["COSTS", "FORMS", "MAX_HORIZON", "MAX_PARAMETER", "PAPER_LAW_HORIZON", "REFUSED_HORIZON", "TAILS",
           "TERMINALS",
           "MPCOptions", "OfMPC", "VelocityMPC", "build_qp", "choose_tail", "input_rows", "output_maps", "soft_qp"]

#: ``tail=None`` uses the paper's law while the prediction horizon N·T_s is at most this long, s.
PAPER_LAW_HORIZON = 1.0
#: An explicit ``tail="zero"`` with a horizon N·T_s longer than this, s, is refused (condition number ~5e10).
REFUSED_HORIZON = 2.5
#: The longest prediction horizon N, steps (100 s at the paper's T_s): the dense QP data grows as N² (the input
#: rows' running sums alone take 128 MB at N = 2000).
MAX_HORIZON = 2000
#: A state (or u(k−1)) beyond this magnitude is not passed to a solver: the step falls back.
MAX_PARAMETER = 1e12
#: The tail laws (module docstring); None chooses by condition number.
TAILS = ("zero", "lqr")
#: The terminal weights: the Riccati-recursion weight, or the printed S = Q.
TERMINALS = ("riccati", "output")
#: The OfMPC's forms: the paper's velocity form, or the disturbance-model form (`controllers.offset_free`).
FORMS = ("velocity", "disturbance")
#: The costs: on the outputs and the moves Δu (the velocity form's), or on x − x_s and u − u_s (a target's).
COSTS = ("moves", "target")


class MPCOptions:
    """The options of the velocity-form MPC that the OfMPC and the NMPC share, checked; see `OfMPC`.

    Raises:
      InputError: an option out of range (the message names it).
    """

    def __init__(self, *, N: int, Nu: int, Q: ArrayLike | None, R: ArrayLike | None, terminal: str,
                 tail: str | None, soft_penalty: float, slack_weight: float, input_horizon: int | None = None) -> None:
        self.N, self.Nu = integer("N", N, low=1), integer("Nu", Nu, low=1)
        if self.N > MAX_HORIZON:
            raise InputError(f"N must be <= {MAX_HORIZON} steps (the dense QP data grows as N²: 128 MB of input "
                             f"rows at N = {MAX_HORIZON}), got {N!r}")
        if self.Nu > self.N:
            raise InputError(f"need horizons 1 <= Nu <= N, got N={N!r}, Nu={Nu!r}")
        self.input_horizon = None if input_horizon is None else integer("input_horizon", input_horizon, low=1)
        if self.input_horizon is not None and not self.Nu <= self.input_horizon <= self.N:
            raise InputError(f"input_horizon must lie in Nu..N = {self.Nu}..{self.N}, got {input_horizon!r}")
        if terminal not in TERMINALS:
            raise InputError(f"terminal must be 'riccati' or 'output', got {terminal!r}")
        if tail is not None and tail not in TAILS:
            raise InputError(f"tail must be 'zero', 'lqr' or None, got {tail!r}")
        self.terminal, self.tail = terminal, tail
        self.soft_penalty = real("soft_penalty", soft_penalty, low=0.0, strict_low=True)
        self.slack_weight = real("slack_weight", slack_weight, low=0.0, strict_low=True)
        self.Q, self.R = design.weights(Q, R)


def output_maps(pred: design.Prediction) -> tuple[np.ndarray, np.ndarray]:
    """(O_x, O_c) with [Δu(k); y(k+1); …; y(k+N)] = O_x x̃(k) + O_c c: the applied move and the predictions."""
    return np.vstack([pred.U_x[:N_INPUTS], pred.Y_x]), np.vstack([pred.U_c[:N_INPUTS], pred.Y_c])


def input_rows(pred_N: int, Nu: int, tail: str, input_horizon: int | None) -> int:
    """J, the moves the input limits hold over: ``input_horizon`` if given, else N_u for the paper's law
    (``tail="zero"``, the inputs are constant after N_u) and N for any other tail."""
    return input_horizon if input_horizon is not None else Nu if tail == "zero" else pred_N


def build_qp(pred: design.Prediction, tail: str, *, u_max: float, x_max: float, soft_penalty: float,
             slack_weight: float, input_horizon: int | None = None) -> tuple[ParametricQP, dict[str, slice]]:
    """The QP of the module docstring on the predictions ``pred``, in v = [c; ε] with s = [x̃; u(k−1); 1]:
    (H, A and the maps G_q, G_l, G_u of s, with the `output_maps` as its outputs; the ``rows`` of each block of
    A: ``input``, ``cart_upper``, ``cart_lower``, ``slack``).  The input limits hold over `input_rows` moves.
    Any state whose moves are Δu serves as x̃: the disturbance form's [x̂; d̂; u(k−1)] (`controllers.offset_free`)."""
    m, N = N_INPUTS, pred.N
    J = input_rows(N, pred.Nu, tail, input_horizon)  # input rows: where u(k+j) is limited
    sums = np.kron(np.tril(np.ones((J, N))), np.eye(m))  # u(k+j) − u(k−1) = Σ_{i≤j} Δu(k+i)
    tiles = np.kron(np.ones((J, 1)), np.eye(m))
    cart = [i * N_OUTPUTS + c for i in range(N) for c in CART_OUTPUTS]

    def of_s(x_part: np.ndarray, u_part: np.ndarray | None = None) -> np.ndarray:
        """A map of s = [x̃; u(k−1); 1] from its x̃ and u(k−1) parts."""
        rows = len(x_part)
        return np.hstack([x_part, np.zeros((rows, m)) if u_part is None else u_part, np.zeros((rows, 1))])

    Ox, Oc = output_maps(pred)
    return soft_qp(pred.H, of_s(pred.F.T), (of_s(sums @ pred.U_x, tiles), sums @ pred.U_c),
                   (of_s(pred.Y_x[cart]), pred.Y_c[cart]), (of_s(Ox), Oc), u_max=u_max, x_max=x_max,
                   soft_penalty=soft_penalty, slack_weight=slack_weight)


def soft_qp(H_c: np.ndarray, Gq_c: np.ndarray, inputs: tuple[np.ndarray, np.ndarray],
            carts: tuple[np.ndarray, np.ndarray], outputs: tuple[np.ndarray, np.ndarray], *, u_max: float,
            x_max: float, soft_penalty: float, slack_weight: float) -> tuple[ParametricQP, dict[str, slice]]:
    """The soft-constrained QP of the module docstring from its pieces, in v = [c; ε], with every map affine in a
    parameter s whose last entry is 1: the cost ½ cᵀ H_c c + (G_q,c s)ᵀ c; the limited inputs
    u = I_s s + I_c c (``inputs``); the predicted cart positions Y_s s + Y_c c (``carts``); the reported
    ``outputs`` O_s s + O_c c.  Returns the `ParametricQP` and its ``rows`` (as `build_qp`)."""
    (I_s, I_c), (Y_s, Y_c), (O_s, O_c) = inputs, carts, outputs
    nc, ns = Gq_c.shape
    n_in, n_cart = len(I_c), len(Y_c)
    zeros = np.zeros

    def constant(rows: int, value: float) -> np.ndarray:
        """value times the last entry of s (which is 1)."""
        column = zeros((rows, ns))
        column[:, -1] = value
        return column

    H = scipy.linalg.block_diag(H_c, slack_weight)
    A = np.block([[I_c, zeros((n_in, 1))],
                  [Y_c, -np.ones((n_cart, 1))],
                  [Y_c, np.ones((n_cart, 1))],
                  [zeros((1, nc)), np.ones((1, 1))]])
    Gq = np.vstack([Gq_c, constant(1, soft_penalty)])
    Gl = np.vstack([constant(n_in, -u_max) - I_s, constant(n_cart, -INFINITY), constant(n_cart, -x_max) - Y_s,
                    zeros((1, ns))])
    Gu = np.vstack([constant(n_in, u_max) - I_s, constant(n_cart, x_max) - Y_s, constant(n_cart, INFINITY),
                    constant(1, INFINITY)])
    rows = {"input": slice(0, n_in), "cart_upper": slice(n_in, n_in + n_cart),
            "cart_lower": slice(n_in + n_cart, n_in + 2 * n_cart), "slack": slice(n_in + 2 * n_cart, None)}
    return ParametricQP(H, A, Gq, Gl, Gu, outputs=(O_s, np.hstack([O_c, zeros((len(O_c), 1))]))), rows


def choose_tail(tail: str | None, predict: Callable[[np.ndarray | None], design.Prediction], K_tail: np.ndarray,
                horizon: float, title: str, horizons: str, stacklevel: int) -> tuple[str, design.Prediction, float]:
    """(law, its prediction, its Hessian's condition number) for ``tail`` (`TAILS` or None, see the module), by the
    prediction horizon ``horizon`` = N·T_s (s): ``predict(K)`` makes the predictions with tail gain K (None: the
    paper's law), ``K_tail`` is the LQR tail's gain.  The messages name the controller's ``title`` and
    ``horizons`` ("N=10, Nu=3"); the warning points ``stacklevel`` frames up.

    Raises:
      InputError: ``tail="zero"`` with a horizon longer than `REFUSED_HORIZON`, or predictions that overflow.
    """
    def conditioned(K: np.ndarray | None) -> tuple[design.Prediction, float]:
        pred = predict(K)
        if not (np.isfinite(pred.H).all() and np.isfinite(pred.F).all()):
            raise InputError(f"{title} {horizons}: the predictions overflow over {horizon:g} s; use a shorter "
                             "horizon N")
        return pred, float(np.linalg.cond(pred.H))

    slack = 1e-9 * max(1.0, horizon)  # N·T_s in floats: 20 × 0.05 is 1.0000000000000002
    if tail == "zero" and horizon > REFUSED_HORIZON + slack:
        raise InputError(f"tail='zero' (the paper's law) at {horizons}: its predictions run the unstable plant open "
                         f"loop over N·Ts = {horizon:g} s (> {REFUSED_HORIZON:g} s), where its QP's Hessian is too "
                         "ill-conditioned to solve accurately; use tail='lqr' (pre-stabilised predictions)")
    if tail == "lqr" or (tail is None and horizon > PAPER_LAW_HORIZON + slack):
        if tail is None:
            warnings.warn(f"{title} {horizons}: a horizon of N·Ts = {horizon:g} s (> {PAPER_LAW_HORIZON:g} s) uses "
                          "pre-stabilised predictions (tail='lqr'), not the paper's law (Δu = 0 after Nu moves), "
                          "which is ill-conditioned and slow there. Pass tail='lqr' to choose it, or tail='zero' to "
                          "insist.", stacklevel=stacklevel)
        return ("lqr", *conditioned(K_tail))
    return ("zero", *conditioned(None))


class VelocityMPC(Controller):
    """What the OfMPC and the NMPC share: the design on the upright model, the parameter s, the fallbacks.

    The design (never changed after construction): the velocity form ``At, Bt, Ct`` (Ã, B̃, C̃), the terminal
    weight ``P_N``, the ``tail`` law, its predictions ``pred`` and their Hessian's ``condition_number``, the
    unconstrained gain ``K_mpc`` and the QP ``qp`` (`build_qp`).  A subclass implements ``_solve``.
    """

    def __init__(self, options: MPCOptions, *, params: Params | None, Ts: float | None, observer: str | None,
                 observer_options: Mapping[str, Any] | None) -> None:
        super().__init__(params, Ts, observer, observer_options)
        self.N, self.Nu, self.terminal = options.N, options.Nu, options.terminal
        self.Q, self.R = options.Q, options.R
        self.soft_penalty, self.slack_weight = options.soft_penalty, options.slack_weight
        self.input_horizon = options.input_horizon
        self.At, self.Bt, self.Ct = design.velocity_form(self.plant)
        Qx = self.Ct.T @ self.Q @ self.Ct
        P_riccati, K_riccati = design.riccati_terminal_weight(self.At, self.Bt, Qx, self.R)
        self.P_N = P_riccati if self.terminal == "riccati" else Qx
        self.tail, self.pred, self.condition_number = self._choose_tail(options.tail, K_riccati)
        self.K_mpc = self.pred.unconstrained_gain()
        self._Ox, self._Oc = output_maps(self.pred)
        self.qp, self.rows = self._build_qp(self.pred)
        self._s = np.zeros(N_S)
        self._s[-1] = 1.0
        self._lqr_K: np.ndarray | None = None
        self._x_prev: np.ndarray | None = None
        self._y_prev: np.ndarray | None = None
        self._plan: np.ndarray | None = None
        self._shift = 0

    # --- offline -------------------------------------------------------------------------------------
    @property
    def lqr_K(self) -> np.ndarray:
        """Gain of the saturated-LQR fallback (`controllers.lqr`), computed on first use."""
        if self._lqr_K is None:
            self._lqr_K, _ = design.output_lqr(self.plant, self.Q, self.R)
        return self._lqr_K

    def _predict(self, At: np.ndarray, Bt: np.ndarray, Ct: np.ndarray, K: np.ndarray | None) -> design.Prediction:
        """The `controllers.design.Prediction` on (Ã, B̃, C̃) with this controller's weights and horizons."""
        return design.prediction(At, Bt, Ct, self.Q, self.R, self.P_N, self.N, self.Nu, K)

    def _build_qp(self, pred: design.Prediction) -> tuple[ParametricQP, dict[str, slice]]:
        """`build_qp` on ``pred`` with this controller's tail, limits and penalties."""
        return build_qp(pred, self.tail, u_max=self.u_max, x_max=self.params.x_max, soft_penalty=self.soft_penalty,
                        slack_weight=self.slack_weight, input_horizon=self.input_horizon)

    def _choose_tail(self, tail: str | None, K_riccati: np.ndarray) -> tuple[str, design.Prediction, float]:
        """(law, its prediction, its Hessian's condition number): the paper's unless too ill-conditioned."""
        return choose_tail(tail, lambda K: self._predict(self.At, self.Bt, self.Ct, K), K_riccati, self.N * self.Ts,
                           self.title, f"N={self.N}, Nu={self.Nu}", stacklevel=6)

    def qp_data(self, x_tilde: np.ndarray, u_prev: np.ndarray) -> dict[str, Any]:
        """The design QP (`qp`) for x̃ and u(k−1), for reference solvers: H, q, A, l, u (dense) and the ``rows``
        of each block (``input``, ``cart_upper``, ``cart_lower``, ``slack``); the last variable is the slack ε."""
        q, l, u = self.qp.data(np.concatenate([x_tilde, u_prev, [1.0]]))
        return {"H": self.qp.H, "q": q, "A": self.qp.A, "l": l, "u": u, "rows": dict(self.rows)}

    # --- online --------------------------------------------------------------------------------------
    def reset(self) -> None:
        super().reset()
        self._x_prev = None
        self._y_prev = None
        self._plan = None
        self._shift = 0

    def _parameter(self, x_hat: np.ndarray, y: np.ndarray) -> np.ndarray:
        """s = [x̃(k); u(k−1); 1], written in place, with x̃(k) = [x̂(k) − x̂(k−1); y(k−1)]; at the first step
        the plant is taken at rest: x(−1) = x(0)."""
        s = self._s
        if self._x_prev is None:
            self._x_prev, self._y_prev = x_hat, y
        np.subtract(x_hat, self._x_prev, out=s[S_DX])
        s[S_Y_PREV], s[S_U_PREV] = self._y_prev, self.u_prev
        self._x_prev, self._y_prev = x_hat, y
        return s

    def _prediction_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """The `output_maps` a shifted plan is predicted with: the design's."""
        return self._Ox, self._Oc

    def _fall_back(self, diag: Diagnostics, x_tilde: np.ndarray, x_hat: np.ndarray
                   ) -> tuple[np.ndarray, Diagnostics]:
        """After a failed solve: the shifted last plan while it has moves left, else the saturated LQR."""
        if self._plan is not None and self._shift + 1 < self.Nu:
            self._shift += 1
            m = N_INPUTS * self._shift
            c = np.concatenate([self._plan[m:], np.zeros(m)])
            diag.fallback = "shifted_plan"
            Ox, Oc = self._prediction_maps()
            out = Ox @ x_tilde + Oc @ c
            diag.predicted_outputs = out[N_INPUTS:].reshape(self.N, N_OUTPUTS)
            return self.u_prev + out[:N_INPUTS], diag
        self._plan = None
        diag.fallback = "lqr"
        return -self.lqr_K @ x_hat, diag

    def _control(self, x_hat: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, Diagnostics]:
        s = self._parameter(x_hat, y)
        x_tilde = s[S_X_TILDE]
        s_scale = max(map(abs, s.tolist()))  # = max(s.max(), −s.min()), exactly (s is finite)
        if s_scale > MAX_PARAMETER:
            diag = Diagnostics(0.0, 0, f"state beyond the QP's range (|x̃| > {MAX_PARAMETER:.0e})")
            return self._fall_back(diag, x_tilde, x_hat)
        plan, out, diag = self._solve(s, s_scale, x_hat)
        if plan is None or out is None:
            return self._fall_back(diag, x_tilde, x_hat)
        self._plan, self._shift = plan, 0
        diag.predicted_outputs = out[N_INPUTS:].reshape(self.N, N_OUTPUTS)
        return self.u_prev + out[:N_INPUTS], diag

    def _solve(self, s: np.ndarray, s_scale: float, x_hat: np.ndarray
               ) -> tuple[np.ndarray | None, np.ndarray | None, Diagnostics]:
        """(plan c, [Δu(k); y(k+1..k+N)] of it, diagnostics) for the parameter s (s_scale = max|s|), or (None,
        None, diagnostics)."""
        raise NotImplementedError


class OfMPC(VelocityMPC):
    """Velocity-form offset-free MPC; see the module docstring for the QP.

    Args:
      params: design model `Params` (default: nominal Table I); the plant may differ.
      Ts: sampling period, s (default `pdip_mj.params.CONTROL_TIMESTEP`).  N, Nu: prediction and control
        horizons (10, 3).
      Q: 4×4 output weight (default diag(1.5, 0.1, 1.5, 0.1)); R: 2×2 move weight (default 0.05 I).
      terminal: ``"riccati"`` (default) or ``"output"`` (the printed S = Q).
      tail: ``"zero"`` (the paper's law), ``"lqr"`` (pre-stabilised), or None (default: see the module).
      soft_penalty: ρ, the exact penalty on the cart-limit slack; slack_weight: w, its small quadratic.
      solver: ``"exact"`` (default) or ``"osqp"``; solver_settings: that solver's settings.
      observer: ``"full"`` (default), ``"kalman"`` or ``"disturbance"``; observer_options: its covariances.
      form: ``"velocity"`` (default, this class) or ``"disturbance"``: then the controller built is a
        `controllers.offset_free.DisturbanceMPC` with these options (its observers are its own).
      cost: None (the form's default) or one of `COSTS`; the velocity form's is ``"moves"``, the disturbance
        form's default ``"target"``.
    """

    name = "ofmpc"
    title = "OfMPC"

    def __new__(cls, *args: Any, form: str = "velocity", **options: Any) -> Any:
        """An `OfMPC` for ``form="velocity"``; for ``form="disturbance"`` the `DisturbanceMPC` of ``options``."""
        if form == "disturbance":
            from pdip_mj.controllers.offset_free import DisturbanceMPC  # it builds on this module

            return DisturbanceMPC(*args, **options)
        if form != "velocity":
            raise InputError(f"form must be one of {', '.join(map(repr, FORMS))}, got {form!r}")
        return super().__new__(cls)

    def __init__(self, *, params: Params | None = None, Ts: float | None = None, N: int = 10, Nu: int = 3,
                 Q: ArrayLike | None = None, R: ArrayLike | None = None, terminal: str = "riccati",
                 tail: str | None = None, soft_penalty: float = 1e4, slack_weight: float = 1.0,
                 input_horizon: int | None = None, solver: str = "exact",
                 solver_settings: Mapping[str, Any] | None = None, observer: str | None = None,
                 observer_options: Mapping[str, Any] | None = None, form: str = "velocity",
                 cost: str | None = None) -> None:
        if cost not in (None, "moves"):
            raise InputError(f"the velocity form's cost is 'moves' (outputs and Δu), got cost={cost!r}; "
                             "cost='target' needs form='disturbance'")
        options = MPCOptions(N=N, Nu=Nu, Q=Q, R=R, terminal=terminal, tail=tail, soft_penalty=soft_penalty,
                             slack_weight=slack_weight, input_horizon=input_horizon)
        if solver not in SOLVERS:
            raise InputError(f"solver must be one of {sorted(SOLVERS)}, got {solver!r}")
        super().__init__(options, params=params, Ts=Ts, observer=observer, observer_options=observer_options)
        self.backend = SOLVERS[solver](self.qp, solver_settings)

    def reset(self) -> None:
        super().reset()
        self.backend.reset()

    def _solve(self, s: np.ndarray, s_scale: float, x_hat: np.ndarray
               ) -> tuple[np.ndarray | None, np.ndarray | None, Diagnostics]:
        solution = self.backend.solve(s, s_scale)
        diag = Diagnostics(0.0, solution.iterations, solution.status)
        if solution.v is None:
            return None, None, diag
        return solution.v[:-1], solution.outputs, diag


# `controllers.describe` and `controllers.make` read the options from the constructor's signature; `__new__`
# only dispatches on ``form``, so the signature is `__init__`'s.
OfMPC.__new__.__signature__ = inspect.signature(OfMPC.__init__)  # type: ignore[attr-defined]
