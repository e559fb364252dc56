"""Identify the rig from its logs: the plant's parameters and input delay with 95 % intervals (`identify`,
``pdip-mj identify``; the user's guide is docs/identify.md).

The method: **multiple shooting** over short windows (1 s by default).  The plant is open-loop unstable (poles
±4.15 and ±2.34 rad/s at Table I), so a closed-loop log replayed open loop from a start estimated off the log
leaves it within a fraction of a second; each window is instead an open-loop MuJoCo rollout from its own start
state [q, q̇], fitted with the parameters.  The unknowns are the free parameters (`PARAMETERS`) and 8 start
states per window; the residuals are (measured − predicted) / σ_c over the four measured positions of every
sample (`pdip_mj.identification.problem`).  `scipy.optimize.least_squares` (trust-region reflective, bounds)
solves it with a Jacobian whose non-zero blocks come from one batched `mujoco.rollout` call.

Built on `mujoco.sysid` (the ``sysid`` extra): its `Parameter`/`ParameterDict` with bounds and spec modifiers,
`apply_param_modifiers_spec` and `calculate_intervals`.  Three of its defaults are replaced: a sequence's
initial state is fixed there (here each window's is fitted), its finite-difference Jacobian reruns every window
for every column (here one batch per parameter and 8 for all the window states at once), and it resamples the
controls linearly (here the logged command is held, as the rig holds it).  docs/identify.md gives the numbers.
"""

from pdip_mj.identification.fit import identify
from pdip_mj.identification.logs import LOG_COLUMNS, Log, log_from_arrays, read_log
from pdip_mj.identification.parameters import DEFAULT_FIT, PARAMETERS
from pdip_mj.identification.report import FILES, check_folder, plot_heldout, write
from pdip_mj.identification.result import Estimate, HeldOut, Identification
from pdip_mj.identification.screen import Combination

__all__ = ["DEFAULT_FIT", "FILES", "LOG_COLUMNS", "PARAMETERS", "Combination", "Estimate", "HeldOut",
           "Identification", "Log", "check_folder", "identify", "log_from_arrays", "plot_heldout", "read_log",
           "write"]
