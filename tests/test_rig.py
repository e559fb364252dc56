"""The rig's effects on the plant (`pdip_mj.rig`): a delayed command acts exactly `input_delay` late, the lag reaches
63.2 % of a step one time constant after it arrives, the force noise has a stream of its own, the encoders round
the measurements, every effect zero is the ideal plant, and each effect is a checked field of `Run` that the CLI,
`load`, Gymnasium, the trajectory's files and the video all carry.  Why not MuJoCo's own delay is pinned too."""

import json
import math

import gymnasium
import mujoco
import numpy as np
import pytest

import pdip_mj
from pdip_mj import InputError, Run, paper, render
from pdip_mj.cli import main
from pdip_mj.params import PHYSICS_TIMESTEP
from pdip_mj.rig import RIGS

DT = PHYSICS_TIMESTEP
TYPICAL = {"input_delay": 0.01, "actuator_tau": 0.02, "force_noise_std": 0.05,
           "encoder_resolution": (1e-4, 2 * math.pi / 4096)}


def _plant(**effects):
    """The balance task's physics at rest, upright and centred, with ``effects``, as `pdip_mj.load` gives it."""
    env = pdip_mj.load("balance", task_kwargs={"initial_state": np.zeros(8), **effects})
    env.reset()
    return env.physics


@pytest.mark.parametrize("delay", [0.0, DT, 0.01, 0.0375, 0.05, 0.1, 0.2, 1.0])
@pytest.mark.parametrize("first", [40, 43])  # the step commanded on the control grid (t0 = 0.1 s) and off it
def test_a_force_step_starts_the_carts_acceleration_exactly_the_delay_late(delay, first):
    """1 N on cart 1 commanded at physics step ``first`` (0 N before): the cart is at rest through
    t0 + input_delay and moving one physics step later (the delay exact to one physics step)."""
    physics = _plant(input_delay=delay)
    physics.command(np.zeros(2))
    physics.advance(first)
    physics.command(np.array([1.0, 0.0]))
    still = round(delay / DT)
    physics.advance(still)
    at_arrival = float(physics.data.qvel[0])
    physics.advance(1)
    assert at_arrival == 0.0 and physics.data.qvel[0] > 1e-6, (at_arrival, physics.data.qvel[0])
    assert physics.data.time == pytest.approx((first + still + 1) * DT, abs=1e-12)


@pytest.mark.parametrize("tau, delay", [(DT, 0.0), (0.01, 0.0), (0.02, 0.0), (0.02, 0.01), (0.1, 0.0),
                                        (0.011, 0.0), (0.0333, 0.01)])
def test_the_lag_reaches_63_percent_one_time_constant_after_the_step_arrives(tau, delay):
    """A 1 N step through τ u̇_a = c_d − u_a, discretised exactly at the physics step: the force held over the
    step that starts τ after the step arrives is 1 − e⁻¹ = 63.21 % (± 1 %); for τ between
    two steps, between the forces of those two steps."""
    physics = _plant(input_delay=delay, actuator_tau=tau)
    physics.command(np.array([1.0, 0.0]))
    held = []
    for _ in range(round((delay + 2 * tau) / DT) + 2):
        physics.advance(1)
        held.append(float(physics.data.ctrl[0]))  # the force MuJoCo applied over that step
    arrival = round(delay / DT)
    j = (tau / DT)
    low, high = held[arrival + math.floor(j)], held[arrival + math.ceil(j)]
    target = 1 - math.exp(-1)
    if j == round(j):
        assert low == pytest.approx(target, abs=1e-12)
    else:
        assert low < target < high
    assert abs(np.interp(j, [math.floor(j), math.ceil(j)], [low, high]) - target) < 0.01
    assert held[arrival - 1] == 0.0 if arrival else True  # nothing before the step arrives


