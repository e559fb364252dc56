"""The rig's MuJoCo scene off-screen, pose by pose (`SceneRenderer`), from one of `VIDEO_CAMERAS`: the model's
cameras, or ``follow``, the renderer's own, which looks at the centre of mass through a lag (`Follow`); and the
render and encode settings (`QUALITY`).  What each video panel draws under its overlay, and what
`pdip_mj.gym` renders."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import NamedTuple

import mujoco
import numpy as np

from pdip_mj import headless_gl
from pdip_mj.errors import InputError
from pdip_mj.model import CAMERA_TARGET, CAMERAS, PIVOT_HEIGHT, build_model
from pdip_mj.params import Params
from pdip_mj.tasks import SwingUp, task_class

__all__ = ["DEFAULT_CAMERA", "DEFAULT_FPS", "DEFAULT_QUALITY", "DEFAULT_SIZE", "FOLLOW", "FOLLOW_SWING", "QUALITY",
           "VIDEO_CAMERAS", "Follow", "Quality", "SceneRenderer", "follow_for"]

#: Frames per second of a video, and of the follow camera's steps, unless told otherwise.
DEFAULT_FPS = 30.0
#: Width and height of one panel, pixels, unless told otherwise.
DEFAULT_SIZE = (640, 480)
DEFAULT_CAMERA = "follow"
#: The `QUALITY` videos get unless told otherwise.
DEFAULT_QUALITY = "fast"
#: The renderer's own camera: (distance m, azimuth and elevation in degrees as in `pdip_mj.model.CAMERAS`,
#: time constant s).  It looks at the system's centre of mass through a first-order lag, so the rig moves
class Follow(NamedTuple):
    """The renderer's own camera: distance from its aim (m), azimuth and elevation (degrees, as in
    `pdip_mj.model.CAMERAS`), the time constant of its lag (s) and the height it aims at (m)."""

    distance: float
    azimuth: float
    elevation: float
    tau: float
    height: float


#: The ``follow`` camera: it looks at the system's centre of mass through a first-order lag, so the rig moves
#: on screen when the carts travel and the view catches up within about a second.
FOLLOW = Follow(1.6, 26.0, 15.0, 1.0, CAMERA_TARGET[2])
#: The ``follow`` camera of a swing-up: farther and aimed at the pivots, so a hanging pendulum is in view.
FOLLOW_SWING = Follow(2.3, 26.0, 8.0, 1.0, PIVOT_HEIGHT - 0.1)


def follow_for(task: str) -> Follow:
    """The ``follow`` camera for runs of ``task``: `FOLLOW_SWING` for a swing-up, else `FOLLOW`."""
    return FOLLOW_SWING if issubclass(task_class(task), SwingUp) else FOLLOW
#: Every camera a video can use: the model's and ``follow``.
VIDEO_CAMERAS = ("follow", *CAMERAS)


@dataclasses.dataclass(frozen=True)
class Quality:
    """Render and encode settings: MSAA samples, whether the key light casts shadows (they show the rig
    standing on its legs, at about 4× the render cost), and the libx264 preset and CRF."""

    offsamples: int
    shadows: bool
    preset: str
    crf: int


#: ``fast`` (default) renders and encodes several times faster than ``high``; see ``make bench``.
QUALITY = {"fast": Quality(offsamples=0, shadows=False, preset="ultrafast", crf=23),
           "high": Quality(offsamples=4, shadows=True, preset="medium", crf=18)}


class SceneRenderer:
    """The rig's MuJoCo scene off-screen, pose by pose, from one of `VIDEO_CAMERAS`: what each video panel
    draws under its overlay, and what `pdip_mj.gym` renders.

    ``SceneRenderer(params, size, camera, quality, fps)`` builds its own model of ``params`` (a `Params`,
    default Table I) for the scene, so rendering never touches a simulation's.  `render` draws positions
    q = [x1, θ1, x2, θ2].  The ``follow`` camera (`FOLLOW`) looks at the centre of mass through a first-order
    lag of one step per frame at ``fps``: `follow` advances it to the next frame's pose (`reset_follow` starts
    it afresh), or `render` takes the look-at point; the model's cameras ignore both.  `close` frees the
    OpenGL context.  Raises `pdip_mj.headless_gl.RenderingUnavailable` if no off-screen context can be created.
    """

    def __init__(self, params: Params | None = None, size: Sequence[int] = DEFAULT_SIZE, camera: str = DEFAULT_CAMERA,
                 quality: str | Quality = DEFAULT_QUALITY, fps: float = DEFAULT_FPS, follow: Follow = FOLLOW) -> None:
        if camera not in VIDEO_CAMERAS:
            raise InputError(f"camera must be one of {sorted(VIDEO_CAMERAS)}, got {camera!r}")
        if isinstance(quality, str) and quality not in QUALITY:
            raise InputError(f"quality must be one of {sorted(QUALITY)}, got {quality!r}")
        settings = QUALITY[quality] if isinstance(quality, str) else quality
        if headless_gl.problem:
            raise headless_gl.unavailable()
        model = build_model(params)
        buffer = model.vis.global_
        buffer.offwidth, buffer.offheight = max(size[0], buffer.offwidth), max(size[1], buffer.offheight)
        model.vis.quality.offsamples = settings.offsamples
        model.light_castshadow[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, "key")] = settings.shadows
        try:
            self.renderer = mujoco.Renderer(model, height=size[1], width=size[0])
        except Exception as error:  # no display, library or device: whatever the backend raises
            raise headless_gl.unavailable(f"{type(error).__name__}: {error}") from error
        self.model, self.data = model, mujoco.MjData(model)
        self.camera: str | mujoco.MjvCamera = camera
        #: The follow camera's look-at point at the last `follow` (None: not started).
        self.lookat: np.ndarray | None = None
        self._follow = follow
        self._gain = 1.0 - np.exp(-1.0 / (fps * follow.tau))
        if camera == "follow":
            free = mujoco.MjvCamera()
            distance, azimuth, elevation = follow.distance, follow.azimuth, follow.elevation
            free.type = mujoco.mjtCamera.mjCAMERA_FREE
            # MuJoCo's free camera: azimuth of the viewing direction (90: along +y), elevation negative looks down
            free.distance, free.azimuth, free.elevation = distance, 90.0 + azimuth, -elevation
            self.camera = free

    def _pose(self, q: np.ndarray) -> np.ndarray:
        """Set the scene to positions ``q`` (kinematics, centre of mass for ``track``, the spring's path) and
        return the point ``follow`` aims at: the centre of mass at the camera's aim height."""
        self.data.qpos[:] = q
        mujoco.mj_fwdPosition(self.model, self.data)
        return np.array([self.data.subtree_com[0][0], self.data.subtree_com[0][1], self._follow.height])

    def reset_follow(self) -> None:
        """Start the follow camera afresh: the next `follow` looks straight at its pose's centre of mass."""
        self.lookat = None

    def follow(self, q: np.ndarray) -> np.ndarray:
        """Advance the follow camera's look-at point by one frame, to the pose ``q``, and return it."""
        com = self._pose(q)
        self.lookat = com if self.lookat is None else self.lookat + self._gain * (com - self.lookat)
        return self.lookat

    def render(self, q: np.ndarray, lookat: np.ndarray | None = None) -> np.ndarray:
        """The frame (height, width, 3) of uint8 of positions ``q``; the follow camera looks at ``lookat``
        (default: where the last `follow` left it, or at ``q``'s centre of mass if it has not started)."""
        com = self._pose(q)
        if isinstance(self.camera, mujoco.MjvCamera):
            self.camera.lookat[:] = lookat if lookat is not None else com if self.lookat is None else self.lookat
        self.renderer.update_scene(self.data, camera=self.camera)
        return self.renderer.render()

    def close(self) -> None:
        """Free the renderer's OpenGL context; closing it twice does nothing."""
        if getattr(self, "renderer", None) is not None:
            self.renderer.close()
            self.renderer = None
