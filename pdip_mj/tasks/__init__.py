"""The dm_control tasks: balance both pendulums upright with the carts centred, or swing them up first.

In the style of ``dm_control.suite``: a `Physics` subclass with named accessors (`pdip_mj.tasks.physics`),
one module per task (`pdip_mj.tasks.balance`, `pdip_mj.tasks.swingup`), and the task factories registered in
`SUITE` (`pdip_mj.tasks.registry`); `load` builds a viewer-less `dm_control.rl.control.Environment`.  What a
task takes is checked in `pdip_mj.tasks.inputs`.  Adding a task is one module with one factory decorated with
``@registered(TaskClass, tags)``, imported here: `load`, `pdip_mj.simulate`, sweeps, the CLI's ``--task`` and
Gymnasium take its name.  (The factories themselves are reached through `SUITE` or `load`: ``SUITE["balance"]``
is `pdip_mj.tasks.balance.balance`.)  Every factory takes the run's facts as keywords
(``time_limit``, ``params``, ``initial_state``, ``random``, ``noise_snr_db``, ``noise_std``,
``disturbance``; `pdip_mj.Run.task_kwargs`) and ``environment_kwargs``.

Observations (float64): ``position`` = [x1, θ1, x2, θ2] (m, rad), ``velocity`` = [ẋ1, θ̇1, ẋ2, θ̇2], and
``measured``: the positions as a sensor reads them, with white Gaussian noise when asked for.

Measurement noise (ERRATA 13): ``noise_snr_db`` sets one standard deviation for the four channels,
σ = rms(y(0)) / 10^(SNR/20), where rms(y(0)) = √(mean of y_i(0)²) is the RMS of the initial output
vector: the power MATLAB's ``awgn(y0, SNR, 'measured')`` would measure.  (From x̿ at 35 dB, σ ≈ 1.7 mm or
mrad.)  ``noise_std`` sets σ directly instead.  The noise is drawn from the task's ``random`` seed.
Action: the cart forces [u1, u2] in N, bounds ±u_max (MuJoCo clamps to the actuators' ``ctrlrange``).
One control step is T_s of physics: the task's default `CONTROL_TIMESTEP` = 0.05 s, or
``environment_kwargs={"control_timestep": Ts}``, a whole number of physics steps.  An action that carries
the period its controller was designed for (`pdip_mj.controllers.base.Action`) is refused at another one.

Episode end: the time limit only.  As in dm_control's own tasks, an episode runs on after a pendulum falls or
a cart passes its rail end (the physics keeps integrating, the reward stays low); each task's `FallRule` says
when a run has fallen, which `pdip_mj.simulate` (``stop_on_fall``), the summaries, the sweeps and the
Gymnasium environments (``terminated``) follow.
"""

from pdip_mj.tasks.balance import FALL_ANGLE, Balance, FallRule
from pdip_mj.tasks.inputs import (
    MAX_ANGLE,
    MAX_SPEED,
    NOISE_SNR_RANGE_DB,
    check_action,
    check_period,
    check_state,
    check_time_limit,
)
from pdip_mj.tasks.physics import JOINTS, Physics
from pdip_mj.tasks.registry import SUITE, environment, load, physics_from, registered, task_class
from pdip_mj.tasks.swingup import (
    CATCH_ANGLE,
    CATCH_HOLD,
    SPARSE_CART,
    SPARSE_COSINE,
    CatchFallRule,
    SwingUp,
    wrap,
)

__all__ = ["CATCH_ANGLE", "CATCH_HOLD", "FALL_ANGLE", "JOINTS", "MAX_ANGLE", "MAX_SPEED", "NOISE_SNR_RANGE_DB",
           "SPARSE_CART", "SPARSE_COSINE", "SUITE", "Balance", "CatchFallRule", "FallRule", "Physics", "SwingUp",
           "check_action", "check_period", "check_state", "check_time_limit", "environment", "load", "physics_from",
           "registered", "task_class", "wrap"]
