"""The controllers build and step with one BLAS thread, and leave the process's setting as they found it
(`pdip_mj.controllers.blas_threads`)."""

import threading

import dm_env
import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from pdip_mj import controllers, paper
from pdip_mj.controllers import design
from pdip_mj.controllers.blas_threads import one_blas_thread


def _blas_threads() -> list:
    """The number of threads of every BLAS library loaded, as threadpoolctl reports it."""
    return [library["num_threads"] for library in threadpool_info() if library["user_api"] == "blas"]


def _time_step(step_type=dm_env.StepType.MID, x=paper.X_BAR):
    position = np.asarray(x[:4], float)
    return dm_env.TimeStep(step_type, None, None, {"position": position, "velocity": np.asarray(x[4:], float),
                                                     "measured": position})


class _Spy:
    """An observer that records the BLAS threads seen inside the step, else the full state."""

    def __init__(self, observer):
        self.observer, self.seen = observer, []

    def __getattr__(self, name):
        return getattr(self.observer, name)

    def make_step(self, observation, u_prev):
        self.seen.append(_blas_threads())
        return self.observer.make_step(observation, u_prev)


def test_blas_libraries_are_found():
    """The premise: numpy's and scipy's OpenBLAS, each with its own pool."""
    with one_blas_thread:
        assert len(one_blas_thread.libraries) >= 1 and set(_blas_threads()) == {1}


@pytest.mark.parametrize("name", ["ofmpc", "nmpc", "nmpc-rti", "lqr"])
@pytest.mark.parametrize("threads", [2, 3])
def test_a_step_runs_with_one_thread_and_restores_the_setting(name, threads):
    """Inside the step (read by a plug-in observer) every BLAS library has one thread; after it, the number the
    user set, whether the step is a first one (the controller resets) or not."""
    with threadpool_limits(limits=threads, user_api="blas"):
        assert set(_blas_threads()) == {threads}
        controller = controllers.make(name)
        assert set(_blas_threads()) == {threads}
        spy = controller.observer = _Spy(controller.observer)
        for step_type in (dm_env.StepType.FIRST, dm_env.StepType.MID, dm_env.StepType.MID):
            controller(_time_step(step_type))
            assert set(_blas_threads()) == {threads}
        assert spy.seen and all(set(seen) == {1} for seen in spy.seen), spy.seen


def test_construction_runs_with_one_thread(monkeypatch):
    """The design (Riccati recursion, QPs) is computed with one thread; the setting is restored after."""
    seen = []
    riccati = design.riccati_terminal_weight

    def spy(*args, **kwargs):
        seen.append(_blas_threads())
        return riccati(*args, **kwargs)

    monkeypatch.setattr(design, "riccati_terminal_weight", spy)
    with threadpool_limits(limits=2, user_api="blas"):
        for name in ("ofmpc", "nmpc", "nmpc-rti"):
            controllers.make(name)
            assert set(_blas_threads()) == {2}
    assert len(seen) == 3 and all(set(s) == {1} for s in seen), seen


def test_a_user_setting_of_one_thread_is_left_alone():
    with threadpool_limits(limits=1, user_api="blas"):
        controller = controllers.make("nmpc")
        controller(_time_step(dm_env.StepType.FIRST))
        assert set(_blas_threads()) == {1}


class _Nested(_Spy):
    """An observer that steps another controller inside the step (as a swing-up steps its balancer)."""

    def __init__(self, observer, inner):
        super().__init__(observer)
        self.inner = inner

    def make_step(self, observation, u_prev):
        self.inner(_time_step())
        self.seen.append(_blas_threads())
        return self.observer.make_step(observation, u_prev)


def test_nested_and_concurrent_steps_restore_the_setting_once():
    """A step inside a step, and two Python threads stepping three controllers at once: one thread inside
    every step, the setting restored when the last step ends."""
    with threadpool_limits(limits=2, user_api="blas"):
        outer, inner = controllers.make("ofmpc"), controllers.make("nmpc")
        inner(_time_step(dm_env.StepType.FIRST))
        nested = outer.observer = _Nested(outer.observer, inner)
        outer(_time_step(dm_env.StepType.FIRST))
        outer(_time_step())
        assert all(set(seen) == {1} for seen in nested.seen) and set(_blas_threads()) == {2}
        errors = []

        def run(name):
            try:
                controller = controllers.make(name)
                for k in range(30):
                    controller(_time_step(dm_env.StepType.FIRST if k == 0 else dm_env.StepType.MID))
            except Exception as error:  # reported below
                errors.append(error)

        workers = [threading.Thread(target=run, args=(name,)) for name in ("nmpc", "ofmpc", "nmpc-rti")]
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join()
        assert not errors and set(_blas_threads()) == {2}
