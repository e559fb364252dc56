"""Gymnasium: every task has an id, check_env passes whole (render modes included), vector environments step,
frames have their size, seeding repeats an episode, falls terminate and time limits truncate, and a recorded
episode lasts as long as the episode.  Each as a user calls it, through gymnasium.make."""

import subprocess
import sys
import warnings

import dm_env
import imageio_ffmpeg
import numpy as np
import pytest

import pdip_mj
from pdip_mj import controllers, render
from pdip_mj.tasks import FALL_ANGLE, SUITE

gymnasium = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

from pdip_mj.gym import ENV_ID, ENV_IDS, PdipEnv, env_id  # noqa: E402

IDS = {"balance": "pdip_mj/Balance-v0", "swingup": "pdip_mj/SwingUp-v0", "swingup_sparse": "pdip_mj/SwingUpSparse-v0"}
#: What check_env may still say: the observation space is unbounded (angles and velocities are), as for Gymnasium's
#: own MuJoCo environments, and, for the made environment, that it is wrapped.
EXPECTED = ("A Box observation space minimum value is -infinity", "A Box observation space maximum value is infinity",
            "is different from the unwrapped version")


def make(name="balance", **kwargs):
    return gymnasium.make(f"pdip_mj.gym:{IDS[name]}", **kwargs)


def test_every_registered_task_has_an_id():
    assert ENV_IDS == {name: env_id(name) for name in SUITE} and set(ENV_IDS) == set(SUITE)
    assert {name: ENV_IDS[name] for name in IDS} == IDS and ENV_ID == IDS["balance"]
    for name, id_ in ENV_IDS.items():
        assert gymnasium.spec(id_).kwargs == {"task": name} and gymnasium.spec(id_).entry_point == "pdip_mj.gym:PdipEnv"
        assert make(name).unwrapped.task_name == name


