"""Headless video: MP4 container facts, the time base, what the frames show, the overlay, failure paths.

Pixels are checked by colour class, not by hash: EGL output may differ by a bit per pixel between machines.
"""

import dataclasses
import os
import subprocess
import sys

import imageio_ffmpeg
import numpy as np
import pytest

import pdip_mj
from pdip_mj import Disturbance, Params, controllers, paper, plots, render, scenarios, simulate
from pdip_mj.cli import main
from pdip_mj.params import CONTROL_TIMESTEP

SCENE = np.s_[70:390]  # frame rows between the title box and the gauge strip at 640x480


@pytest.fixture(scope="module")
def run():
    """2 s of OfMPC from the hard start x̿: the pendulums swing and the carts move."""
    return simulate(controllers.make("ofmpc"), initial_state=paper.X_BARBAR, duration=2.0)


@pytest.fixture(scope="module")
def video(run, tmp_path_factory):
    path = tmp_path_factory.mktemp("video") / "run.mp4"
    render.write_video(run, path, poster=1.0, progress=False)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    frames = np.array([np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader])
    return path, meta, frames


def _colour_class(image, name):
    """Boolean mask of the pixels of one colour family (shading changes brightness, not the family)."""
    r, g, b = (image[..., i].astype(int) for i in range(3))
    return {"blue": (b > r + 60) & (b > g + 20),
            "orange": (r > 150) & (r > g + 40) & (g > b + 15),
            "green": (g > r + 40) & (g > b + 15)}[name]


def test_two_second_video_has_the_frames_size_and_rate_asked_for(video):
    path, meta, frames = video
    assert meta["size"] == (640, 480) and meta["fps"] == pytest.approx(30.0)
    assert abs(len(frames) - 60) <= 1
    assert meta["duration"] == pytest.approx(2.0, abs=1 / 30 + 1e-6)
    assert path.with_suffix(".png").exists() and not any(path.parent.glob(".*partial*"))


