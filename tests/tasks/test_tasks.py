"""The dm_control task, in the spirit of dm_control's suite_test.py, and its bad-input errors."""

import mujoco
import numpy as np
import pytest
from absl.testing import absltest
from dm_control.rl import control
from dm_control.utils import containers
from dm_env import test_utils

import pdip_mj
from pdip_mj import Params, controllers, paper
from pdip_mj.params import CONTROL_TIMESTEP, control_substeps
from tests.stepping import step_by_hand


def _rollout(env, actions):
    steps = [env.reset()]
    for a in actions:
        steps.append(env.step(a))
    return steps


@pytest.fixture
def env():
    return pdip_mj.load(task_kwargs={"random": 7})


def test_task_registered_like_the_suite():
    assert "balance" in pdip_mj.SUITE
    # tagged for what they are: dm_control's "benchmarking" tasks take actions in [-1, 1], these newtons
    assert list(pdip_mj.SUITE.tagged("paper")) == ["balance"] and "benchmarking" not in pdip_mj.SUITE.tags()
    assert isinstance(pdip_mj.load(), control.Environment)


def test_observations_match_spec_and_are_finite(env):
    spec = env.observation_spec()
    assert set(spec) == {"position", "velocity", "measured"}
    rng = np.random.default_rng(0)
    for ts in _rollout(env, rng.uniform(-5, 5, (30, 2))):
        for name, value in ts.observation.items():
            assert value.dtype == np.float64 and value.shape == spec[name].shape == (4,)
            assert np.all(np.isfinite(value))
        if not ts.first():
            assert 0.0 <= ts.reward <= 1.0


def test_action_spec(env):
    spec = env.action_spec()
    assert spec.shape == (2,)
    np.testing.assert_array_equal(spec.minimum, [-5, -5])
    np.testing.assert_array_equal(spec.maximum, [5, 5])
    assert pdip_mj.load(task_kwargs={"params": Params(u_max=3.0)}).action_spec().maximum.tolist() == [3, 3]


def test_same_seed_same_trajectory():
    actions = np.random.default_rng(1).uniform(-5, 5, (20, 2))
    a = _rollout(pdip_mj.load(task_kwargs={"random": 42}), actions)
    b = _rollout(pdip_mj.load(task_kwargs={"random": 42}), actions)
    c = _rollout(pdip_mj.load(task_kwargs={"random": 43}), actions)
    for sa, sb in zip(a, b):
        np.testing.assert_array_equal(sa.observation["position"], sb.observation["position"])
        np.testing.assert_array_equal(sa.observation["velocity"], sb.observation["velocity"])
    assert not np.array_equal(a[0].observation["position"], c[0].observation["position"])


def test_one_control_step_is_ts_over_2_5_ms_rk4_physics_steps():
    """env.step(u) holds u over exactly T_s / 2.5 ms MuJoCo steps (20 at T_s = 0.05 s): the same state, bit for
    bit."""
    x0 = paper.X_BARBAR + np.array([0, 0, 0, 0, 0.1, -0.2, 0.3, 0.05])
    env = pdip_mj.load(task_kwargs={"initial_state": x0})
    env.reset()
    model = pdip_mj.build_model()
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = x0[:4], x0[4:]
    u = np.array([2.0, -1.0])
    for _ in range(3):
        env.step(u)
        data.ctrl[:] = u
        mujoco.mj_step(model, data, control_substeps(CONTROL_TIMESTEP))
        np.testing.assert_array_equal(env.physics.state(), np.r_[data.qpos, data.qvel])
    assert env.physics.data.time == pytest.approx(3 * CONTROL_TIMESTEP, abs=1e-12)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4


def test_episode_length(env):
    steps = _rollout(env, np.zeros((int(round(10 / CONTROL_TIMESTEP)), 2)))
    assert steps[-1].last() and env.physics.data.time == pytest.approx(10.0)
    short = pdip_mj.load(environment_kwargs={"time_limit": 1.0})
    steps = _rollout(short, np.zeros((20, 2)))
    assert steps[-1].last() and short.physics.data.time == pytest.approx(1.0)


def test_initial_state_is_honoured():
    x0 = paper.X_BARBAR + np.array([0, 0, 0, 0, 0.1, -0.2, 0.3, 0.05])
    env = pdip_mj.load(task_kwargs={"initial_state": x0})
    ts = env.reset()
    np.testing.assert_array_equal(np.concatenate([ts.observation["position"], ts.observation["velocity"]]), x0)
    np.testing.assert_array_equal(env.physics.state(), x0)


