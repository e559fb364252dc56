"""Headless MP4 videos of closed-loop runs: ``write_video(trajectories, "run.mp4")``.

Frames come from `mujoco.Renderer` off-screen (EGL, else OSMesa: see `pdip_mj.headless_gl`), the overlay is drawn
with Pillow, and mediapy encodes H.264 through imageio-ffmpeg's ffmpeg binary (no system ffmpeg needed).
Several trajectories are shown side by side, one panel each.

Time base: frame i shows the plant at t_i = i / fps, i = 0 … N − 1 with N = round(T · fps), so a run of T s
gives T s of video.  The run is replayed physics step by physics step from its x(0), inputs and
disturbance (MuJoCo is deterministic, and the replay is checked against the recorded states), and
q(t_i) is interpolated linearly between the two physics steps, 2.5 ms apart, around t_i.  The overlay
shows u(k), held on t_k ≤ t_i < t_{k+1}.

Why replay rather than record the physics-rate positions during the run: the replay of a 10 s run costs
about 54 ms, ~1 % of making its video, and only videos pay it; recording would cost every run (a sweep's
too) about 20 µs per control step, +16 % on the physics, for 4000 × 4 numbers most runs never use.  And
the replay checks the recorded states, so a video cannot show a trajectory other than the one saved.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
from collections.abc import Iterable, Sequence
from typing import Any, NamedTuple

import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont
from PIL.PngImagePlugin import PngInfo

from pdip_mj import headless_gl
from pdip_mj.errors import InputError, real
from pdip_mj.model import CAMERA_TARGET, CAMERAS, COLOURS, PIVOT_HEIGHT, build_model
from pdip_mj.output_folders import check_writable_dir, writable_dir
from pdip_mj.params import CART_OUTPUTS, OUTPUTS, Params, control_substeps
from pdip_mj.progress import progress_bar
from pdip_mj.tasks import Physics, SwingUp, task_class
from pdip_mj.trajectory import Trajectory

__all__ = ["DEFAULT_CAMERA", "DEFAULT_FPS", "DEFAULT_QUALITY", "DEFAULT_SIZE", "FOLLOW", "FOLLOW_SWING",
           "POSTER_KEY", "QUALITY", "VIDEO_CAMERAS", "Follow", "Overlay", "Quality", "SceneRenderer",
           "check_settings", "check_video_args", "follow_for", "frame_positions", "frame_times", "frames",
           "poster_metadata", "show", "write_video"]

DEFAULT_FPS = 30.0
DEFAULT_SIZE = (640, 480)  # width, height of one panel, pixels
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


def check_video_args(path: str | os.PathLike[str], fps: float = DEFAULT_FPS, size: Sequence[int] = DEFAULT_SIZE,
                     camera: str = DEFAULT_CAMERA, quality: str = DEFAULT_QUALITY,
                     poster: float | Sequence[float] | None = None,
                     duration: float | None = None) -> pathlib.Path:
    """Validate the video settings and that ``path`` can be written, before anything is simulated.

    poster: a time in s within the run (``duration`` s long, when known), several (a strip), or None.
    """
    path = pathlib.Path(path)
    if path.suffix.lower() != ".mp4":
        raise InputError(f"video path must end in .mp4, got {str(path)!r}")
    check_settings(fps, size, camera, quality)
    for t in _poster_times(poster):
        real("poster", t, low=0.0, high=duration, unit="s (a time within the run)")
    check_writable_dir(path.parent)
    if path.is_dir() or (path.exists() and not os.access(path, os.W_OK)):
        raise InputError(f"cannot write video {str(path)!r}")
    return path


#: The PNG text key under which a poster says what it shows (`poster_metadata`).
POSTER_KEY = "pdip-mj"


def _poster_times(poster: float | Sequence[float] | None) -> list[float]:
    """The poster's times, s: none, one, or several (a strip)."""
    if poster is None:
        return []
    if isinstance(poster, (list, tuple, np.ndarray)):
        return list(poster)
    return [poster]  # type: ignore[list-item]  # a number; real() names anything else