def test_the_prefix_registers_the_ids_in_a_fresh_interpreter():
    """Gymnasium 1.x loads no plug-ins: the ``pdip_mj.gym:`` prefix imports the module, which registers every id."""
    code = ("import gymnasium; env = gymnasium.make('pdip_mj.gym:pdip_mj/SwingUpSparse-v0'); "
            "print(sorted(i for i in gymnasium.registry if i.startswith('pdip_mj/')))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.split("\n")[0] == str(sorted(IDS.values()))


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
@pytest.mark.parametrize("name", list(IDS))
def test_check_env_passes_with_its_render_modes_and_no_action_space_warning(name, render_mode):
    """check_env renders every mode of metadata["render_modes"] (shimmy's multi_camera refused the
    camera), and the action space was ±5 N on env.unwrapped.  Now both pass, without skip_render_check."""
    env = make(name, render_mode=render_mode)
    assert env.unwrapped.metadata["render_modes"] == ["rgb_array"]
    for checked in (env.unwrapped, env):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(checked)
        messages = [str(w.message) for w in caught]
        assert not [m for m in messages if "action" in m.lower() or "render" in m.lower()], messages
        assert [m for m in messages if not any(e in m for e in EXPECTED)] == []
    env.close()


def test_spaces_and_actions_in_the_environment_itself():
    """[−1, 1] on env.unwrapped, scaled to newtons inside: action [1, −0.5] moves the plant as the dm_control
    environment's [5, −2.5] N does, bit for bit; beyond ±1 the force saturates at ±u_max."""
    x0 = {"initial_state": np.zeros(8)}
    env, dm = make(task_kwargs=x0), pdip_mj.load(task_kwargs=x0)
    space = env.unwrapped.action_space
    assert (space.low.tolist(), space.high.tolist(), space.dtype) == ([-1.0, -1.0], [1.0, 1.0], np.float32)
    assert env.observation_space.shape == (8,) and env.observation_space.dtype == np.float64
    assert make(actions="newtons").unwrapped.action_space.high.tolist() == [5.0, 5.0]
    env.reset(seed=0)
    dm.reset()
    for _ in range(5):
        observation, *_ = env.step(np.array([1.0, -0.5]))
        expected = dm.step(np.array([5.0, -2.5])).observation
        np.testing.assert_array_equal(observation, np.concatenate([expected["position"], expected["velocity"]]))
    assert observation[0] > 0 > observation[2]  # cart 1 pushed +x, cart 2 −x
    saturated = make(task_kwargs=x0)
    saturated.reset(seed=0)
    env.reset(seed=0)
    np.testing.assert_array_equal(saturated.step(np.array([3.0, -2.0]))[0], env.step(np.array([1.0, -1.0]))[0])
    with pytest.raises(pdip_mj.InputError, match="action"):
        env.step(np.zeros(3))


def test_the_observation_carries_the_tasks_sensor_noise_on_the_positions():
    quiet, noisy = make(), make(task_kwargs={"noise_std": 0.01})
    for env in (quiet, noisy):
        observation, info = env.reset(seed=1)
        np.testing.assert_array_equal(observation[4:], info["state"][4:])  # velocities exact
    np.testing.assert_array_equal(quiet.reset(seed=1)[0], quiet.reset(seed=1)[1]["state"])
    observation, _, _, _, info = noisy.step(np.zeros(2))
    noise = observation[:4] - info["state"][:4]
    assert 0.001 < np.abs(noise).max() < 0.05 and np.all(noise != 0)


def test_make_vec_sync_and_async_step_and_reset_alike():
    batches = {}
    for mode in ("sync", "async"):
        envs = gymnasium.make_vec(f"pdip_mj.gym:{ENV_ID}", num_envs=4, vectorization_mode=mode,
                                  task_kwargs={"time_limit": 1.0})
        observations, _ = envs.reset(seed=7)
        assert observations.shape == (4, 8) and len(np.unique(observations[:, 0])) == 4  # seeds 7, 8, 9, 10
        envs.action_space.seed(7)
        steps = [envs.step(envs.action_space.sample()) for _ in range(5)]
        assert steps[-1][0].shape == (4, 8) and steps[-1][1].shape == (4,)
        assert not any(s[2].any() or s[3].any() for s in steps)
        batches[mode] = (observations, np.array([s[0] for s in steps]), np.array([s[1] for s in steps]))
        envs.close()
    for sync, async_ in zip(batches["sync"], batches["async"]):
        np.testing.assert_array_equal(sync, async_)


@pytest.mark.parametrize("camera", render.VIDEO_CAMERAS)
def test_frames_have_the_stated_size_in_each_mode_and_camera(camera):
    env = make("swingup", render_mode="rgb_array", camera=camera, width=96, height=64)
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (64, 96, 3) and first.dtype == np.uint8 and first.std() > 10
    env.step(np.array([1.0, 1.0]))
    assert not np.array_equal(env.render(), first)  # the carts moved
    env.close()
    listed = make("swingup", render_mode="rgb_array_list", camera=camera, width=80, height=48)
    listed.reset(seed=0)
    for _ in range(3):
        listed.step(np.zeros(2))
    frames = listed.render()
    assert len(frames) == 4 and all(f.shape == (48, 80, 3) for f in frames)  # reset + 3 steps
    listed.close()
    listed.close()


def test_render_fps_follows_the_control_period():
    assert make().unwrapped.metadata["render_fps"] == pytest.approx(20.0)
    assert make(environment_kwargs={"control_timestep": 0.025}).unwrapped.metadata["render_fps"] == pytest.approx(40.0)
    assert PdipEnv.metadata["render_fps"] == pytest.approx(20.0)  # the class's is not changed by an instance


def _episode(env, seed, steps=20):
    observation, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    observations, rewards = [observation], []
    for _ in range(steps):
        observation, reward, *_ = env.step(env.action_space.sample())
        observations.append(observation)
        rewards.append(reward)
    return np.array(observations), np.array(rewards)


@pytest.mark.parametrize("name", ["balance", "swingup"])
def test_the_same_seed_repeats_the_episode_and_another_does_not(name):
    env = make(name, task_kwargs={"noise_std": 0.001})
    first, again, other = _episode(env, 3), _episode(env, 3), _episode(env, 4)
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first[0][0], other[0][0]) and not np.array_equal(first[1], other[1])
    start = pdip_mj.load(name, task_kwargs={"random": 3, "noise_std": 0.001}).reset().observation
    np.testing.assert_array_equal(first[0][0], np.concatenate([start["measured"], start["velocity"]]))


