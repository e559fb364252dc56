r"""Scorecards: one command scores any controller's performance and robustness by a fixed protocol, and the
built-in controllers' cards make a leaderboard that anyone's controller joins by running the same command.

::

    pdip-mj score ofmpc --preset robust --task balance --out card --jobs 2
    pdip-mj score mymodule:MyController --task balance --out mine --jobs 2    # PYTHONPATH=. for a local module
    pdip-mj score ofmpc,lqr --preset robust --task balance --out both         # one folder per controller

    card = pdip_mj.score("ofmpc", task="balance", preset="robust", jobs=2)     # a Scorecard
    card.overall, card.performance, card.robustness, card.criterion("delay").curve

The controller is a registered name with its ``--preset``, ``--option NAME=VALUE`` (``CONTROLLER.NAME=VALUE``
for one of several) and ``--observer``; a ``module:Class`` plug-in, no entry point needed (the module must be
importable: installed, or on ``PYTHONPATH``, for the worker processes too); or, through the API, a controller
class or object (any `pdip_mj.controllers.Policy` or callable ``u = f(time_step)``; each run gets a pickled copy
of it, so no run inherits another's state).  The card (scores.json) records the protocol's version, the
package's version and the controller's settings; ``pdip_mj.score.read_card`` reads it back, as data (a file
received from someone runs nothing).

**The protocol** (version `PROTOCOL_VERSION` = 1; every output names it, and any change of what follows changes
it).  Every run is a `pdip_mj.Run` of the controller on the task (``balance`` or ``swingup``), 10 s long
(`protocol.DURATION`), stopped once lost (a pendulum fell, a cart left the rails), on the ideal plant (Table I,
no noise, no rig effect) but for the one thing a criterion varies.  The controller keeps its design model (Table
I, or its preset's) throughout.  A run *succeeds* by the task's own verdict (`pdip_mj.Trajectory.stabilised`:
it ran its whole duration, never fell by the task's fall rule, kept its carts on the rails, and every output was
within 1 cm / 0.01 rad of the goal, angles modulo 2π for the swing-up, over the last 1 s).  A run whose controller
raises, or returns NaN (or anything not two finite forces), fails, with its error in runs.csv and scores.json;
the card goes on.

*Performance* runs start from the paper's starts (balance: x̄ and x̿, `pdip_mj.paper`; swing-up: hanging at
rest) and from the task's own random start (`pdip_mj.tasks.Balance.random_start`: |x_j|, |θ_j| ≤ 0.05, q̇ ~
0.01 N(0, 1); `pdip_mj.tasks.SwingUp.random_start`: hanging, 0.01 N(0, 1) on every state) drawn with the seeds
1 … 8 (`protocol.RANDOM_SEEDS`): 10 runs for balance, 9 for the swing-up.  Per run, from the force F applied to
the plant (`pdip_mj.Trajectory.applied`) and the true velocities, sampled at the control steps (T_s):

==================  ======================================================  ==============  ============  ======
criterion           value c of a run                                        c_n balance     c_n swing-up  weight
==================  ======================================================  ==============  ============  ======
success             the task's verdict (above)                              –               –             gate
time                time to settle into the band for good, s                5 s             10 s          0.2
energy              Σ_k Σ_j |F_j (ẋ_j(t_k) + ẋ_j(t_k+1))/2| T_s, J          4 J             30 J          0.1
peak_force          max |F_j|, N                                            5 N (u_max)     5 N           0.1
integrated_force    Σ_k (|F_1| + |F_2|) T_s, N·s                            10 N·s          50 N·s        0.1
force_cost          Σ_k (F_1² + F_2²) T_s, N²·s                             20 N²·s         200 N²·s      0.1
smoothness          std of the changes F_j(k+1) − F_j(k), both carts, N     1 N             2 N           0.2
velocity_cost       Σ_k q̇ᵀq̇ T_s (m²/s, rad²/s)                              2               150           0.2
==================  ======================================================  ==============  ============  ======

A run's score on a criterion is 1 − min(c / c_n, 1) if it succeeded, else 0; the criterion's score is the mean
over the runs, and the success's the fraction that succeeded.  The normalisations c_n (`protocol.NORMALISATION`)
are about what a built-in controller spends from the hard start x̿ on balance and on a swing-up (the peak force's
is the actuator's range: a saturating run scores 0 on it).  The **performance** score is Σ w_c × score_c with the
weights above (`protocol.PERFORMANCE_WEIGHTS`, sum 1, after RealAIGym's double-pendulum leaderboard): in [0, 1],
and 0 without success, since every criterion of a failed run is 0.

*Robustness*: each criterion varies one thing over 21 values (``steps``), the rest nominal, and each value runs
two conditions (`protocol.CONDITIONS`): balance from x̿ without a push, and from x̄ with a push of 0.5 N on cart 1
throughout the run (`protocol.PUSH`, the ``push`` scenario's, which an offset-free controller rejects); the
swing-up from hanging, without and with that push.  Every robustness run has seed 0 (`protocol.ROBUSTNESS_SEED`)
for its sensor and force noise.

==========  ============================================================================================  ======
criterion   what varies (21 values each)                                                                   weight
==========  ============================================================================================  ======
model       each plant parameter alone: M1 M2 m1 m2 l1 l2 J1 J2 h d ks lo mu1 mu2 v1 v2 over nominal ×     0.2
            linspace(0.5, 1.5) (J_j follows m_j and l_j, and varies alone too); the dry frictions Fc1 Fc2
            (0 … 0.5 N) and Tc1 Tc2 (0 … 0.005 N·m) over the robustness report's absolute ranges, 0 in
            Table I (`pdip_mj.robustness.ABSOLUTE`).  Not g (no rig's gravity is wrong), nor u_max and x_max
            (the task's limits, not the plant's).  20 parameters: 840 runs
noise       measurement noise σ = 0 … 4 mm / 4 mrad on each measured output (``noise_std``)                  0.2
force_noise white noise σ = 0 … 0.5 N on each cart's applied force (``force_noise_std``)                     0.2
lag         actuator response: the first-order lag τ = 0 … 0.1 s of the applied force (``actuator_tau``)     0.2
delay       input delay 0 … 0.1 s, 5 ms (two physics steps) apart (``input_delay``)                          0.2
==========  ============================================================================================  ======

Each criterion's score is the fraction of its runs that succeeded (42 per criterion, 840 for the model, whose
card also gives each parameter's); ``curve`` is that fraction at each value, which score.png draws.  The
**robustness** score is their weighted mean, equal weights (`protocol.ROBUSTNESS_WEIGHTS`: each criterion is one
kind of imperfection of a real rig).  The **overall** score is the mean of the performance and robustness
scores; a leaderboard ranks by it.  The sensor noise is on what the sensors read (``measured``): a controller that
reads the true state (the built-in controllers without an observer) is not affected by it, which its card shows
(its settings name no observer); the leaderboard's entries all estimate their state from the noisy positions.

**Determinism.**  Every run is seeded, its facts fixed by the protocol, and its controller fresh: a built-in
controller is built once per worker and reset per run (bit for bit a fresh one), any other is built (or copied)
anew for every run.  The card is a pure function of its runs, in the protocol's order, so scores.json and
runs.csv are the same bytes on a rerun, with ``--jobs 1`` or ``--jobs 2``, and on a Dask cluster
(``--scheduler tcp://…``, ``pip install 'pdip-mj[cluster]'``).  Wall times are never in a card.

**Files** in ``--out``: ``scorecard.json`` (the folder's marker: which controller, task and settings), ``runs.jsonl``
(one line per finished run, with the pdip-mj and protocol versions that made it), ``scores.json`` (the
`Scorecard`), ``scores.csv`` (one row per criterion: its kind, score, weight, runs, successes, errors,
normalisation, unit, mean value), ``runs.csv`` (one row per run of the protocol: the criterion, the parameter,
the value's step and value, the start, the push, the seed, the verdict, the error, the performance values, the
run's key) and ``score.png`` (each criterion's score as a bar beside those of the built-in controllers, read from
the committed leaderboard, `pdip_mj.score.leaderboard`; and per robustness criterion the success over its 21
values).  With several controllers each card is in ``--out/<controller>/``.

**Resuming.**  A card reuses the finished runs of its folder's runs.jsonl (a killed card loses only the runs in
progress: the same command resumes; Ctrl-C says so).  Runs made by another pdip-mj or protocol version are
computed again, with one warning line, and never mixed in.  A folder holding another controller's card, or
anything not ours, is refused before anything is written; so is any bad input (an unknown controller, task,
preset, option or observer, ``--jobs 0``): one ``pdip-mj:`` line, exit 2, no folder made.

**Cost** (2 shared cores, ``--jobs 2``, while other work ran): a balance card is 1018 runs of the protocol, 975
distinct (the nominal run is shared by every criterion's nominal value): about 45 s (LQR, robust) to 75 s (OfMPC)
and 2.5 min (NMPC, robust); on an idle machine about half.  ``--quick`` (`QUICK`: 3 values per criterion, one
random start, the model criterion on M1 and k_s only; 39 runs, 28 distinct) is a first look in seconds; its card
says it is not the standard protocol, and no leaderboard takes it.

**The leaderboard** (`pdip_mj.score.leaderboard`, docs/leaderboard.md): ``make leaderboard`` scores every
built-in balancing controller (OfMPC, NMPC, LQR) with its presets ``paper`` and ``robust``, and the delay-aware
robust preset (``robust`` with ``--option delay=0.05``: told the middle of the delay criterion's range), on
balance; and on the swing-up the swing-up controller (the only one that swings up) with each built-in balancer,
from the full state and with its extended Kalman filter.  Each row gives the command that makes it again; a
plug-in's card is drawn beside them in its score.png.
"""

from pdip_mj.score.card import Criterion, Part, Scorecard
from pdip_mj.score.files import read_card
from pdip_mj.score.protocol import PROTOCOL_VERSION, QUICK, STANDARD, Case, Protocol, cases
from pdip_mj.score.scoring import Entry, score, score_many

__all__ = ["PROTOCOL_VERSION", "QUICK", "STANDARD", "Case", "Criterion", "Entry", "Part", "Protocol", "Scorecard",
           "cases", "read_card", "score", "score_many"]