def test_frames_show_both_carts_pendulums_and_the_spring(video):
    _, _, frames = video
    for frame in frames[[0, len(frames) // 2, -1]]:
        scene = frame[SCENE]
        assert 60 < scene.mean() < 245, "a blank or black frame"
        # cart 1 + pendulum 1 are blue, cart 2 + pendulum 2 orange/yellow, the spring green
        assert _colour_class(scene, "blue").sum() > 2000
        assert _colour_class(scene, "orange").sum() > 2000
        assert _colour_class(scene, "green").sum() > 50


def test_frames_change_as_the_pendulums_swing(video):
    _, _, frames = video
    blue_x = [np.nonzero(_colour_class(f[SCENE], "blue"))[1].mean() for f in frames]
    assert np.abs(frames[-1][SCENE].astype(int) - frames[0][SCENE]).mean() > 2
    assert np.ptp(blue_x) > 5, "cart 1 and pendulum 1 never moved in the picture"


def test_frame_times_are_the_video_clock_and_replay_the_physics(run):
    t, q = render.frame_positions(run, fps=30)
    assert len(t) == 60 and t[1] == pytest.approx(1 / 30)
    # where a frame falls on a control step, it shows exactly the recorded state
    for i in (0, 3, 30, 57):
        k = int(round(t[i] / CONTROL_TIMESTEP))
        np.testing.assert_allclose(q[i], run.x[k, :4], atol=1e-9)
    # between control steps it shows the motion in between, not a held sample
    k = 0  # t = 1/30 lies in (t_0, t_1)
    assert np.all(np.abs(q[1] - run.x[k, :4]) > 1e-6) and np.all(np.abs(q[1] - run.x[k + 1, :4]) > 1e-6)
    lo, hi = np.minimum(run.x[0, :4], run.x[1, :4]), np.maximum(run.x[0, :4], run.x[1, :4])
    assert np.all((q[1] > lo - 1e-3) & (q[1] < hi + 1e-3))


def test_replay_reproduces_a_disturbed_heavier_plant():
    tr = simulate(controllers.make("lqr"), initial_state=paper.X_BAR, duration=1.0,
                  params=Params().scaled_masses(1.2), disturbance=Disturbance((0.5, 0, 0, 0), "step", start=0.3))
    t, q = render.frame_positions(tr, fps=20)  # 20 fps: every frame is a control step
    np.testing.assert_allclose(q, tr.x[:-1, :4], atol=1e-9)


@pytest.mark.parametrize("name", list(scenarios.SCENARIOS))
def test_every_scenario_replays_for_its_video(name):
    """The video's replay steps the run's disturbance as simulate did (one schedule): every scenario replays,
    its frames at the recorded states (2.5 s of each, so the gust at 1-2 s is inside)."""
    tr = simulate(scenarios.get(name).replace(duration=2.5))
    t, q = render.frame_positions(tr, fps=20)
    np.testing.assert_allclose(q, tr.x[:len(t), :4], rtol=0, atol=1e-9)


@pytest.mark.parametrize("kind", ["constant", "step", "gust"])
def test_every_disturbance_kind_renders_a_video(kind, tmp_path):
    """Pushes and gusts starting off the control grid (and off the 10 ms gust stretches) make a video."""
    push = Disturbance((0.8, 0.01, -0.5, 0.0), kind, start=0.3337, duration=0.4111)
    tr = simulate(controllers.make("ofmpc"), paper.X_BAR, 1.0, disturbance=push)
    assert np.abs(tr.x - simulate(controllers.make("ofmpc"), paper.X_BAR, 1.0).x).max() > 1e-4  # it pushed
    path = render.write_video(tr, tmp_path / f"{kind}.mp4", fps=10, size=(160, 120), progress=False)
    reader = imageio_ffmpeg.read_frames(str(path))
    assert next(reader)["size"] == (160, 120) and sum(1 for _ in reader) == 10


def test_a_trajectory_that_does_not_replay_is_refused(run):
    tampered = dataclasses.replace(run, u=run.u + 0.1)
    with pytest.raises(ValueError, match="does not replay"):
        render.frame_positions(tampered)


def test_overlay_shows_name_time_inputs_and_carts(run):
    size = (640, 480)
    overlay = render.Overlay(size, run)
    k = 4  # a step where u1 is neither 0 nor saturated
    u1 = run.u[k, 0]
    assert 0.5 < abs(u1) < run.params.u_max - 0.5
    drawn = overlay.draw(np.zeros((480, 640, 3), np.uint8), k * CONTROL_TIMESTEP, run.x[k, :4])
    assert drawn[10:60, 10:140].mean() > 150, "no title box"
    assert drawn[int(overlay.strip_top) + 1:, :].mean() > 150, "no gauge strip"
    # the u1 bar runs from the gauge centre to u1 / u_max of the half-width, in cart 1's colour
    x0, top, x1, bottom = overlay.gauge(0)
    row = drawn[int((top + bottom) / 2)]
    blue = np.nonzero(_colour_class(row[None], "blue")[0])[0]
    expected = abs(u1) / run.params.u_max * (x1 - x0) / 2
    assert abs((blue.max() - blue.min()) - expected) <= 3
    assert (blue.mean() > (x0 + x1) / 2) == (u1 > 0)


def test_side_by_side_comparison(run, tmp_path):
    """The longer run sets the length; the shorter panel holds its last frame."""
    lqr = simulate(controllers.make("lqr"), initial_state=paper.X_BARBAR, duration=0.5)
    path = render.write_video([run, lqr], tmp_path / "both.mp4", size=(320, 240), progress=False)
    meta = next(imageio_ffmpeg.read_frames(str(path)))
    assert meta["size"] == (640, 240)
    assert meta["duration"] == pytest.approx(2.0, abs=1 / 30 + 1e-6)
    images = render.frames([run, lqr], size=(320, 240))
    assert images.shape == (60, 240, 640, 3) and images.dtype == np.uint8
    left, right = images[:, :, :320], images[:, :, 320:]
    np.testing.assert_array_equal(right[15], right[-1])  # held from t = 0.5 s on
    assert np.abs(left[15].astype(int) - left[-1]).mean() > 1  # the longer run still moves
    assert np.abs(right[0].astype(int) - right[14]).mean() > 1


def test_plots_return_figures_and_save_when_given_a_path(run, tmp_path):
    from matplotlib.figure import Figure

    figure = plots.plot_outputs(run)
    assert isinstance(figure, Figure) and len(figure.axes) == 4 and not list(tmp_path.iterdir())
    plots.plot_controls([run, run], tmp_path / "c.png")
    assert (tmp_path / "c.png").stat().st_size > 0


@pytest.mark.parametrize("kwargs, match", [
    ({"path": "run.avi"}, "must end in .mp4"),
    ({"size": (641, 480)}, "even integers"),
    ({"fps": 0}, "fps"),
    ({"camera": "top"}, "camera"),
    ({"quality": "best"}, "quality"),
])
def test_bad_video_settings_are_refused(run, tmp_path, kwargs, match):
    args = {"path": "run.mp4", **kwargs}
    args["path"] = tmp_path / args["path"]
    with pytest.raises(pdip_mj.InputError, match=match):
        render.write_video(run, **args)


def test_unwritable_video_path_is_reported_before_simulating(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", "--duration", "0.5", "--out", str(out), "--video", str(blocker / "v.mp4"), "--quiet"])
    assert exit_info.value.code == 2
    assert "cannot write to output folder" in capsys.readouterr().err
    assert not (out / "trajectory.csv").exists()


def test_without_any_gl_the_results_are_still_written(tmp_path):
    """EGL with no vendor library (what a missing libgl1-mesa-dri looks like): exit 3, clear message, results."""
    env = {**os.environ, "MUJOCO_GL": "egl", "__EGL_VENDOR_LIBRARY_FILENAMES": str(tmp_path / "none.json")}
    video = tmp_path / "v.mp4"
    result = subprocess.run([sys.executable, "-m", "pdip_mj", "simulate", "--duration", "0.5", "--quiet",
                             "--out", str(tmp_path), "--video", str(video)], capture_output=True, text=True, env=env)
    assert result.returncode == 3, result.stderr
    for needle in ("MUJOCO_GL=egl", "libegl1", "libgl1-mesa-dri", "libosmesa6"):
        assert needle in result.stderr
    assert "Traceback" not in result.stderr
    assert (tmp_path / "trajectory.csv").exists() and (tmp_path / "summary.json").exists()
    assert not video.exists()


def test_broken_egl_falls_back_to_osmesa(tmp_path):
    """MUJOCO_GL unset and EGL without a vendor library: OSMesa renders instead (needs libosmesa6)."""
    import ctypes.util

    if ctypes.util.find_library("OSMesa") is None:
        if os.environ.get("PDIP_REQUIRE_OSMESA"):
            pytest.fail("libosmesa6 is not installed, and .ci/run requires it")
        pytest.skip("libosmesa6 not installed (apt-get install libosmesa6); CI installs it and runs this")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    env["__EGL_VENDOR_LIBRARY_FILENAMES"] = str(tmp_path / "none.json")
    video = tmp_path / "v.mp4"
    code = ("import os, pdip_mj; from pdip_mj import controllers, render; print(os.environ['MUJOCO_GL']); "
            f"render.write_video(pdip_mj.simulate(controllers.make('lqr'), duration=0.2), {str(video)!r}, "
            "size=(64, 48), progress=False)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["osmesa"]
    reader = imageio_ffmpeg.read_frames(str(video))
    meta = next(reader)
    frames = [np.frombuffer(f, np.uint8) for f in reader]
    assert meta["size"] == (64, 48) and len(frames) == 6 and frames[-1].mean() > 30


def test_a_run_shorter_than_one_frame_is_refused(run, tmp_path):
    with pytest.raises(ValueError, match="shorter than one frame"):
        render.write_video(run, tmp_path / "v.mp4", fps=0.2)


def test_a_fallen_run_says_so_in_the_summary_and_the_overlay():
    fallen = simulate(controllers.make("lqr"), initial_state=[0.0, 1.2, 0.0, -1.2, 0, 0, 0, 0], duration=2.0)
    summary = fallen.summary()
    assert summary["fell"] and 0 < summary["fell_at_s"] < 1.0
    held = simulate(controllers.make("lqr"), initial_state=paper.X_BAR, duration=1.0).summary()
    assert held["fell"] is False and held["fell_at_s"] is None
    overlay = render.Overlay((640, 480), fallen)
    blank = np.full((480, 640, 3), 128, np.uint8)

    def red_top_right(t):
        corner = overlay.draw(blank, t, fallen.x[int(round(t / CONTROL_TIMESTEP)), :4])[8:44, 400:632].astype(int)
        return int(np.sum((corner[..., 0] > 180) & (corner[..., 1] < 60)))

    assert red_top_right(0.0) == 0 and red_top_right(summary["fell_at_s"]) > 500


def test_the_plot_legend_sits_above_the_panels(run):
    lqr = simulate(controllers.make("lqr"), initial_state=paper.X_BARBAR, duration=2.0)
    figure = plots.plot_outputs([run, lqr])
    assert len(figure.legends) == 1 and all(ax.get_legend() is None for ax in figure.axes)
    assert [t.get_text() for t in figure.legends[0].get_texts()] == ["OfMPC", "LQR"]


def _centroid_travel(images, colour):
    xs = [np.nonzero(_colour_class(f[SCENE], colour))[1].mean() for f in images]
    return float(np.ptp(xs))


def test_the_default_camera_shows_the_carts_travel():
    """Both carts driven 0.5 m along +x: on screen they move with the default ``follow`` camera, which lags
    the centre of mass, far more than with ``track``, which moves with it."""
    push = simulate(lambda ts: np.array([3.0, 3.0]) if ts.observation["position"][0] < 0.5 else np.zeros(2),
                    initial_state=np.zeros(8), duration=1.5)
    assert push.x[:, 0].max() > 0.45
    follow = _centroid_travel(render.frames(push, size=(320, 240), camera="follow"), "blue")
    track = _centroid_travel(render.frames(push, size=(320, 240), camera="track"), "blue")
    assert render.DEFAULT_CAMERA == "follow" and follow > 20 and follow > 3 * track, (follow, track)


def test_the_fixed_camera_frames_both_rails_end_to_end():
    """Carts at ±0.99 m: both whole, and all four red rail stops, above the gauge strip."""
    ends = simulate(lambda ts: np.zeros(2), initial_state=[0.99, 0, -0.99, 0, 0, 0, 0, 0], duration=0.2)
    image = render.frames(ends, camera="fixed")[0]
    scene = image[:int(render.Overlay((640, 480), ends).strip_top)]
    assert _colour_class(scene, "blue").sum() > 300 and _colour_class(scene, "orange").sum() > 300
    r, g, b = (scene[..., i].astype(int) for i in range(3))
    stops = (r > 150) & (g < 70) & (b < 70)
    left, right = stops[:, :320].sum(), stops[:, 320:].sum()
    assert left > 50 and right > 50, (left, right)


def test_show_gives_a_notebook_video(run):
    html = render.show(run, size=(160, 120), return_html=True)
    assert "<video" in html and "base64" in html


def test_a_fallen_run_is_drawn_to_its_fall_and_does_not_flatten_the_others():
    """OfMPC falls from opposite offsets of 3 cm (ERRATA 15) and its pendulum spins on; the NMPC holds.  The
    fallen run's angles stop at the fall, and the angle panels' range is the held run's."""
    x0 = [0.03, 0, -0.03, 0]
    fallen = simulate(controllers.make("ofmpc"), x0, 6.0)
    held = simulate(controllers.make("nmpc"), x0, 6.0)
    assert fallen.fell_at is not None and held.fell_at is None and np.abs(fallen.y[:, 1]).max() > 3
    figure = plots.plot_outputs([fallen, held])
    theta1 = figure.axes[1]
    ends = sorted(line.get_xdata()[-1] for line in theta1.lines if len(line.get_xdata()) > 1)
    assert ends == pytest.approx([fallen.fell_at, held.t[-1]])
    low, high = theta1.get_ylim()
    assert high - low < 1.0 and high >= np.abs(held.y[:, 1]).max()  # held: |θ1| < 0.3 rad; fallen: > 3 rad
    assert any("fell" in text.get_text() for text in theta1.texts)


def test_the_estimation_plot_has_a_column_per_observer_run(tmp_path):
    runs = [simulate(controllers.make(name, observer="kalman"), paper.X_BAR, 1.0, noise_snr_db=35)
            for name in ("ofmpc", "lqr")]
    figure = plots.plot_estimation_error(runs + [simulate(controllers.make("lqr"), paper.X_BAR, 1.0)])
    titles = [ax.get_title() for ax in figure.axes if ax.get_title()]
    assert titles == ["OfMPC + Kalman", "LQR + Kalman"]  # the full-state run has no estimation error
    assert all(len(ax.get_legend().get_texts()) <= 4 for ax in figure.axes)