def test_a_fall_terminates_at_the_step_a_pendulum_passes_horizontal():
    env = make(task_kwargs={"initial_state": [0, 0.2, 0, 0, 0, 0, 0, 0]})
    _, info = env.reset(seed=0)
    angles = [np.abs(info["state"][[1, 3]]).max()]
    for _ in range(200):
        _, _, terminated, truncated, info = env.step(np.zeros(2))
        angles.append(np.abs(info["state"][[1, 3]]).max())
        if terminated or truncated:
            break
    assert (terminated, truncated, info["fallen"], info["off_rails"]) == (True, False, True, False)
    assert angles[-1] >= FALL_ANGLE > max(angles[:-1])


def test_a_cart_past_its_rail_end_terminates_the_swing_up():
    """Before the catch the swing-up does not fall, but a cart past x_max ends the episode."""
    env = make("swingup")
    env.reset(seed=0)
    for _ in range(200):
        _, _, terminated, truncated, info = env.step(np.array([1.0, 1.0]))
        if terminated or truncated:
            break
    assert (terminated, truncated, info["fallen"], info["off_rails"]) == (True, False, False, True)
    assert np.abs(info["state"][[0, 2]]).max() > 1.0


def test_an_episode_that_holds_truncates_at_the_time_limit():
    """The package's LQR (a dm_control policy) holds for the 2 s limit: 40 steps, the last truncated, none
    terminated, and the states are those of the dm_control task under the same controller and seed."""
    env = make(actions="newtons", task_kwargs={"time_limit": 2.0})
    lqr = controllers.make("lqr")
    observation, info = env.reset(seed=5)

    def split(o):
        return {"position": o[:4], "velocity": o[4:], "measured": o[:4]}

    time_step, states, ends = dm_env.restart(split(observation)), [info["state"]], []
    while not (ends and any(ends[-1])):
        observation, reward, terminated, truncated, info = env.step(lqr(time_step))
        time_step = dm_env.transition(reward, split(observation))
        states.append(info["state"])
        ends.append((terminated, truncated))
    assert len(ends) == 40 and ends[-1] == (False, True) and not any(t for t, _ in ends)
    dm, same = pdip_mj.load(task_kwargs={"time_limit": 2.0, "random": 5}), controllers.make("lqr")
    time_step = dm.reset()
    expected = [dm.physics.state()]
    while not time_step.last():
        time_step = dm.step(same(time_step))
        expected.append(dm.physics.state())
    np.testing.assert_array_equal(np.array(states), np.array(expected))
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(np.zeros(2))
    assert env.reset(seed=5)[0].shape == (8,)


@pytest.mark.parametrize("Ts", [0.05, 0.1])
def test_a_recorded_episode_lasts_as_long_as_the_episode(tmp_path, Ts):
    """A 2 s episode of 2 / T_s steps (zero force from upright at rest holds it, to the time limit): RecordVideo
    writes its reset frame and one per step at 1 / T_s fps."""
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = make(render_mode="rgb_array", width=96, height=64, environment_kwargs={"control_timestep": Ts},
               task_kwargs={"time_limit": 2.0, "initial_state": np.zeros(8)})  # at rest upright, held
    env = RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda episode: True, disable_logger=True)
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(2))
        steps, done = steps + 1, terminated or truncated
    assert (terminated, truncated) == (False, True)
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    reader = imageio_ffmpeg.read_frames(str(video))
    meta = next(reader)
    assert steps == round(2.0 / Ts) and meta["fps"] == pytest.approx(1.0 / Ts)
    assert sum(1 for _ in reader) == steps + 1
    assert meta["duration"] == pytest.approx((steps + 1) * Ts, abs=0.05)
