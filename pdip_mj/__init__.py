"""pdip-mj: MuJoCo model and offset-free MPC of the parallel-type double inverted pendulum.

Conventions (units, signs, the ``qpos`` order) are stated once, in `pdip_mj.params`.
"""

from pdip_mj import interrupts

# The command line stops with one line on Ctrl-C even while this package is still being imported.
interrupts.install_early()

from pdip_mj import headless_gl  # noqa: E402
from pdip_mj.version import __version__  # noqa: E402

# Off-screen rendering without a display (EGL, else OSMesa), decided before mujoco or dm_control is imported.
headless_gl.configure()

from pdip_mj import controllers, lagrangian, paper, render  # noqa: E402
from pdip_mj.closed_loop import simulate  # noqa: E402
from pdip_mj.disturbance import Disturbance  # noqa: E402
from pdip_mj.errors import InputError  # noqa: E402
from pdip_mj.excitation import Excitation  # noqa: E402
from pdip_mj.identification import identify  # noqa: E402
from pdip_mj.model import build_model, build_spec, model_path  # noqa: E402
from pdip_mj.params import CONTROL_TIMESTEP, Params  # noqa: E402
from pdip_mj.run_description import Run  # noqa: E402
from pdip_mj.scorecard import score  # noqa: E402  (the function; its package is pdip_mj.scorecard)
from pdip_mj.tasks import SUITE, Physics, load  # noqa: E402
from pdip_mj.trajectory import Trajectory  # noqa: E402

__all__ = ["__version__", "CONTROL_TIMESTEP", "Disturbance", "Excitation", "InputError", "Params", "Physics",
           "SUITE", "Run", "Trajectory", "build_model", "build_spec", "controllers", "identify", "lagrangian", "load",
           "model_path", "paper", "render", "score", "simulate"]