def poster_metadata(runs: list[Trajectory], times: list[float], fps: float, size: Sequence[int], camera: str,
                    quality: str) -> dict:
    """What a poster shows: each panel's `Run` and duration, the poster's times (s, top to bottom) and the
    video's settings."""
    return {"runs": [tr.run.to_dict() for tr in runs], "durations_s": [float(tr.t[-1]) for tr in runs],
            "poster_s": [float(t) for t in times], "fps": fps, "size": list(size), "camera": camera,
            "quality": quality}


def check_settings(fps: float, size: Sequence[int], camera: str, quality: str) -> None:
    """The frame rate, panel size, camera and quality, each named if wrong."""
    real("fps", fps, low=0.0, strict_low=True, high=240.0)
    if not (len(size) == 2 and all(isinstance(n, (int, np.integer)) and 16 <= n <= 4096 and n % 2 == 0
                                   for n in size)):
        raise InputError(f"video size must be two even integers in [16, 4096] (H.264 4:2:0), got {size!r}")
    if camera not in VIDEO_CAMERAS:
        raise InputError(f"camera must be one of {sorted(VIDEO_CAMERAS)}, got {camera!r}")
    if quality not in QUALITY:
        raise InputError(f"quality must be one of {sorted(QUALITY)}, got {quality!r}")


def frame_times(trajectory: Trajectory, fps: float = DEFAULT_FPS) -> np.ndarray:
    """t_i = i / fps, i = 0 … N − 1, N = round(T · fps) for a run of T s."""
    return np.arange(int(round(trajectory.t[-1] * fps))) / fps


def frame_positions(trajectory: Trajectory, fps: float = DEFAULT_FPS) -> tuple[np.ndarray, np.ndarray]:
    """Frame times t_i (N,) and positions q(t_i) (N, 4), by replaying the run (module docstring)."""
    t_phys, q_phys = _replay(trajectory)
    t = frame_times(trajectory, fps)
    return t, np.column_stack([np.interp(t, t_phys, q_phys[:, j]) for j in range(len(OUTPUTS))])


