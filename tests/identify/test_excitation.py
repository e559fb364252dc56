"""The excitation of an identification run (`pdip_mj.excitation`): its signal, its bounds, a Run's field that
simulate applies and rerun repeats, and ``pdip-mj simulate --excite``."""

import json

import numpy as np
import pytest

import pdip_mj
from pdip_mj import Excitation, InputError, Run
from pdip_mj.cli import main
from pdip_mj.closed_loop import rerun
from pdip_mj.excitation import parse_excitation

from .conftest import PLANT, record


def test_the_prbs_is_two_binary_modes_held_one_to_hold_periods():
    e = Excitation(common=1.0, differential=0.3, hold=3, seed=5).signal(2000)
    common, differential = (e[:, 0] + e[:, 1]) / 2, (e[:, 0] - e[:, 1]) / 2
    assert set(np.round(np.abs(common), 12)) == {1.0} and set(np.round(np.abs(differential), 12)) == {0.3}
    runs = np.diff(np.flatnonzero(np.diff(np.sign(common)) != 0))
    assert runs.min() == 1 and runs.max() == 3  # each level held 1-3 periods (50-150 ms at 20 Hz)
    np.testing.assert_array_equal(e, Excitation(seed=5).signal(2000))  # the seed fixes it
    assert not np.array_equal(e, Excitation(seed=6).signal(2000))


def test_a_chirp_sweeps_within_its_amplitudes():
    e = Excitation(kind="chirp", common=0.5, differential=0.1, f0=0.2, f1=4.0, sweep=20.0).signal(400)
    assert np.abs(e).max() <= 0.6 + 1e-12


@pytest.mark.parametrize("text, message", [
    ("noise", "kind must be one of prbs, chirp"),
    ("prbs:common=4,differential=2", "common \\+ differential must be <= 5 N"),
    ("prbs:amplitude=1", "'amplitude=1' is not NAME=VALUE"),
    ("prbs:common=big", "common='big' is not a number"),
])
def test_bad_excitations_are_one_line(text, message):
    with pytest.raises(InputError, match=message):
        parse_excitation(text)


def test_an_excited_run_stays_within_5_n_and_1_m_and_reruns_the_same(tmp_path):
    trajectory = record(20.0, seed=4)
    assert trajectory.fell_at is None
    assert np.abs(trajectory.u).max() <= 5.0  # achieved: the clip at 5 N is reached
    assert np.abs(trajectory.x[:, [0, 2]]).max() < 0.1  # achieved 0.03-0.04 m
    assert np.abs(trajectory.u).std() > 0.9  # the excitation is in the logged command (rms ~1.9 N)
    summary = trajectory.summary()
    assert summary["run"]["excitation"] == Excitation(seed=4).as_dict()
    again = rerun(json.loads(json.dumps(summary)))
    np.testing.assert_array_equal(again.u, trajectory.u)
    without = pdip_mj.simulate(trajectory.run.replace(excitation=None))
    assert "excitation" not in without.run.to_dict()  # an unexcited run reads, and hashes, as before
    assert not np.array_equal(without.u, trajectory.u)


def test_simulate_excite_on_the_command_line(tmp_path, capsys):
    params = tmp_path / "plant.json"
    params.write_text(PLANT.to_json())
    status = main(["simulate", "--controller", "lqr", "--preset", "robust", "--excite", "prbs:common=0.5",
                   "--params", str(params), "--initial-state", "0,0,0,0", "--duration", "5", "--seed", "2",
                   "--out", str(tmp_path / "run"), "--quiet"])
    assert status == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["run"]["excitation"]["common"] == 0.5 and summary["run"]["excitation"]["seed"] == 2
    assert summary["run"]["params"]["M1"] == PLANT.M1
    assert Run.from_dict(summary["run"]).excitation == Excitation(common=0.5, seed=2)
