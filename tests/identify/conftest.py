"""A short identification log, recorded once per session on a plant unlike Table I (the package's own
trajectory.csv: a robust LQR told of the delay, the default excitation, 35 dB-like noise on the positions)."""

import numpy as np
import pytest

import pdip_mj
from pdip_mj import Excitation, Params, Run

#: The plant of the log: carts and spring off Table I, dry cart frictions, an input delay of 4 physics steps.
PLANT = Params().replace(M1=1.2, M2=1.0, ks=27.0, Fc1=0.1, Fc2=0.1)
DELAY = 0.01
SIGMA = 1.68e-3


def record(duration: float, seed: int = 3, excitation: Excitation | None = None) -> pdip_mj.Trajectory:
    run = Run("lqr", options={"delay": DELAY, "preset": "robust"}, params=PLANT, initial_state=(0.0,) * 8,
              duration=duration, noise_std=SIGMA, seed=seed, input_delay=DELAY,
              excitation=Excitation(seed=seed) if excitation is None else excitation)
    return pdip_mj.simulate(run)


@pytest.fixture(scope="session")
def log_path(tmp_path_factory):
    """trajectory.csv of 16 s (12 fitted, 4 held out)."""
    folder = tmp_path_factory.mktemp("log")
    trajectory = record(16.0)
    assert trajectory.fell_at is None and np.abs(trajectory.y[:, [0, 2]]).max() < 1.0
    trajectory.write_files(folder)
    return folder / "trajectory.csv"


@pytest.fixture(scope="session")
def fitted(log_path):
    """One identification of the log: the carts, the spring, the dry frictions, a viscous friction it cannot
    tell, the delay (from a start one step off)."""
    return pdip_mj.identify(log_path, fit="M1,M2,ks,Fc1,Fc2,mu1,delay", holdout=4.0, input_delay=0.0075,
                            max_delay=0.03)