def write_video(trajectories: Trajectory | Iterable[Trajectory], path: str | os.PathLike[str],
                fps: float = DEFAULT_FPS, size: Sequence[int] = DEFAULT_SIZE, camera: str = DEFAULT_CAMERA,
                quality: str = DEFAULT_QUALITY, poster: float | Sequence[float] | None = None,
                progress: bool = True) -> pathlib.Path:
    """Render one `Trajectory` (or several, side by side) to the MP4 ``path`` and return its path.

    size: (width, height) of one panel in pixels.  camera: one of `VIDEO_CAMERAS`: ``"follow"`` (the
    default, `FOLLOW`: the centre of mass through a lag), ``"track"`` (moves with the centre of mass) or
    ``"fixed"`` (both rails end to end).  quality: a key of `QUALITY`.  poster: if a time in s, also
    save the picture at that instant as a PNG beside the video (same name, ``.png``; the instant itself, its
    clock reading that time, not the nearest video frame); several times: those pictures stacked, a strip.
    The PNG holds what it shows under the text key ``pdip-mj`` (`poster_metadata`): the runs, the times and the
    video settings, so the command that made it can be checked against it.  Side by side, the longest run sets
    the length, and a shorter one holds its last frame.  The video is written to a temporary file and moved
    into place only when complete.
    Raises `pdip_mj.headless_gl.RenderingUnavailable` if no off-screen OpenGL context can be created.
    """
    import imageio_ffmpeg  # loaded only to write a video
    import mediapy

    runs = [trajectories] if isinstance(trajectories, Trajectory) else list(trajectories)
    if not runs or not all(isinstance(tr, Trajectory) for tr in runs):
        raise InputError("write_video takes a pdip_mj.Trajectory or a list of them")
    path = check_video_args(path, fps, tuple(size), camera, quality, poster, max(tr.t[-1] for tr in runs))
    writable_dir(path.parent)
    frames = max(len(frame_times(tr, fps)) for tr in runs)
    if frames == 0:
        raise InputError(f"a run of {max(tr.t[-1] for tr in runs):g} s is shorter than one frame at {fps:g} fps")
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    partial = path.with_name(f".{path.stem}.partial.mp4")
    times = _poster_times(poster)
    settings = QUALITY[quality]
    painters: list[_Panel] = []
    try:  # interrupted anywhere (Ctrl-C, or SIGTERM under the CLI), no partial file is left and `path` is untouched
        painters.extend(_Panel(tr, fps, size, camera, settings) for tr in runs)
        with mediapy.VideoWriter(partial, shape=(size[1], size[0] * len(runs)), fps=fps, codec="h264",
                                 crf=settings.crf, ffmpeg_args=["-preset", settings.preset,
                                                                "-movflags", "+faststart"]) as writer:
            with progress_bar(frames, progress, "rendering", "frame") as bar:
                for i in range(frames):
                    writer.add_image(np.concatenate([p.frame(i) for p in painters], axis=1))
                    bar.update()
        # the poster shows each requested instant itself, not the nearest frame (1.35 s is no frame at 30 f/s)
        poster_images = [np.concatenate([p.at(t) for p in painters], axis=1) for t in times]
        os.replace(partial, path)
        if poster_images:
            strip = Image.fromarray(np.concatenate(poster_images, axis=0))
            info = PngInfo()
            info.add_text(POSTER_KEY, json.dumps(poster_metadata(runs, times, fps, size, camera, quality)))
            strip.save(path.with_suffix(".png"), pnginfo=info)
    finally:
        partial.unlink(missing_ok=True)
        for p in painters:
            p.close()
    return path


def frames(trajectories: Trajectory | Iterable[Trajectory], fps: float = DEFAULT_FPS,
           size: Sequence[int] = DEFAULT_SIZE, camera: str = DEFAULT_CAMERA,
           quality: str = DEFAULT_QUALITY) -> np.ndarray:
    """The frames `write_video` would encode, as an array (N, height, width × runs, 3) of uint8."""
    runs = [trajectories] if isinstance(trajectories, Trajectory) else list(trajectories)
    if not runs or not all(isinstance(tr, Trajectory) for tr in runs):
        raise InputError("frames takes a pdip_mj.Trajectory or a list of them")
    check_settings(fps, tuple(size), camera, quality)
    count = max(len(frame_times(tr, fps)) for tr in runs)
    painters: list[_Panel] = []
    try:
        painters.extend(_Panel(tr, fps, size, camera, QUALITY[quality]) for tr in runs)
        return np.stack([np.concatenate([p.frame(i) for p in painters], axis=1) for i in range(count)])
    finally:
        for p in painters:
            p.close()


def show(trajectories: Trajectory | Iterable[Trajectory], fps: float = DEFAULT_FPS, size: Sequence[int] = DEFAULT_SIZE,
         camera: str = DEFAULT_CAMERA, **kwargs: Any) -> str | None:
    """Show the run(s) as a video inline in a notebook (`mediapy.show_video` of `frames`)."""
    import imageio_ffmpeg  # loaded only to write a video
    import mediapy

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    return mediapy.show_video(frames(trajectories, fps, size, camera), fps=fps, **kwargs)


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
        if getattr(self, "renderer", None) is not None:
            self.renderer.close()
            self.renderer = None


