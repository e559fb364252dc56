"""A third-party controller plug-in for the entry-point test: always zero force."""

import numpy as np


class Zero:
    name = "zero"

    def reset(self):
        pass

    def __call__(self, time_step):
        return np.zeros(2)