def test_default_start_is_small_and_random():
    starts = np.array([pdip_mj.load(task_kwargs={"random": s}).reset().observation["position"] for s in range(5)])
    assert np.abs(starts).max() <= 0.05 and np.ptp(starts, axis=0).min() > 0


def test_plant_params_reach_the_physics():
    env = pdip_mj.load(task_kwargs={"params": Params(ks=40.0, M1=2.0)})
    assert env.physics.named.model.tendon_stiffness["spring"] == 40.0
    assert env.physics.named.model.body_mass["cart1"] == 2.0


def test_physics_accessors(env):
    env.reset()
    x = np.array([0.1, 0.2, -0.1, -0.1, 0, 0, 0, 0])
    env.physics.set_state_vector(x)
    np.testing.assert_array_equal(env.physics.cart_positions(), [0.1, -0.1])
    np.testing.assert_array_equal(env.physics.pole_angles(), [0.2, -0.1])
    p = Params()
    length = pdip_mj.lagrangian.spring_length(x[:4], p)
    assert env.physics.spring_length() == pytest.approx(length, rel=1e-12)
    assert env.physics.spring_tension() == pytest.approx(p.ks * (length - p.lo), rel=1e-12)


def test_reward_is_one_only_at_rest_upright():
    env = pdip_mj.load(task_kwargs={"initial_state": np.zeros(8)})
    env.reset()
    assert env.step(np.zeros(2)).reward == pytest.approx(1.0)
    env = pdip_mj.load(task_kwargs={"initial_state": [0.5, 0.8, -0.5, -0.8, 0, 0, 0, 0]})
    env.reset()
    assert env.step(np.zeros(2)).reward < 0.8


# Bad input: each gets a clear error.
@pytest.mark.parametrize("x0, message", [
    (np.zeros(7), "needs 8 numbers"),
    (np.zeros(9), "needs 8 numbers"),
    (["a"] * 8, "needs 8 numbers"),
    ([np.zeros(8).tolist()], r"needs 8 numbers .* got shape \(1, 8\)"),
    ([[0, 0], [0]], "needs 8 numbers"),
    ([0, np.nan, 0, 0, 0, 0, 0, 0], "must be finite"),
    ([0, 0, 0, 0, np.inf, 0, 0, 0], "must be finite"),
    ([1.2, 0, 0, 0, 0, 0, 0, 0], "outside the rails"),
    ([0, 0, -1.01, 0, 0, 0, 0, 0], "outside the rails"),
])
def test_bad_initial_state(x0, message):
    with pytest.raises(ValueError, match=message):
        pdip_mj.load(task_kwargs={"initial_state": x0})


@pytest.mark.parametrize("action, message", [
    (np.zeros(3), "shape"), (np.zeros((2, 1)), "shape"), ([np.nan, 0.0], "finite"), ([0.0, np.inf], "finite"),
])
def test_bad_action(env, action, message):
    env.reset()
    before = env.physics.state()
    with pytest.raises(ValueError, match=message):
        env.step(action)
    np.testing.assert_array_equal(env.physics.state(), before)  # nothing was simulated


def test_bad_params():
    with pytest.raises(ValueError, match="Params.m1 must be > 0"):
        pdip_mj.load(task_kwargs={"params": Params(m1=-0.1)})
    with pytest.raises(pdip_mj.InputError, match="must be a pdip_mj.Params"):
        pdip_mj.load(task_kwargs={"params": {"m1": 0.1}})


def test_unknown_task_lists_the_tasks():
    with pytest.raises(ValueError, match="unknown task 'walk'; tasks: balance, swingup, swingup_sparse"):
        pdip_mj.load("walk")


def test_unknown_task_kwargs_rejected():
    with pytest.raises(TypeError, match=r"unknown task_kwargs \['seed'\] for task 'balance'; known: \['time_limit'"):
        pdip_mj.load(task_kwargs={"seed": 1})


