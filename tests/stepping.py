"""Stepping a dm_control environment by hand, as a dm_control user writes it, for tests that compare it with
`pdip_mj.simulate`."""

import numpy as np


def step_by_hand(env, controller) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Reset ``env``, then ``env.step(controller(time_step))`` until the episode ends: the inputs applied and
    the physics states, the start's included."""
    ts, states, inputs = env.reset(), [env.physics.state()], []
    while not ts.last():
        inputs.append(controller(ts))
        ts = env.step(inputs[-1])
        states.append(env.physics.state())
    return inputs, states
