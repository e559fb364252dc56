r"""The robustness report: how far each controller and observer holds a plant unlike its design model.

``pdip-mj robustness --out DIR`` (or ``Report(...).run(DIR, jobs=2)``) writes ``DIR/report.md`` and
``DIR/report.json`` and prints the summary table.  Every run is a `pdip_mj.Run` of a `pdip_mj.sweep.Sweep`:

* it starts from x̿ (`pdip_mj.paper.X_BARBAR`, the hard start of Figs 4–5 and 8–9), lasts ``duration``
  (10 s), with white Gaussian noise of ``noise_snr_db`` (35 dB, as Figs 6–9) on the measured outputs, and is
  stopped once a pendulum falls or a cart leaves the rails (`pdip_mj.sweep.BASE_RUN`);
* each controller keeps its design model (Table I, or its preset's: `pdip_mj.controllers.presets`); only the
  simulated plant changes.

**Configurations** (``--configs``, comma-separated): ``CONTROLLER[:PRESET][+OBSERVER]``, a registered
controller (or ``module:Class``), optionally one of its presets (`pdip_mj.controllers.PRESETS`) and an
observer (`pdip_mj.controllers.observers.OBSERVERS`, overriding the preset's).  Default, `DEFAULT_CONFIGS`:
``ofmpc:paper`` (the paper's configuration: OfMPC with its steady-state Kalman filter), ``ofmpc:robust``,
``nmpc:robust``, ``lqr:robust``, and ``ofmpc+disturbance`` (the OfMPC's defaults with the plain disturbance
observer, the best configuration before the presets, for comparison).

**Verdicts.**  A run is *stabilised* if it ran its whole duration, never fell, kept its carts on the rails,
and every output was within the band over the last ``hold`` s (`pdip_mj.Trajectory.stabilised`).  Two
bands, from the same runs: the report's, ``band`` = 2 cm / 0.02 rad over the last ``hold`` = 2 s, as the
README gives Figs 8–9 (the default of `--band`, `--hold`), and the package default 1 cm / 0.01 rad over the
last 1 s, which measurement noise alone keeps a run from x̿ out of on some seeds (ERRATA 14).  *Fell*: a
pendulum fell or the physics diverged.

**The studies**, each per configuration, one `Sweep` (a folder) each:

1. *One parameter at a time* (``oat/<param>/``): each parameter of ``params`` over ``steps`` (11) values, all
   others nominal, each value with ``seeds`` (20) noise seeds ``seed … seed + seeds − 1``.  Scaled
   parameters (`SCALED`: the masses M1 M2 m1 m2, the lengths l1 l2 h, k_s, the viscous frictions mu1 mu2 v1
   v2; also d and lo if asked for) run nominal × linspace(0.5, 1.5, steps) (J_j follows m_j, l_j).  Dry
   friction (Fc1 Fc2 Tc1 Tc2: 0 in Table I, so a scale is useless) runs absolute ranges, `ABSOLUTE`: Fc_j
   from 0 to 0.5 N (10 % of u_max) and Tc_j from 0 to 0.005 N·m (the gravity torque m_j g l_j θ of a
   pendulum 0.019 rad from upright).  The paper gives no dry friction for the rig; these ranges are this
   package's choice.  Reported per parameter and value: the fraction of seeds stabilised in each band and the
   falls; per group (the five of the robust presets' floors, M1 M2 m1 m2 k_s; every scaled parameter; dry
   friction): the totals, the falls restricted to ×[0.7, 1.3], and the cases (parameter, value) held by every
   seed.
2. *Joint Monte-Carlo* (``joint/``): ``samples`` (200) plants, each drawing M1, M2, m1, m2, k_s as
   nominal × (1 + U(−spread, spread)) (spread 0.2: ±20 %) independently, sample i with the noise seed
   ``seed + i`` (`pdip_mj.sweep`'s Monte-Carlo: the same draws as ``pdip-mj sweep --samples``).
3. *Uniform mass scale* (``mass/x<s>/``): every mass (M1, M2, m1, m2) × s (`pdip_mj.Params.scaled_masses`),
   ``seeds`` noise seeds per s.  From s = 1 the search steps upward on the grid 1 + k·``mass_step`` (0.05)
   until a scale where not every seed is stabilised in the report's band, or past the top of ``mass_range``
   (0.1 to 3), and likewise downward.  Reported: the largest s (and the smallest) up to which every grid
   scale from 1 held every seed, and the first scale that did not (with its counts).  Scales are run a few
   grid steps ahead (`MASS_LOOKAHEAD`), so a search computes at most that many scales past its end.

**Files.** ``DIR/<config>/<study>/`` are sweep folders (sweep.json, runs.jsonl, results.csv with both
verdicts, summary.json; no roa.png); a killed report rerun with the same command computes only the runs
missing (each folder resumes; a changed preset or setting is refused, as a sweep refuses another one).
``report.md``: the markdown tables; ``report.json``: the same numbers and the settings.  All runs of a round
go through one pool of ``jobs`` workers.

A quick check: ``pdip-mj robustness --out /tmp/r --seeds 2 --samples 10 --params M1 --configs ofmpc:robust``.
"""

from pdip_mj.robustness.configs import (
    ABSOLUTE,
    DEFAULT_CONFIGS,
    DEFAULT_PARAMS,
    FIVE,
    INNER,
    SCALE_RANGE,
    SCALED,
    Config,
)
from pdip_mj.robustness.report import Report
from pdip_mj.robustness.tables import markdown, summary_table

__all__ = ["ABSOLUTE", "DEFAULT_CONFIGS", "DEFAULT_PARAMS", "FIVE", "INNER", "SCALED", "SCALE_RANGE", "Config",
           "Report", "markdown", "summary_table"]
