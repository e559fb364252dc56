r"""What the velocity-form MPCs share (the paper's OfMPC, `pdip_mj.controllers.velocity_form`, the NMPC,
`pdip_mj.controllers.nmpc`, and the disturbance form's moves cost, `pdip_mj.controllers.disturbance_form`): their
options (`MPCOptions`), their QP (`build_qp`, `soft_qp`) and its tail law (`choose_tail`).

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

**With an input delay** (``delay``, `pdip_mj.controllers.delay`) the same QP is built on the augmented model's
velocity form: x̃ = [Δx; Δu(k−1); …; Δu(k−n_q); y(k−1)], s 2 n_q longer; the moves, and so the input rows, are
unchanged (`pdip_mj.controllers.velocity_form`).  A horizon left to None is the controller's `default_horizons`,
which may depend on the delay.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from pdip_mj.controllers import design
from pdip_mj.controllers.base import ControllerOptions, DelayOptions
from pdip_mj.controllers.design import N_INPUTS, N_OUTPUTS
from pdip_mj.controllers.options import matrix, option
from pdip_mj.controllers.qp import INFINITY, ParametricQP
from pdip_mj.errors import InputError, integer, real
from pdip_mj.params import CART_OUTPUTS

__all__ = ["COSTS", "FORMS", "MAX_HORIZON", "MAX_PARAMETER", "MAX_PENALTY", "PAPER_LAW_HORIZON", "REFUSED_HORIZON",
           "TAILS", "TERMINALS", "MPCOptions", "build_qp", "choose_tail", "input_rows", "output_maps", "soft_qp"]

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
#: The OfMPC's forms: the paper's velocity form, or the disturbance-model form (`pdip_mj.controllers.disturbance_form`).
FORMS = ("velocity", "disturbance")
#: The costs: on the outputs and the moves Δu (the velocity form's), or on x − x_s and u − u_s (a target's).
COSTS = ("moves", "target")


#: The largest soft_penalty and slack_weight: the QP's weights stay within 12 orders of magnitude.
MAX_PENALTY = 1e12


@dataclasses.dataclass(frozen=True)
class MPCOptions(DelayOptions):
    """The options of the velocity-form MPC that the OfMPC, the NMPC and the disturbance form share."""

    IN_EFFECT = {**ControllerOptions.IN_EFFECT, "Q": design.Q_PAPER, "R": design.R_PAPER}

    N: int | None = option(10, "prediction horizon, control steps (at most MAX_HORIZON = 2000; None: 10)")
    Nu: int | None = option(3, "control horizon: the free moves, 1 <= Nu <= N (None: 3)")
    Q: ArrayLike | None = option(None, "4×4 output weight (None: the paper's diag(1.5, 0.1, 1.5, 0.1))")
    R: ArrayLike | None = option(None, "2×2 weight of the input moves (None: the paper's 0.05 I)")
    terminal: str = option("riccati", "terminal weight: 'riccati' (the Riccati recursion's, ERRATA 10) or 'output' "
                                      "(the printed S = Q, unstable at N = 10)")
    tail: str | None = option(None, "the moves after Nu: 'zero' (the paper's law, inputs held), 'lqr' "
                                    "(pre-stabilised predictions, the input limits over all N moves), or None: "
                                    "'zero' while N*Ts <= 1 s, else 'lqr'")
    soft_penalty: float = option(1e4, "ρ, the exact (linear) penalty on the cart-limit slack")
    slack_weight: float = option(1.0, "w, the slack's small quadratic weight")
    input_horizon: int | None = option(None, "the moves the input limits hold over, Nu..N (None: Nu for the "
                                             "paper's law, N for the LQR tail)")

    @classmethod
    def default_horizons(cls, delay: float, Ts: float) -> tuple[int, int]:
        """(N, N_u) in effect where ``N``, ``Nu`` are None, for an input delay of ``delay`` s at period ``Ts``."""
        return 10, 3

    @property
    def horizons(self) -> tuple[int, int]:
        """(N, N_u) in effect: the options, or where None `default_horizons` of this delay and period."""
        default_N, default_Nu = self.default_horizons(self.delay, self.period)
        return (default_N if self.N is None else self.N), (default_Nu if self.Nu is None else self.Nu)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.N is not None:
            self._put("N", integer("N", self.N, low=1))
        if self.Nu is not None:
            self._put("Nu", integer("Nu", self.Nu, low=1))
        N, Nu = self.horizons
        if N > MAX_HORIZON:
            raise InputError(f"N must be <= {MAX_HORIZON} steps (the dense QP data grows as N²: 128 MB of input "
                             f"rows at N = {MAX_HORIZON}), got {N!r}")
        if Nu > N:
            raise InputError(f"need horizons 1 <= Nu <= N, got N={N!r}, Nu={Nu!r}")
        if self.input_horizon is not None:
            self._put("input_horizon", integer("input_horizon", self.input_horizon, low=1))
            if not Nu <= self.input_horizon <= N:
                raise InputError(f"input_horizon must lie in Nu..N = {Nu}..{N}, got {self.input_horizon!r}")
        if self.terminal not in TERMINALS:
            raise InputError(f"terminal must be 'riccati' or 'output', got {self.terminal!r}")
        if self.tail is not None and self.tail not in TAILS:
            raise InputError(f"tail must be 'zero', 'lqr' or None, got {self.tail!r}")
        horizon = N * self.period
        if self.tail == "zero" and horizon > REFUSED_HORIZON + _slack(horizon):
            raise InputError(f"tail='zero' (the paper's law) at N={N}, Nu={Nu}: its predictions run the "
                             f"unstable plant open loop over N·Ts = {horizon:g} s (> {REFUSED_HORIZON:g} s), where its "
                             "QP's Hessian is too ill-conditioned to solve accurately; use tail='lqr' (pre-stabilised "
                             "predictions)")
        for name in ("soft_penalty", "slack_weight"):  # beyond 1e12 the QP's Hessian is singular in floats
            self._put(name, real(name, getattr(self, name), low=0.0, strict_low=True, high=MAX_PENALTY))
        if self.Q is not None:
            self._put("Q", matrix("Q", self.Q, N_OUTPUTS, definite=False))
        if self.R is not None:
            self._put("R", matrix("R", self.R, N_INPUTS, definite=True))


def _slack(horizon: float) -> float:
    """N·T_s in floats: 20 × 0.05 is 1.0000000000000002."""
    return 1e-9 * max(1.0, horizon)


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
    Any state whose moves are Δu serves as x̃: the disturbance form's [x̂; d̂; u(k−1)]
    (`pdip_mj.controllers.disturbance_form`)."""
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
      InputError: predictions that overflow (a ``tail="zero"`` beyond `REFUSED_HORIZON` is refused by `MPCOptions`).
    """
    def conditioned(K: np.ndarray | None) -> tuple[design.Prediction, float]:
        pred = predict(K)
        if not (np.isfinite(pred.H).all() and np.isfinite(pred.F).all()):
            raise InputError(f"{title} {horizons}: the predictions overflow over {horizon:g} s; use a shorter "
                             "horizon N")
        return pred, float(np.linalg.cond(pred.H))

    if tail == "lqr" or (tail is None and horizon > PAPER_LAW_HORIZON + _slack(horizon)):
        if tail is None:
            warnings.warn(f"{title} {horizons}: a horizon of N·Ts = {horizon:g} s (> {PAPER_LAW_HORIZON:g} s) uses "
                          "pre-stabilised predictions (tail='lqr'), not the paper's law (Δu = 0 after Nu moves), "
                          "which is ill-conditioned and slow there. Pass tail='lqr' to choose it"
                          + (", or tail='zero' to insist." if horizon <= REFUSED_HORIZON else
                             f" (tail='zero' is refused beyond {REFUSED_HORIZON:g} s)."), stacklevel=stacklevel)
        return ("lqr", *conditioned(K_tail))
    return ("zero", *conditioned(None))