def test_the_force_noise_has_a_stream_of_its_own_and_its_size():
    """Adding force noise leaves the sensor noise of the seed as it was (to round-off: (y + n) − y), and the
    applied force differs from the command by σ."""
    run = Run("lqr", initial_state=tuple(paper.X_BAR), duration=100.0, noise_std=0.002, seed=7)
    quiet, noisy = pdip_mj.simulate(run), pdip_mj.simulate(run.replace(force_noise_std=0.05))
    sensor = [tr.measured - tr.x[:, :4] for tr in (quiet, noisy)]
    np.testing.assert_allclose(sensor[0], sensor[1], rtol=0, atol=1e-15)
    spread = np.std(noisy.u_applied - noisy.u)
    assert spread == pytest.approx(0.05, rel=0.05), spread  # 2000 steps × 2 carts
    again = pdip_mj.simulate(run.replace(force_noise_std=0.05))
    np.testing.assert_array_equal(again.x, noisy.x)  # the seed decides it: the same run is the same


def test_the_encoders_round_the_measured_positions():
    step_m, step_rad = 1e-4, 2 * math.pi / 4096
    tr = pdip_mj.simulate(Run("lqr", initial_state=tuple(paper.X_BAR), duration=2.0, noise_std=0.001,
                              encoder_resolution=(step_m, step_rad)))
    quanta = np.array([step_m, step_rad, step_m, step_rad])
    counts = tr.measured / quanta
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-9)
    assert np.abs(tr.measured - tr.x[:, :4]).max() < 0.001 * 6 + step_rad / 2  # the noise (6 σ) and half a step


def test_every_effect_zero_is_the_ideal_plant():
    """No actuator is made, the run and its summary read as without the effects, and the trajectory is the same
    bit for bit as the same run with the effects given as zero."""
    physics = _plant(input_delay=0.0, actuator_tau=0.0, force_noise_std=0.0, encoder_resolution=None)
    assert physics.actuator is None
    run = Run(initial_state=tuple(paper.X_BARBAR), duration=2.0, noise_snr_db=35.0)
    assert not set(run.to_dict()) & set(TYPICAL)  # the ideal run's record (and its folder's hash) as before
    explicit = run.replace(input_delay=0.0, actuator_tau=0.0, force_noise_std=0.0, encoder_resolution=None)
    assert explicit == run and hash(explicit) == hash(run)
    ideal, again = pdip_mj.simulate(run), pdip_mj.simulate(explicit)
    np.testing.assert_array_equal(ideal.x, again.x)
    np.testing.assert_array_equal(ideal.u, again.u)
    assert ideal.u_applied is None and np.array_equal(ideal.applied, ideal.u)
    assert ideal.summary()["rig"] == {"input_delay": 0.0, "actuator_tau": 0.0, "force_noise_std": 0.0,
                                      "encoder_resolution": None}


def test_the_typical_rig_is_a_run_its_files_and_its_video_carry(tmp_path):
    run = Run("lqr", initial_state=tuple(paper.X_BAR), duration=2.0, noise_snr_db=35.0, **TYPICAL)
    assert run == Run("lqr", initial_state=tuple(paper.X_BAR), duration=2.0, noise_snr_db=35.0,
                      **RIGS["typical"].__dict__)
    assert Run.from_json(run.to_json()) == run
    tr = pdip_mj.simulate(run)
    assert tr.u_applied.shape == tr.u.shape and 0 < np.abs(tr.u_applied - tr.u).max() < 5.0
    paths = tr.save(tmp_path / "run")
    summary = json.loads(paths["summary"].read_text())
    assert summary["rig"] == {**TYPICAL, "encoder_resolution": list(TYPICAL["encoder_resolution"])}
    assert summary["max_abs_u_applied_N"] == pytest.approx(np.abs(tr.u_applied).max())
    header = paths["trajectory"].read_text().splitlines()[0].split(",")
    assert header[-2:] == ["u1_applied", "u2_applied"]
    again = pdip_mj.closed_loop.rerun(summary)
    np.testing.assert_array_equal(again.x, tr.x)
    t, q = render.frame_positions(tr)  # the video replays the run with its actuator: checked against x
    assert len(t) == 60 and np.isfinite(q).all()


