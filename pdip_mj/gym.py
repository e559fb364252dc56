"""Gymnasium: ``gymnasium.make("pdip_mj.gym:pdip_mj/Balance-v0")`` (``pip install 'pdip-mj[gym]'``).

The balance task (`pdip_mj.task`) through shimmy's ``DmControlCompatibilityV0``, with what RL libraries
expect:

* actions normalised to [−1, 1] and scaled to ±u_max (the convention of dm_control's benchmarking tasks
  and of RL libraries); ``actions="newtons"`` keeps the cart forces in N;
* ``render_fps`` = 1 / T_s (20 at the default T_s = 0.05 s, or ``environment_kwargs={"control_timestep": …}``),
  so a recorded episode lasts as long as the episode (shimmy's default, 1000 T_s, plays it 2.5× fast);
* the ``track`` camera at 640×480 by default, so the rig fills the frame.

Gymnasium 1.0 dropped entry-point plugins, so the environment is registered when this module is imported;
the ``"pdip_mj.gym:"`` prefix of the id makes ``gymnasium.make`` import it.  Keyword arguments of
`make_env` (``task``, ``task_kwargs``, ``environment_kwargs``, ``actions``, ``camera``, ``width``, ``height``)
pass through ``gymnasium.make``.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium.wrappers import RescaleAction
from shimmy import DmControlCompatibilityV0

from pdip_mj.errors import InputError
from pdip_mj.model import CAMERAS
from pdip_mj.task import load

ENV_ID = "pdip_mj/Balance-v0"

__all__ = ["ACTIONS", "ENV_ID", "make_env"]
ACTIONS = ("normalized", "newtons")


def make_env(render_mode: str | None = None, actions: str = "normalized", camera: str = "track",
             width: int = 640, height: int = 480, task: str = "balance", task_kwargs: dict | None = None,
             environment_kwargs: dict | None = None) -> gymnasium.Env:
    """A task of `pdip_mj.SUITE` (default the balance task) as a Gymnasium environment (module docstring);
    ``task_kwargs`` and ``environment_kwargs`` as `pdip_mj.load` takes them (``control_timestep``, ...)."""

    if actions not in ACTIONS:
        raise InputError(f"actions must be one of {ACTIONS}, got {actions!r}")
    if camera not in CAMERAS:
        raise InputError(f"camera must be one of {sorted(CAMERAS)}, got {camera!r}")
    dm_env = load(task, task_kwargs=task_kwargs, environment_kwargs=environment_kwargs)
    env = DmControlCompatibilityV0(dm_env, render_mode=render_mode,
                                   render_kwargs={"camera_id": camera, "width": width, "height": height})
    env.metadata = {**env.metadata, "render_fps": 1.0 / dm_env.control_timestep()}
    return RescaleAction(env, np.float64(-1.0), np.float64(1.0)) if actions == "normalized" else env


if ENV_ID not in gymnasium.registry:
    gymnasium.register(ENV_ID, entry_point=make_env)  # type: ignore[arg-type]  # keywords pass through make
