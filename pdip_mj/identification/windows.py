"""The fit's windows: short stretches of the logs, each an open-loop MuJoCo rollout from its own start state, all
of them in one batched `mujoco.rollout` call.

A window of W samples starts at a log's sample s; its prediction of sample s + i is the plant's positions
i × ``steps`` physics steps after its start state [q, q̇] (sample i = 0 is the start itself).  The force acting
at each physics step is the logged command held over its sample (zero-order hold, exactly as a rig holds it:
`mujoco.sysid`'s linear resampling would ramp it), shifted by the input delay; the force before a log's first
sample is 0 N.  A delay of d whole physics steps applies at step n the command of step n − d (exactly as
`pdip_mj.rig` delays it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from pdip_mj.errors import InputError
from pdip_mj.identification.logs import Log

__all__ = ["Rollouts", "Windows", "make_windows"]


@dataclasses.dataclass(frozen=True, eq=False)
class Windows:
    """Windows over logs.  log: (n,) which log each window is in; first: (n,) its first sample; W: samples per
    window; steps: physics steps per sample; u_phys: (P, 2) every log's command at the physics step, each log
    preceded by ``pad`` steps of 0 N; base: (n,) the index in u_phys of each window's first physics step;
    y: (n, W, 4) the measured positions; t0: (n,) each window's start time in its log, s."""

    log: np.ndarray
    first: np.ndarray
    W: int
    steps: int
    u_phys: np.ndarray
    base: np.ndarray
    y: np.ndarray
    t0: np.ndarray

    @property
    def n(self) -> int:
        """The number of windows."""
        return len(self.first)

    @property
    def nstep(self) -> int:
        """Physics steps per window rollout."""
        return (self.W - 1) * self.steps

    def subset(self, index: Sequence[int] | np.ndarray) -> Windows:
        """The windows ``index`` (e.g. every other one)."""
        index = np.asarray(index, dtype=int)
        return dataclasses.replace(self, log=self.log[index], first=self.first[index], base=self.base[index],
                                   y=self.y[index], t0=self.t0[index])

    def controls(self, delay: float) -> np.ndarray:
        """(n, nstep, 2): the force at each physics step of each window for a delay of ``delay`` whole physics
        steps."""
        index = self.base[:, None] + np.arange(self.nstep)[None, :] - round(delay)
        return self.u_phys[index]

    def initial_guess(self) -> np.ndarray:
        """Start states (n, 8): the measured positions at the window's first sample smoothed, and the velocities,
        by a quadratic through its first 0.2 s (noisy, several mm/s off: they are fitted)."""
        Ts = self.steps * 0.0025
        count = int(min(self.W, max(3, round(0.25 / Ts) + 1)))
        tt = np.arange(count) * Ts
        V = np.vander(tt, 3)  # [t², t, 1]
        coef = np.linalg.lstsq(V, self.y[:, :count].transpose(1, 0, 2).reshape(count, -1), rcond=None)[0]
        coef = coef.reshape(3, self.n, 4)
        return np.concatenate([coef[2], coef[1]], axis=1)


def make_windows(logs: Sequence[Log], seconds: float, until: Sequence[float | None], pad: int,
                 since: Sequence[float] | None = None) -> Windows:
    """Disjoint windows of ``seconds`` (that many seconds of samples: 20 at 20 Hz, spanning 0.95 s) over each
    log's samples in [``since``, ``until``) (s; default from 0 to its end), with ``pad`` physics steps of 0 N
    before each log (the longest delay)."""
    steps = logs[0].steps
    W = int(round(seconds / logs[0].Ts))
    if W < 3:
        raise InputError(f"a window of {seconds:g} s holds {W} samples at {logs[0].Ts:g} s; give a longer window")
    parts, bases, logs_, firsts, ys, t0s = [], [], [], [], [], []
    offset = 0
    for i, log in enumerate(logs):
        u_phys = np.concatenate([np.zeros((pad, 2)), np.repeat(log.u, steps, axis=0), np.zeros((steps, 2))])
        parts.append(u_phys)
        start = 0 if since is None else int(round(since[i] / log.Ts))
        end = until[i]
        stop = len(log) if end is None else min(len(log), int(round(end / log.Ts)))
        for first in range(start, stop - W + 1, W):  # each sample in one window only
            logs_.append(i)
            firsts.append(first)
            bases.append(offset + pad + first * steps)
            ys.append(log.y[first:first + W])
            t0s.append(log.t[first])
        offset += len(u_phys)
    if not firsts:
        return Windows(np.zeros(0, int), np.zeros(0, int), W, steps, np.concatenate(parts), np.zeros(0, int),
                       np.zeros((0, W, 4)), np.zeros(0))
    return Windows(np.array(logs_), np.array(firsts), W, steps, np.concatenate(parts), np.array(bases),
                   np.stack(ys), np.array(t0s))


class Rollouts:
    """Batched open-loop window rollouts on a persistent `mujoco.rollout.Rollout` pool of ``threads`` threads;
    counts the physics steps it ran."""

    def __init__(self, threads: int) -> None:
        self.threads = threads
        self.pool = mj_rollout.Rollout(nthread=threads)
        self.datas: list[mujoco.MjData] | None = None
        self.physics_steps = 0

    def run(self, models: list[mujoco.MjModel], x0: np.ndarray, controls: np.ndarray, W: int,
            steps: int) -> np.ndarray:
        """Predicted positions (nbatch, W, 4) of windows from x0 (nbatch, 8) under controls (nbatch, nstep, 2),
        models[i] for rollout i."""
        nbatch = x0.shape[0]
        if self.datas is None:
            self.datas = [mujoco.MjData(models[0]) for _ in range(self.threads)]
        state0 = np.zeros((nbatch, 1 + 8))
        state0[:, 1:] = x0
        state, _ = self.pool.rollout(models, self.datas, state0, controls)
        self.physics_steps += nbatch * controls.shape[1]
        out = np.empty((nbatch, W, 4))
        out[:, 0] = x0[:, :4]
        out[:, 1:] = state[:, steps - 1::steps, 1:5][:, :W - 1]
        return out

    def onward(self, model: mujoco.MjModel, windows: Windows, x0: np.ndarray, delay: float) -> np.ndarray:
        """The states (n, 8) one sample past the end of each of ``windows`` rolled out from ``x0`` (n, 8): where
        the next window starts."""
        index = windows.base[:, None] + np.arange(windows.W * windows.steps)[None, :] - round(delay)
        state0 = np.zeros((windows.n, 1 + 8))
        state0[:, 1:] = x0
        if self.datas is None:
            self.datas = [mujoco.MjData(model) for _ in range(self.threads)]
        state, _ = self.pool.rollout([model] * windows.n, self.datas, state0, windows.u_phys[index])
        self.physics_steps += index.size
        return state[:, -1, 1:]

    def close(self) -> None:
        """Close the `mujoco.rollout.Rollout` and its threads."""
        self.pool.close()