def test_the_gymnasium_env_takes_the_effects_and_its_seed_decides_the_force_noise():
    def episode(seed):
        env = gymnasium.make("pdip_mj.gym:pdip_mj/Balance-v0",
                             task_kwargs={**TYPICAL, "initial_state": tuple(paper.X_BAR)})
        env.reset(seed=seed)
        observations = [env.step(np.array([0.1, -0.1]))[0] for _ in range(20)]
        physics = env.unwrapped.dm_env.physics
        env.close()
        return np.array(observations), physics.actuator is not None

    first, actuated = episode(3)
    assert actuated
    np.testing.assert_array_equal(first, episode(3)[0])
    assert not np.array_equal(first, episode(4)[0])


@pytest.mark.parametrize("fields, match", [
    ({"input_delay": -0.01}, "input_delay must be >= 0"),
    ({"input_delay": float("nan")}, "input_delay must be finite"),
    ({"input_delay": float("inf")}, "input_delay must be finite"),
    ({"input_delay": 0.011}, r"whole number of 0.0025 s physics steps, got 0.011 \(the nearest: 0.01 s and 0.0125 s\)"),
    ({"input_delay": 1.5}, "input_delay must be <= 1 s"),
    ({"actuator_tau": -1.0}, "actuator_tau must be >= 0"),
    ({"force_noise_std": float("nan")}, "force_noise_std must be finite"),
    ({"encoder_resolution": (0.0, 0.001)}, "encoder_resolution must be > 0 m"),
    ({"encoder_resolution": (1e-4, -0.001)}, "encoder_resolution must be > 0 rad"),
    ({"encoder_resolution": 1e-4}, "encoder_resolution must be 2 steps"),
])
def test_bad_effects_are_one_input_error_naming_them(fields, match):
    with pytest.raises(InputError, match=match):
        Run(**fields)


@pytest.mark.parametrize("argv, match", [
    (["--input-delay", "0.011"], "the nearest: 0.01 s and 0.0125 s"),
    (["--input-delay", "-0.05"], "input_delay must be >= 0"),
    (["--encoder-resolution", "0,0.001"], "encoder_resolution must be > 0"),
    (["--encoder-resolution", "1e-4"], "--encoder-resolution takes 2 steps"),
    (["--rig", "bench"], "invalid choice: 'bench'"),
])
def test_bad_effects_on_the_command_line_are_one_line_and_no_folder(argv, match, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", "--duration", "0.5", "--quiet", "--out", str(tmp_path / "run"), *argv])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and err.count("\n") == 1 and match in err, err
    assert not (tmp_path / "run").exists()


def test_the_rig_flag_names_the_bundle_and_a_flag_replaces_one_of_its_values(tmp_path):
    out = tmp_path / "run"
    assert main(["simulate", "--controller", "lqr", "--duration", "0.5", "--quiet", "--rig", "typical",
                 "--input-delay", "0.02", "--out", str(out)]) == 0
    run = json.loads((out / "summary.json").read_text())["run"]
    assert {k: run[k] for k in TYPICAL} == {**TYPICAL, "input_delay": 0.02,
                                             "encoder_resolution": list(TYPICAL["encoder_resolution"])}


def test_mujocos_own_delay_acts_early_under_rk4():
    """Why the delay is applied in Python (`pdip_mj.rig`): MuJoCo's actuator delay (4 steps of 2.5 ms) lets a
    1 N step into a 1 kg slider's velocity during the 4th step under RK4 (Euler: exactly after it)."""
    xml = """<mujoco><option timestep="0.0025" integrator="{}" gravity="0 0 0"/><worldbody><body>
             <joint name="j" type="slide" axis="1 0 0"/><geom size=".1" mass="1"/></body></worldbody>
             <actuator><motor joint="j" delay="0.01" nsample="8"/></actuator></mujoco>"""
    velocity = {}
    for integrator in ("Euler", "RK4"):
        model = mujoco.MjModel.from_xml_string(xml.format(integrator))
        data = mujoco.MjData(model)
        data.ctrl[0] = 1.0
        mujoco.mj_step(model, data, 4)
        velocity[integrator] = float(data.qvel[0])
    assert velocity["Euler"] == 0.0 and velocity["RK4"] == pytest.approx(DT / 6, rel=1e-6), velocity