class _Panel:
    """One run's frames: the MuJoCo scene (`SceneRenderer`) at the frame times and the overlay on top."""

    def __init__(self, trajectory: Trajectory, fps: float, size: Sequence[int], camera: str, quality: Quality) -> None:
        if headless_gl.problem:
            raise headless_gl.unavailable()
        self.trajectory = trajectory
        self._t_physics, self._q_physics = _replay(trajectory)
        self.t = frame_times(trajectory, fps)
        self.q = self._positions(self.t)
        self.scene = SceneRenderer(trajectory.params, size, camera, quality, fps, follow_for(trajectory.run.task))
        self.overlay = Overlay(size, trajectory)
        self.lookat = np.array([self.scene.follow(q) for q in self.q]) if camera == "follow" else None

    def _positions(self, times: np.ndarray) -> np.ndarray:
        """q at ``times``, interpolated between the physics steps of the replay, (len(times), 4)."""
        return np.column_stack([np.interp(times, self._t_physics, self._q_physics[:, j]) for j in range(len(OUTPUTS))])

    def frame(self, i: int) -> np.ndarray:
        """Frame i, or this run's last frame once it has ended (side by side, a shorter run holds its end)."""
        i = min(i, len(self.q) - 1)
        image = self.scene.render(self.q[i], None if self.lookat is None else self.lookat[i])
        return self.overlay.draw(image, self.t[i], self.q[i])

    def at(self, t: float) -> np.ndarray:
        """The picture at time ``t`` itself (s, held at this run's end once it has ended): positions from the
        replay, the follow camera's aim interpolated between the frames around t, the overlay's clock t."""
        t = min(float(t), float(self.trajectory.t[-1]))
        q = self._positions(np.array([t]))[0]
        lookat = None
        if self.lookat is not None:
            lookat = np.array([np.interp(t, self.t, self.lookat[:, j]) for j in range(self.lookat.shape[1])])
        return self.overlay.draw(self.scene.render(q, lookat), t, q)

    def close(self) -> None:
        if getattr(self, "scene", None) is not None:
            self.scene.close()


