"""Every registered controller on every task keeps the contract a user relies on, as dm_control's suite_test.py
checks every task: a run is deterministic, ``reset()`` (a time step's ``first()``) makes a used controller a
fresh one bit for bit, a summary.json reruns to the same trajectory, and the options round-trip (the
settings recorded rebuild the same controller; the run, through JSON, is the same run).  The reference
controllers of the ``bench`` extra are skipped without it."""

import json

import numpy as np
import pytest

import pdip_mj
from pdip_mj import InputError, Run, controllers
from pdip_mj.closed_loop import rerun

#: Seconds per run: long enough for every controller's paths to run (the swing-up pumps, the MPCs solve).
DURATION = 1.0
CASES = [(name, task) for name in controllers.available() for task in pdip_mj.SUITE]


def _run(name: str, task: str) -> Run:
    run = Run(name, task=task, duration=DURATION, seed=3,
              options={"compile": False} if name in ("converged-nmpc", "do-mpc") else {})
    try:
        run.make_controller()
    except InputError as error:
        if "bench extra" not in str(error):
            raise
        pytest.skip(str(error))
    return run


def _same(a, b) -> None:
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.measured, b.measured)


@pytest.mark.parametrize("name, task", CASES, ids=[f"{n}-{t}" for n, t in CASES])
def test_the_controller_contract(name, task, tmp_path):
    run = _run(name, task)
    first = pdip_mj.simulate(run)
    assert np.isfinite(first.x).all() and np.all(np.abs(first.u) <= pdip_mj.Params().u_max)
    _same(first, pdip_mj.simulate(run))  # deterministic: another fresh controller, the same run

    used = run.make_controller()
    pdip_mj.simulate(run.replace(seed=4), policy=used)  # another run first: its state must not leak
    _same(first, pdip_mj.simulate(run, policy=used))  # reset by the first time step: a fresh one, bit for bit

    first.save(tmp_path)
    _same(first, rerun(tmp_path / "summary.json"))  # summary.json holds the run whole

    assert Run.from_json(run.to_json()) == run and hash(Run.from_json(run.to_json())) == hash(run)
    settings = first.controller_settings
    assert settings is not None and settings["name"] == name
    options = {k: v for k, v in settings.items() if k not in ("name", "preset")}
    again = controllers.make(name, **options)  # the settings in effect rebuild the same controller
    assert json.dumps(again.settings, sort_keys=True) == json.dumps(settings, sort_keys=True)
    _same(first, pdip_mj.simulate(run, policy=again))