def test_task_kwargs_go_straight_to_the_factory(monkeypatch):
    """As dm_control's suite.load: a task registered with a keyword of its own takes it, with no list to edit."""
    seen = {}

    def windy(time_limit=1.0, gust=0.0, environment_kwargs=None):
        seen["gust"] = gust
        return pdip_mj.tasks.balance.balance(time_limit=time_limit, environment_kwargs=environment_kwargs)

    suite = containers.TaggedTasks()
    suite.add("paper")(pdip_mj.tasks.balance.balance)
    suite.add("extra")(windy)
    monkeypatch.setattr(pdip_mj.tasks.registry, "SUITE", suite)
    env = pdip_mj.load("windy", task_kwargs={"gust": 2.0}, environment_kwargs={"control_timestep": 0.025})
    assert seen == {"gust": 2.0} and env.control_timestep() == pytest.approx(0.025)


# Every registered task, checked as dm_control's suite_test.py checks the suite's.
TASKS = list(pdip_mj.SUITE)


def _dm_env_test(name: str, flat: bool):
    """dm_env's own conformance checks (specs, reset, step, discounts) for task ``name``, plain or flattened."""
    def make_object_under_test(self):
        return pdip_mj.load(name, task_kwargs={"random": 0, "time_limit": 1.0},
                            environment_kwargs={"flat_observation": flat})

    title = f"Test{name.title()}{'Flat' if flat else ''}IsADmEnv"
    return type(title, (test_utils.EnvironmentTestMixin, absltest.TestCase),
                {"make_object_under_test": make_object_under_test, "__doc__": _dm_env_test.__doc__})


for _name in TASKS:
    for _flat in (False, True):
        _case = _dm_env_test(_name, _flat)
        globals()[_case.__name__] = _case


@pytest.mark.parametrize("name", TASKS)
def test_every_task_same_seed_same_episode(name):
    actions = np.random.default_rng(1).uniform(-5, 5, (20, 2))
    kwargs = {"noise_std": 0.01, "time_limit": 1.0}
    a = _rollout(pdip_mj.load(name, task_kwargs={"random": 42, **kwargs}), actions)
    b = _rollout(pdip_mj.load(name, task_kwargs={"random": 42, **kwargs}), actions)
    c = _rollout(pdip_mj.load(name, task_kwargs={"random": 43, **kwargs}), actions)
    for sa, sb in zip(a, b):
        for key in sa.observation:
            np.testing.assert_array_equal(sa.observation[key], sb.observation[key])
        assert sa.reward == sb.reward
    assert not np.array_equal(a[0].observation["position"], c[0].observation["position"])


@pytest.mark.parametrize("name", TASKS)
@pytest.mark.parametrize("flat", [False, True])
def test_every_task_rewards_lie_in_0_1_and_observations_match_their_spec(name, flat):
    env = pdip_mj.load(name, task_kwargs={"random": 5}, environment_kwargs={"flat_observation": flat})
    spec = env.observation_spec()
    rewards = []
    for ts in _rollout(env, np.random.default_rng(2).uniform(-5, 5, (60, 2))):
        assert set(ts.observation) == set(spec)
        for key, value in ts.observation.items():
            assert value.shape == spec[key].shape and value.dtype == spec[key].dtype and np.isfinite(value).all()
        if not ts.first():
            rewards.append(ts.reward)
    assert 0.0 <= min(rewards) and max(rewards) < 1.0
    at_goal = pdip_mj.load(name, task_kwargs={"initial_state": np.zeros(8)})  # upright, centred, at rest
    at_goal.reset()
    assert at_goal.step(np.zeros(2)).reward == pytest.approx(1.0)  # the reward does vary: 1 only there


@pytest.mark.parametrize("name", TASKS)
def test_every_task_simulate_equals_stepping_the_environment(name):
    """pdip_mj.simulate of a run of the task is what env.step gives, bit for bit (noise and observer too)."""
    run = pdip_mj.Run("lqr", observer="kalman", task=name, duration=1.0, noise_std=0.002, seed=3)
    tr = pdip_mj.simulate(run)
    inputs, states = step_by_hand(pdip_mj.closed_loop.environment(run), run.make_controller())
    np.testing.assert_array_equal(tr.u, inputs)
    np.testing.assert_array_equal(tr.x, states)


def test_flat_observation_spec_matches_the_observation():
    env = pdip_mj.load(environment_kwargs={"flat_observation": True})
    (name, spec), = env.observation_spec().items()
    observation = env.reset().observation[name]
    assert spec.shape == observation.shape == (12,)