class Overlay:
    """Controller name and time (top left), a red "FALLEN" mark (top right) from the moment a pendulum passes
    horizontal; u1, u2 against ±u_max and x1, x2 against ±x_max (bottom).

    Gauge row 0 is u1, row 1 u2, row 2 the carts; `gauge` gives each one's box, `strip_top` the strip's top.
    """

    #: Gauge rows: (name, unit); the value's scale is u_max for N and x_max for m.
    ROWS = (("u1", "N"), ("u2", "N"), ("x1, x2", "m"))

    def __init__(self, size: Sequence[int], trajectory: Trajectory) -> None:
        self.width, self.height = size
        s = self.height / 480
        self.s, self.trajectory = s, trajectory
        self.big, self.small = (ImageFont.load_default(size=max(9, round(n * s))) for n in (20, 14))
        self.colours = {j: tuple(round(255 * c) for c in COLOURS[f"cart{j}"][:3]) for j in (1, 2)}
        self.k_max = len(trajectory.u) - 1
        self.fell_at = trajectory.fell_at

    @property
    def strip_top(self) -> float:
        """Top of the gauge strip, pixels from the top of the frame."""
        return self.height - 86 * self.s

    def gauge(self, row: int) -> tuple[float, float, float, float]:
        """Box (left, top, right, bottom) of gauge ``row``, in pixels; its centre line is zero."""
        y = self.strip_top + (8 + 26 * row) * self.s
        return 92 * self.s, y + 2 * self.s, self.width - 120 * self.s, y + 16 * self.s

    def draw(self, frame: np.ndarray, t: float, q: np.ndarray) -> np.ndarray:
        """``frame`` with the overlay for time ``t`` and positions ``q`` drawn on it."""
        tr, s, w, h = self.trajectory, self.s, self.width, self.height
        p = tr.params
        u = tr.u[min(int(t / tr.Ts + 1e-9), self.k_max)]
        image = Image.fromarray(frame)
        d = ImageDraw.Draw(image, "RGBA")
        d.rounded_rectangle([8 * s, 8 * s, 8 * s + max(d.textlength(tr.label, self.big), 120 * s) + 16 * s, 62 * s],
                            6 * s, fill=(255, 255, 255, 200))
        d.text((16 * s, 12 * s), tr.label, fill=(20, 20, 20), font=self.big)
        d.text((16 * s, 38 * s), f"t = {t:5.2f} s", fill=(50, 50, 50), font=self.small)
        if self.fell_at is not None and t >= self.fell_at - 1e-9:  # from the moment |θ| passes π/2
            text = f"FALLEN at {self.fell_at:.2f} s"
            x0 = w - d.textlength(text, self.big) - 28 * s
            d.rounded_rectangle([x0, 8 * s, w - 8 * s, 44 * s], 6 * s, fill=(200, 30, 30, 230))
            d.text((x0 + 10 * s, 14 * s), text, fill=(255, 255, 255), font=self.big)
        d.rectangle([0, self.strip_top, w, h], fill=(255, 255, 255, 200))
        values = ([u[0]], [u[1]], list(q[list(CART_OUTPUTS)]))
        for row, ((name, unit), value) in enumerate(zip(self.ROWS, values)):
            scale = p.u_max if unit == "N" else p.x_max
            x0, top, x1, bottom = self.gauge(row)
            mid, half, y = (x0 + x1) / 2, (x1 - x0) / 2, top - 2 * s
            d.text((10 * s, y), f"{name} ±{scale:g} {unit}", fill=(30, 30, 30), font=self.small)
            saturated = any(abs(v) >= scale - 1e-9 for v in value)
            d.rectangle([x0, top, x1, bottom], outline=(200, 30, 30) if saturated else (110, 110, 110),
                        width=max(1, round(s)))
            d.line([mid, y, mid, y + 18 * s], fill=(110, 110, 110), width=max(1, round(s)))
            if unit == "N":
                end = mid + np.clip(value[0] / scale, -1, 1) * half
                d.rectangle([min(mid, end), y + 4 * s, max(mid, end), y + 14 * s], fill=self.colours[row + 1])
                text = f"{value[0]:+6.2f} N"
            else:
                for j, v in zip((1, 2), value):  # cart 1 in the upper half, cart 2 in the lower
                    c = mid + np.clip(v / scale, -1, 1) * half
                    d.rectangle([c - 3 * s, y + (9 * j - 9) * s, c + 3 * s, y + (9 * j) * s], fill=self.colours[j])
                text = f"{value[0]:+.2f} {value[1]:+.2f} m"
            d.text((x1 + 8 * s, y), text, fill=(30, 30, 30), font=self.small)
        return np.asarray(image)


def _replay(tr: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Times and positions q at every physics step of the run, re-simulated from x(0) with the recorded u and
    the run's disturbance, stretch by stretch as `pdip_mj.tasks.Physics.advance` steps it."""
    physics = Physics.from_params(tr.params)
    physics.set_state_vector(tr.x[0])
    model, data = physics.model.ptr, physics.data.ptr
    qpos, dofs = physics.indices()
    substeps, profile = control_substeps(tr.Ts), tr.run.disturbance
    q = [data.qpos[qpos].copy()]
    for k, u in enumerate(tr.u):
        data.ctrl[:] = u
        stretches = [(substeps, None)] if profile is None else profile.stretches(data.time, model.opt.timestep,
                                                                                 substeps)
        for count, force in stretches:
            if force is not None:
                data.qfrc_applied[dofs] = force
            for _ in range(count):
                mujoco.mj_step(model, data)
                q.append(data.qpos[qpos].copy())
        if not np.allclose(physics.state(), tr.x[k + 1], rtol=0, atol=1e-9):
            raise InputError(f"the trajectory does not replay at t = {tr.t[k + 1]:.2f} s: it must come from "
                             "pdip_mj.simulate, unmodified")
    return np.arange(len(q)) * model.opt.timestep, np.array(q).reshape(-1, len(OUTPUTS))
