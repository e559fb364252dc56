r"""Named configurations of the built-in controllers: ``controllers.make(name, preset=...)``.

``"paper"``: the paper's practical case (Section IV-B): its weights and horizons with its steady-state Kalman
filter on the noisy measured positions (Q_n = I₈, R_n = I₄), as Figs 6–9 run.

``"robust"``: output feedback (noisy measured positions only) that holds a plant unlike the design model.
Each change was measured on the MuJoCo plant from x̿ at 35 dB, one parameter at a time over ×[0.5, 1.5]
(`pdip_mj.robustness`, ``pdip-mj robustness``), and by the spectral radius of the linear loop (plant, observer
and the unconstrained law) over the same range:

* **A design model at the heavy, soft end** (`DESIGN_SCALES`): cart masses ×1.5 (×1.3 for the NMPC, ×1.25 for
  the LQR) and k_s ×0.8 (×0.65 for the NMPC, nominal for the LQR) of the nominal, or of the ``params`` given.
  A plant with heavier carts than its model gets less acceleration than predicted, saturates from x̿ and
  falls (the paper's design falls at M_j ×1.3 even with the full state); one with lighter carts only gets a
  higher loop gain, which costs noise.
* **The OfMPC and the LQR: pendulum weight** Q = diag(q_x, 30, q_x, 30) (the paper's 0.1 on θ_j, ×300).  The
  paper's weights leave the linear loop unstable (spectral radius up to 1.03) for k_s ≤ 0.7 k_s,nominal even
  with the full state: an antisymmetric limit cycle of ±0.024 rad.  With this weight every case is stable.
  The OfMPC doubles the cart weight, q_x = 3 (the LQR keeps 1.5): the carts' common mode, weakly held, wanders
  with the noise, and its 2 s mean is the offset left under a push.
* **... and a slower disturbance observer** (``observer="disturbance"``, R_n = 0.01 I₄, Q_d = 300; 3000 for the
  LQR, against the default 3e4): d̂ follows a push within about a second instead of a few steps, and feeds
  less noise into x̂.
* **The LQR cancels d̂** (``cancel_disturbance=True``): u = −K x̂ − d̂, offset-free under pushes and model
  errors; the paper's LQR estimates d̂ and never uses it.
* **The NMPC: the disturbance EKF** (``observer="disturbance-ekf"``) and R = 0.2 I₂, the paper's Q.  The
  linear filter's model is wrong far from the upright, so with it the NMPC kept a sixth of its full-state
  antisymmetric region; the nonlinear filter keeps most of it, and its cart forces keep it offset-free.  The
  heavier pendulum weight shrinks that region (175 against 274 of 441 starts), so the NMPC keeps the paper's,
  and a larger R in its place damps the light-cart end.  Its forces' random walk, σ_d = 0.2 N a step (the
  filter's default 0.05), lets d̂ absorb the heavier design model's error fast enough to settle from x̿ by
  4.3 s (6.4 s with 0.05).

**With a delay** (``delay=`` given, > 0, `pdip_mj.controllers.delay`): a delay costs phase margin, and the extra
loop gain the heavy design model gives a light plant (×1.5 at the light end of ×[0.7, 1.3] is ×2.1) is no longer
affordable: on the typical rig (10 ms delay, 20 ms lag, told as delay=0.03) the OfMPC's and the NMPC's linear loops
are unstable at M_j ×0.7 (spectral radius 1.087 and 1.038), and at a 50 ms delay the OfMPC's is at the nominal plant
(1.026).  `DELAYED_DESIGN_SCALES` are re-chosen by the same spectral radius (the prototype's ``tune_scales.py``):
OfMPC M_j ×1.2 (k_s ×0.8 kept), worst 0.989 on the rig and 0.973 at 50 ms; NMPC M_j ×1.2, k_s ×0.85, worst 0.998
and 0.971.  The LQR's loop is stable at ×1.25, but it falls from x̿ with M2 ×1.3 on the rig (5 of 20: the
saturated transient); ×1.35 holds it (0.992, 0.970), with the cart weight 5 (`DELAYED_OPTIONS`): its carts'
common mode, held by no integral action, wanders further with a delay (2 of 80 runs at 50 ms never entered 2 cm
with 1.5).  The OfMPC keeps the paper's horizons 10, 3 (its delay default 20, 8 settles later from x̿ at 50 ms
and fell once in 20 runs at ×1.2 masses).  Measured on the prototype, 40 seeds from x̄ and x̿ at 35 dB, a 50 ms
delay told 0.05: no falls for any of the three on the nominal plant; with both cart masses ×1.2 the OfMPC falls
on 2 of 80 (the NMPC and the LQR on none), and on the typical rig one parameter at a time over ×[0.7, 1.3] on 48
of 700 (M_j ×1.3 and M2 ×1.2; the NMPC and the LQR on none): no design scale found holds both ends for it.

A preset is only defaults: ``controllers.make("ofmpc", preset="robust", N=20)`` is the robust preset with
N = 20, and ``params=`` given with a preset is the rig's nominal model, to which the preset's scales apply.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pdip_mj.errors import InputError
from pdip_mj.params import Params, as_params

__all__ = ["DELAYED_DESIGN_SCALES", "DELAYED_OPTIONS", "DESIGN_SCALES", "OBSERVER_BOUND", "PRESETS",
           "preset_options"]

#: A preset's options that belong to its observer: dropped when another observer is asked for.
OBSERVER_BOUND = ("observer_options", "cancel_disturbance")

_PAPER = {"observer": "kalman"}
_PENDULUM_WEIGHT = 30.0

#: controller name → preset name → its options (the design model's scales apart, in `DESIGN_SCALES`).
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "ofmpc": {"paper": _PAPER, "robust": {"Q": np.diag([3.0, _PENDULUM_WEIGHT] * 2).tolist(), "observer": "disturbance",
                                          "observer_options": {"Rn": 0.01, "Qd": 300.0}}},
    "nmpc": {"paper": _PAPER, "robust": {"R": (0.2 * np.eye(2)).tolist(), "observer": "disturbance-ekf",
                                         "observer_options": {"disturbance_std": 0.2}}},
    "lqr": {"paper": _PAPER, "robust": {"Q": np.diag([1.5, _PENDULUM_WEIGHT] * 2).tolist(), "observer": "disturbance",
                                        "observer_options": {"Rn": 0.01, "Qd": 3000.0}, "cancel_disturbance": True}},
}

#: (controller, preset) → the factors its design model's `Params` fields are scaled by.
DESIGN_SCALES: dict[tuple[str, str], dict[str, float]] = {
    ("ofmpc", "robust"): {"M1": 1.5, "M2": 1.5, "ks": 0.8},
    ("nmpc", "robust"): {"M1": 1.3, "M2": 1.3, "ks": 0.65},
    ("lqr", "robust"): {"M1": 1.25, "M2": 1.25},
}
#: (controller, preset) → its design scales in place of `DESIGN_SCALES` when the controller knows of a delay
#: (module docstring).
DELAYED_DESIGN_SCALES: dict[tuple[str, str], dict[str, float]] = {
    ("ofmpc", "robust"): {"M1": 1.2, "M2": 1.2, "ks": 0.8},
    ("nmpc", "robust"): {"M1": 1.2, "M2": 1.2, "ks": 0.85},
    ("lqr", "robust"): {"M1": 1.35, "M2": 1.35},
}
#: (controller, preset) → the options it adds (over its own) when the controller knows of a delay.
DELAYED_OPTIONS: dict[tuple[str, str], dict[str, Any]] = {
    ("ofmpc", "robust"): {"N": 10, "Nu": 3},
    ("lqr", "robust"): {"Q": np.diag([5.0, _PENDULUM_WEIGHT] * 2).tolist()},
}


def preset_options(name: str, preset: str, params: Params | None = None, delayed: bool = False) -> dict[str, Any]:
    """The options of controller ``name``'s ``preset`` (copies), with the design model: ``params`` (the rig's
    nominal model, default Table I) scaled by the preset's `DESIGN_SCALES` (given unscaled if it has none).
    ``delayed``: for a controller told of a delay, `DELAYED_DESIGN_SCALES` and `DELAYED_OPTIONS` instead.

    Raises:
      InputError: the controller has no presets, or none of that name (the message lists them).
    """
    mine = PRESETS.get(name)
    if mine is None:
        raise InputError(f"controller {name!r} has no presets; those with presets: {', '.join(PRESETS)}")
    if preset not in mine:
        raise InputError(f"controller {name!r} has no preset {preset!r}; its presets: {', '.join(mine)}")
    options = {key: (dict(value) if isinstance(value, dict) else value) for key, value in mine[preset].items()}
    scales = (DELAYED_DESIGN_SCALES if delayed else DESIGN_SCALES).get((name, preset), {})
    if delayed:
        options.update(DELAYED_OPTIONS.get((name, preset), {}))
    if scales or params is not None:
        nominal = as_params(params)
        options["params"] = nominal.replace(**{field: getattr(nominal, field) * k for field, k in scales.items()})
    return options
