"""Gymnasium: ``gymnasium.make("pdip_mj.gym:pdip_mj/Balance-v0")`` (``pip install 'pdip-mj[gym]'``).

The balance task (`pdip_mj.task`) through shimmy's ``DmControlCompatibilityV0``, with what RL libraries
expect:

* actions normalised to [−1, 1] and scaled to ±u_max (the convention of dm_control's benchmarking tasks
  and of RL libraries); ``actions="newtons"`` keeps the cart forces in N;
* ``render_fps`` = 1 / T_s = 20, so a recorded episode lasts as long as the episode (shimmy's default, 50,
  plays a 10 s episode in 4 s);
* the ``track`` camera at 640×480 by default, so the rig fills the frame.

Gymnasium 1.0 dropped entry-point plugins, so the environment is registered when this module is imported;
the ``"pdip_mj.gym:"`` prefix of the id makes ``gymnasium.make`` import it.  Keyword arguments of
`make_env` (``task_kwargs``, ``actions``, ``camera``, ``width``, ``height``) pass through ``gymnasium.make``.
"""

from __future__ import annotations

import gymnasium
from gymnasium.wrappers import RescaleAction

from pdip_mj.errors import InputError
from pdip_mj.model import CAMERAS
from pdip_mj.params import CONTROL_TIMESTEP
from pdip_mj.task import load

ENV_ID = "pdip_mj/Balance-v0"
ACTIONS = ("normalized", "newtons")


def make_env(render_mode: str | None = None, actions: str = "normalized", camera: str = "track",
             width: int = 640, height: int = 480, task_kwargs: dict | None = None) -> gymnasium.Env:
    """The balance task as a Gymnasium environment (module docstring)."""
    from shimmy import DmControlCompatibilityV0

    if actions not in ACTIONS:
        raise InputError(f"actions must be one of {ACTIONS}, got {actions!r}")
    if camera not in CAMERAS:
        raise InputError(f"camera must be one of {sorted(CAMERAS)}, got {camera!r}")
    env = DmControlCompatibilityV0(load(task_kwargs=task_kwargs), render_mode=render_mode,
                                   render_kwargs={"camera_id": camera, "width": width, "height": height})
    env.metadata = {**env.metadata, "render_fps": 1.0 / CONTROL_TIMESTEP}
    return RescaleAction(env, -1.0, 1.0) if actions == "normalized" else env


if ENV_ID not in gymnasium.registry:
    gymnasium.register(ENV_ID, entry_point=make_env)
