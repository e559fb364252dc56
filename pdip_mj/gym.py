"""Gymnasium environments of the pdip_mj tasks: ``gymnasium.make("pdip_mj.gym:pdip_mj/Balance-v0")``.

`PdipEnv` is a native ``gymnasium.Env`` on the package's own dm_control task (`pdip_mj.load`) and renderer
(`pdip_mj.render.SceneRenderer`).  Every task of `pdip_mj.SUITE` gets an id, ``pdip_mj/<Name>-v0`` (`ENV_IDS`:
``pdip_mj/Balance-v0``, ``pdip_mj/SwingUp-v0``, ``pdip_mj/SwingUpSparse-v0``), registered when this module is
imported: Gymnasium 1.x loads no plug-in entry points, and the ``"pdip_mj.gym:"`` prefix of an id makes
``gymnasium.make`` (and ``make_vec``) import it first.

* **Actions**: ``Box(-1, 1, (2,), float32)``, scaled by u_max (5 N) to the cart forces [u1, u2] in N inside;
  values beyond ±1 saturate at ±u_max (the actuators' ``ctrlrange``).  ``actions="newtons"``: the forces
  themselves, ``Box(-u_max, u_max)``.
* **Observation**: ``Box(-inf, inf, (8,), float64)``, [x1, θ1, x2, θ2, ẋ1, θ̇1, ẋ2, θ̇2] (m, rad, m/s, rad/s;
  the angles are not wrapped).  The positions are the task's ``measured`` ones: exact unless ``task_kwargs``
  ask for sensor noise (``noise_snr_db`` or ``noise_std``), then with that white Gaussian noise, drawn anew
  each step; the velocities are exact.  ``info["state"]`` holds the exact 8-state, ``info["time"]`` the time.
* **Reward**: the task's (``get_reward`` of `pdip_mj.tasks.Balance`, `pdip_mj.tasks.SwingUp`), each step: for
  ``Balance`` and ``SwingUp`` the smooth reward in [0, 1], the product of upright Π (1 + cos θ_j)/2,
  centred (1 + Π g(x_j/x_max))/2, small control (4 + Π max(0, 1 − (u_j/u_max)²))/5 and small velocity
  (1 + min g(q̇_i/5))/2 with g(z) = 0.1^{z²}: 1 only upright, centred, at rest and unforced; for
  ``SwingUpSparse`` 1 when both |x_j| ≤ 0.25 m and cos θ_j ≥ 0.995, else 0.
* **Episode end**: ``terminated`` from the step at which the task's fall rule says fallen (``task_class(name)
  .fall_rule()``, on the exact positions: for the balance a pendulum at or past horizontal, |θ_j| ≥ π/2; for
  the swing-up only after the catch, both within 0.3 rad of upright, then one past horizontal) or a cart is
  past its rail end (|x_j| > x_max = 1 m), as `pdip_mj.simulate` stops a run; ``info["fallen"]`` and
  ``info["off_rails"]`` say which.  ``truncated`` at the task's time limit (``task_kwargs={"time_limit": …}``,
  default 10 s = 200 steps; dm_control's episode end; ``inf``: never), and after it `step` raises
  ``gymnasium.error.ResetNeeded``.  Both are True if the fall comes at the last step.
* **Seeding**: ``reset(seed=s)`` reseeds the task's ``random`` (its random start and sensor noise) with s, so
  the episode is the one of ``pdip_mj.load(task, task_kwargs={"random": s})``; a later ``reset()`` goes on
  from that stream.  Physics is deterministic: same seed and actions, same episode.
* **Rendering**: ``render_mode="rgb_array"`` (the mode listed in ``metadata["render_modes"]``): `render`
  returns the scene as (height, width, 3) uint8, ``width`` × ``height`` = 640 × 480 by default, off-screen
  (EGL or OSMesa, `pdip_mj.headless_gl`), without the videos' overlay.  ``gymnasium.make(..., render_mode=
  "rgb_array_list")`` gives the frames since the last call through Gymnasium's ``RenderCollection``.
  ``camera``: ``"follow"`` (the default, as the package's videos: a free camera that looks at the centre of
  mass through a 1 s lag, stepped once a control step), ``"track"`` or ``"fixed"`` (`pdip_mj.render`);
  ``quality``: ``"fast"`` (default) or ``"high"`` (shadows, MSAA).  ``metadata["render_fps"]`` = 1 / T_s (20 at
  the default T_s = 0.05 s, or ``environment_kwargs={"control_timestep": Ts}``), so ``RecordVideo`` plays an
  episode at its own length.

Keyword arguments of `PdipEnv` (``task_kwargs``, ``environment_kwargs``, ``actions``, ``camera``, ``width``,
``height``, ``quality``) pass through ``gymnasium.make``; ``task_kwargs`` and ``environment_kwargs`` as
`pdip_mj.load` takes them.  ``env.unwrapped.dm_env`` is the dm_control environment underneath.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium
import numpy as np
from dm_control.rl import control
from gymnasium import spaces

from pdip_mj import render
from pdip_mj.errors import InputError, integer
from pdip_mj.params import ACTUATORS, CART_OUTPUTS, CONTROL_TIMESTEP, STATES
from pdip_mj.tasks import SUITE, FallRule, Physics, check_action, load, task_class

__all__ = ["ACTIONS", "ENV_ID", "ENV_IDS", "PdipEnv", "env_id", "make_env", "register_tasks"]

#: The action conventions: ``normalized`` ([−1, 1], scaled by u_max) or ``newtons``.
ACTIONS = ("normalized", "newtons")
#: A seed `PdipEnv.reset` passes to the task's ``numpy.random.RandomState`` as it is (larger ones are hashed).
_SEED_LIMIT = 2**32


def env_id(task: str) -> str:
    """The Gymnasium id of task ``task`` of `pdip_mj.SUITE`: ``pdip_mj/<Name>-v0``, the name in CamelCase, with
    its task class's spelling for the part that names it (``swingup_sparse`` → ``pdip_mj/SwingUpSparse-v0``)."""
    head, *rest = task.split("_")
    spelled = task_class(task).__name__
    name = (spelled if head == spelled.lower() else head.title()) + "".join(part.title() for part in rest)
    return f"pdip_mj/{name}-v0"


class PdipEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """A task of `pdip_mj.SUITE` as a Gymnasium environment: spaces, reward, episode end, seeding and
    rendering as the module docstring says."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 1.0 / CONTROL_TIMESTEP}

    def __init__(self, task: str = "balance", render_mode: str | None = None, actions: str = "normalized",
                 camera: str = render.DEFAULT_CAMERA, width: int = 640, height: int = 480, quality: str = "fast",
                 task_kwargs: dict[str, Any] | None = None, environment_kwargs: dict[str, Any] | None = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InputError(f"render_mode must be None or one of {self.metadata['render_modes']}, got "
                             f"{render_mode!r} (gymnasium.make also takes 'rgb_array_list')")
        if actions not in ACTIONS:
            raise InputError(f"actions must be one of {ACTIONS}, got {actions!r}")
        if camera not in render.VIDEO_CAMERAS:
            raise InputError(f"camera must be one of {sorted(render.VIDEO_CAMERAS)}, got {camera!r}")
        if quality not in render.QUALITY:
            raise InputError(f"quality must be one of {sorted(render.QUALITY)}, got {quality!r}")
        self._size = (integer("width", width, low=1), integer("height", height, low=1))
        self.dm_env: control.Environment = load(task, task_kwargs=task_kwargs, environment_kwargs=environment_kwargs)
        self.task_name, self.render_mode, self.actions = task, render_mode, actions
        self.camera, self.quality = camera, quality
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.dm_env.control_timestep()}
        spec = self.dm_env.action_spec()
        self._u_max = np.asarray(spec.maximum, dtype=np.float64)
        if actions == "normalized":
            self._scale: np.ndarray | float = self._u_max
            low, high = -np.ones(len(ACTUATORS)), np.ones(len(ACTUATORS))
        else:
            self._scale, low, high = 1.0, np.asarray(spec.minimum), self._u_max
        self.action_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (len(STATES),), dtype=np.float64)
        self._x_max = self.dm_env.task.params.x_max
        self._fall: FallRule = task_class(task).fall_rule()
        self._scene: render.SceneRenderer | None = None
        self._ended = False

    @property
    def physics(self) -> Physics:
        """The `pdip_mj.Physics` being simulated."""
        physics: Physics = self.dm_env.physics
        return physics

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (the task's start, random unless ``task_kwargs`` give ``initial_state``); ``seed``
        reseeds the task's random start and noise.  ``options`` are accepted and unused."""
        super().reset(seed=seed)
        if seed is not None:
            self.dm_env.task.reseed(seed if seed < _SEED_LIMIT else np.random.SeedSequence(seed).generate_state(8))
        time_step = self.dm_env.reset()
        self._ended = False
        self._fall = task_class(self.task_name).fall_rule()
        if self.render_mode is not None and self.camera == "follow":
            self._renderer().reset_follow()
        return self._observation(time_step.observation), self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply ``action`` for one control period T_s (module docstring: actions, reward, episode end)."""
        if self._ended:
            raise gymnasium.error.ResetNeeded("the episode has reached its time limit: call reset() first")
        forces = np.asanyarray(action, dtype=np.float64)  # keeps an Action's design period Ts, which the task checks
        if forces.shape != (len(ACTUATORS),):
            check_action(forces)  # raises, naming the problem
        time_step = self.dm_env.step(forces * self._scale)
        self._ended = time_step.last()
        info = self._info()
        return (self._observation(time_step.observation), float(time_step.reward),
                info["fallen"] or info["off_rails"], bool(time_step.last()), info)

    def _observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return np.concatenate([observation["measured"], observation["velocity"]])

    def _info(self) -> dict[str, Any]:
        """The exact state and time, whether the run has fallen by the task's rule (which sees every sample,
        from the start's) and whether a cart is past its rail end; the follow camera steps to the new pose."""
        state = self.physics.state()
        q = state[:len(STATES) // 2]
        if self.render_mode is not None and self.camera == "follow":
            self._renderer().follow(q)
        time = float(self.physics.time())
        return {"state": state, "time": time, "fallen": self._fall(time, q),
                "off_rails": bool(np.max(np.abs(q[list(CART_OUTPUTS)])) > self._x_max)}

    def _renderer(self) -> render.SceneRenderer:
        if self._scene is None:
            self._scene = render.SceneRenderer(self.dm_env.task.params, self._size, self.camera, self.quality,
                                               fps=self.metadata["render_fps"],
                                               follow=render.follow_for(self.task_name))
        return self._scene

    def render(self) -> np.ndarray | None:
        """The scene at the current state, (height, width, 3) uint8, for ``render_mode="rgb_array"``."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode: make the environment with "
                                  "render_mode='rgb_array'")
            return None
        return self._renderer().render(self.physics.generalized_position())

    def close(self) -> None:
        """Free the renderer's OpenGL context (if any); closing twice is fine."""
        if self._scene is not None:
            self._scene.close()
            self._scene = None
        super().close()


def make_env(render_mode: str | None = None, actions: str = "normalized", camera: str = render.DEFAULT_CAMERA,
             width: int = 640, height: int = 480, task: str = "balance", task_kwargs: dict[str, Any] | None = None,
             environment_kwargs: dict[str, Any] | None = None, quality: str = "fast") -> PdipEnv:
    """`PdipEnv` directly, without ``gymnasium.make``'s wrappers (default the balance task)."""
    return PdipEnv(task=task, render_mode=render_mode, actions=actions, camera=camera, width=width, height=height,
                   quality=quality, task_kwargs=task_kwargs, environment_kwargs=environment_kwargs)


#: Task name -> Gymnasium id, for every task of `pdip_mj.SUITE` (`register_tasks`).
ENV_IDS: dict[str, str] = {}


def register_tasks() -> dict[str, str]:
    """Register an id (`env_id`) for every task of `pdip_mj.SUITE` not registered yet (done on import; call it
    again after adding a task) and return `ENV_IDS`."""
    for name in SUITE:
        ENV_IDS[name] = env_id(name)
        if ENV_IDS[name] not in gymnasium.registry:
            gymnasium.register(ENV_IDS[name], entry_point=f"{__name__}:PdipEnv", kwargs={"task": name})
    return ENV_IDS


register_tasks()
#: The balance task's id.
ENV_ID = ENV_IDS["balance"]