def test_time_limit_where_dm_control_users_put_it():
    """``suite.load`` takes time_limit in task_kwargs; environment_kwargs keeps working; both at once is refused."""
    for kwargs in ({"task_kwargs": {"time_limit": 0.5}}, {"environment_kwargs": {"time_limit": 0.5}}):
        env = pdip_mj.load(**kwargs)
        steps = _rollout(env, np.zeros((10, 2)))
        assert steps[-1].last() and env.physics.data.time == pytest.approx(0.5)
    with pytest.raises(pdip_mj.InputError, match="both"):
        pdip_mj.load(task_kwargs={"time_limit": 1}, environment_kwargs={"time_limit": 2})
    for bad in (np.nan, 0.0, -1.0, "10"):
        with pytest.raises(pdip_mj.InputError, match="time_limit"):
            pdip_mj.load(task_kwargs={"time_limit": bad})
    assert pdip_mj.load(task_kwargs={"time_limit": float("inf")}).reset().first()


def test_visualize_reward_is_refused_clearly():
    env = pdip_mj.load()
    with pytest.raises(pdip_mj.InputError, match="visualize_reward"):
        env.task.visualize_reward = True
    env.task.visualize_reward = False  # what dm_control's viewer sets by default
    assert env.task.visualize_reward is False


def test_observation_spec_inference_does_not_shift_the_noise():
    """dm_control infers the spec by calling get_observation: reading it must not draw new noise; each step
    draws anew."""
    a = pdip_mj.load(task_kwargs={"initial_state": paper.X_BARBAR, "noise_snr_db": 35, "random": 1})
    b = pdip_mj.load(task_kwargs={"initial_state": paper.X_BARBAR, "noise_snr_db": 35, "random": 1})
    ts = a.reset()
    first_noise = ts.observation["measured"] - ts.observation["position"]
    again = a.task.get_observation(a.physics)
    np.testing.assert_array_equal(again["measured"] - again["position"], first_noise)  # reading draws nothing
    b.reset()
    b.observation_spec()
    step_a, step_b = a.step(np.zeros(2)).observation, b.step(np.zeros(2)).observation
    np.testing.assert_array_equal(step_a["measured"], step_b["measured"])
    assert not np.array_equal(step_a["measured"] - step_a["position"], first_noise)  # a new draw per step


def test_a_swing_up_falls_only_after_a_catch_or_if_never_caught():
    """The swing-up's rule: hanging is no fall; a swing through the top is no catch; held 0.5 s within 0.3 rad
    it is caught, and leaving the upright region after that is a fall.  A run never caught fell at its end."""
    rule = pdip_mj.tasks.task_class("swingup").fall_rule()
    hanging, top, low = [0, np.pi, 0, np.pi], [0, 2 * np.pi + 0.1, 0, -0.05], [0, 2 * np.pi + 1.8, 0, 0]
    samples = [(0.0, hanging), (0.5, top), (0.55, low), (1.0, top), (1.3, top), (1.5, top), (1.6, low)]
    assert [rule(t, np.array(y, float)) for t, y in samples] == [False] * 6 + [True]
    hangs = pdip_mj.simulate(lambda ts: np.zeros(2), None, 2.0, task="swingup", seed=1)
    assert hangs.fell_at == 2.0 and not hangs.stabilised() and hangs.summary()["fell"]
    upright = pdip_mj.simulate(controllers.make("swingup"), [0.0, 2 * np.pi + 0.05, 0.0, -2 * np.pi], 3.0,
                               task="swingup")
    assert upright.fell_at is None and upright.settling_time() is not None  # a full turn is upright again
    assert np.abs(upright.goal_error[-1]).max() < 0.01 and np.abs(upright.y[-1, 1]) > 6


def test_the_swing_up_starts_hanging_as_cartpole_does():
    starts = np.array([pdip_mj.load("swingup", task_kwargs={"random": s}).reset().observation["position"]
                       for s in range(20)])
    assert np.abs(starts[:, [1, 3]] - np.pi).max() < 0.04 and np.abs(starts[:, [0, 2]]).max() < 0.04
    assert np.ptp(starts, axis=0).min() > 0  # 0.01 N(0, 1) on each
    env = pdip_mj.load("swingup_sparse", task_kwargs={"initial_state": [0.2, 0.05, 0.3, 0.0]})
    env.reset()
    assert env.step(np.zeros(2)).reward == 0.0  # cart 2 outside the sparse box |x| <= 0.25 m
