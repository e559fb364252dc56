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

import json
import os
import pathlib
from collections.abc import Iterable, Sequence
from typing import Any

import mujoco
import numpy as np
from PIL import Image
from PIL.PngImagePlugin import PngInfo

from pdip_mj import headless_gl
from pdip_mj.errors import InputError, real
from pdip_mj.output_folders import check_writable_dir, writable_dir
from pdip_mj.overlay import Overlay
from pdip_mj.params import OUTPUTS, control_substeps
from pdip_mj.progress import progress_bar
from pdip_mj.rig import Actuator, force_noise_rng
from pdip_mj.scene import (
    DEFAULT_CAMERA,
    DEFAULT_FPS,
    DEFAULT_QUALITY,
    DEFAULT_SIZE,
    FOLLOW,
    FOLLOW_SWING,
    QUALITY,
    VIDEO_CAMERAS,
    Follow,
    Quality,
    SceneRenderer,
    follow_for,
)
from pdip_mj.tasks import Physics
from pdip_mj.trajectory import Trajectory

__all__ = ["DEFAULT_CAMERA", "DEFAULT_FPS", "DEFAULT_QUALITY", "DEFAULT_SIZE", "FOLLOW", "FOLLOW_SWING",
           "MAX_POSTER_FRAMES", "POSTER_KEY", "QUALITY", "VIDEO_CAMERAS", "Follow", "Overlay", "Quality",
           "SceneRenderer", "check_settings", "check_video_args", "follow_for", "frame_positions", "frame_times",
           "frames", "poster_metadata", "show", "write_video"]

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
    times = _poster_times(poster)
    if len(times) > MAX_POSTER_FRAMES:
        raise InputError(f"a poster is at most {MAX_POSTER_FRAMES} frames (a strip), got {len(times)} times")
    for t in times:
        real("poster", t, low=0.0, high=duration, unit="s (a time within the run)")
    check_writable_dir(path.parent)
    if path.is_dir() or (path.exists() and not os.access(path, os.W_OK)):
        raise InputError(f"cannot write video {str(path)!r}")
    return path


#: The most frames a poster strip holds.
MAX_POSTER_FRAMES = 20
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


def _replay(tr: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Times and positions q at every physics step of the run, re-simulated from x(0) with the recorded u, the
    run's disturbance and its rig's actuator (its force noise from the run's seed, as the task draws it),
    stretch by stretch as `pdip_mj.tasks.Physics.advance` steps it."""
    physics = Physics.from_params(tr.params)
    physics.set_state_vector(tr.x[0])
    model, data = physics.model.ptr, physics.data.ptr
    qpos, dofs = physics.indices()
    substeps, profile, effects = control_substeps(tr.Ts), tr.run.disturbance, tr.run.effects
    actuator = (Actuator(effects, tr.params.u_max, force_noise_rng(tr.run.seed)) if effects.actuated else None)
    q = [data.qpos[qpos].copy()]
    for k, u in enumerate(tr.u):
        if actuator is None:
            data.ctrl[:] = u
        else:
            actuator.command(u)
        stretches = [(substeps, None)] if profile is None else profile.stretches(data.time, model.opt.timestep,
                                                                                 substeps)
        for count, force in stretches:
            if force is not None:
                data.qfrc_applied[dofs] = force
            for _ in range(count):
                if actuator is None:
                    mujoco.mj_step(model, data)
                else:
                    actuator.run(model, data, 1)
                q.append(data.qpos[qpos].copy())
        if not np.allclose(physics.state(), tr.x[k + 1], rtol=0, atol=1e-9):
            raise InputError(f"the trajectory does not replay at t = {tr.t[k + 1]:.2f} s: it must come from "
                             "pdip_mj.simulate, unmodified")
    return np.arange(len(q)) * model.opt.timestep, np.array(q).reshape(-1, len(OUTPUTS))
