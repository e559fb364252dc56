"""Gymnasium: check_env without an action-space warning, and a recorded episode lasts the episode."""

import warnings

import imageio_ffmpeg
import numpy as np
import pytest

import pdip_mj  # before shimmy imports dm_control: pdip_mj chooses the headless GL backend

gymnasium = pytest.importorskip("gymnasium")
pytest.importorskip("shimmy")


def test_make_by_id_imports_and_registers():
    env = gymnasium.make("pdip_mj.gym:pdip_mj/Balance-v0", task_kwargs={"time_limit": 1.0})
    assert env.action_space.low.tolist() == [-1.0, -1.0] and env.action_space.high.tolist() == [1.0, 1.0]
    obs, _ = env.reset(seed=0)
    obs, reward, terminated, truncated, _ = env.step(np.array([1.0, -1.0]))
    assert np.isfinite(reward) and not terminated
    assert env.unwrapped.metadata["render_fps"] == pytest.approx(20.0)
    raw = gymnasium.make("pdip_mj.gym:pdip_mj/Balance-v0", actions="newtons")
    assert raw.action_space.high.tolist() == [5.0, 5.0]


def test_normalized_actions_are_scaled_to_newtons():
    """Action [1, −0.5] moves the plant as the dm_control environment's [5, −2.5] N does, bit for bit."""
    env = gymnasium.make("pdip_mj.gym:pdip_mj/Balance-v0", task_kwargs={"initial_state": np.zeros(8)})
    env.reset(seed=0)
    dm = pdip_mj.load(task_kwargs={"initial_state": np.zeros(8)})
    dm.reset()
    for _ in range(5):
        observation, *_ = env.step(np.array([1.0, -0.5]))
        expected = dm.step(np.array([5.0, -2.5])).observation
        np.testing.assert_array_equal(observation["position"], expected["position"])
        np.testing.assert_array_equal(observation["velocity"], expected["velocity"])
    assert observation["position"][0] > 0 > observation["position"][2]  # cart 1 pushed +x, cart 2 −x


def test_check_env_passes_with_no_action_space_warning():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("pdip_mj.gym:pdip_mj/Balance-v0", task_kwargs={"time_limit": 1.0}).unwrapped
    env = gymnasium.wrappers.RescaleAction(env, -1.0, 1.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    about_actions = [str(w.message) for w in caught if "action space" in str(w.message).lower()]
    assert about_actions == []  # before: "For Box action spaces, we recommend using a symmetric and normalized space"


def test_a_recorded_episode_lasts_as_long_as_the_episode(tmp_path):
    """2 s episode, 40 control steps: the video is 2 s at 20 fps (shimmy's 50 fps would make it 0.8 s)."""
    from gymnasium.wrappers import RecordVideo

    env = gymnasium.make("pdip_mj.gym:pdip_mj/Balance-v0", render_mode="rgb_array", width=160, height=120,
                         task_kwargs={"time_limit": 2.0, "initial_state": [0.04, -0.1, 0.04, -0.15, 0, 0, 0, 0]})
    env = RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda episode: True, disable_logger=True)
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(2))
        steps, done = steps + 1, terminated or truncated
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    meta = next(imageio_ffmpeg.read_frames(str(video)))
    assert steps == 40 and meta["fps"] == pytest.approx(20.0)
    assert meta["duration"] == pytest.approx(2.0, abs=0.1)
