"""The fit's delay over whole physics steps (`pdip_mj.identification.fit`'s stages A and C): a cheap scan of every
few steps by chord iterations, then converged fits walking from the scan's best to the minimum and outward over
the delays the data cannot tell from it at 95 % (a profile cost within χ²₁(0.95)/2 · s²)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np
import scipy.special

from pdip_mj.identification.problem import Problem, solve
from pdip_mj.params import PHYSICS_TIMESTEP

if TYPE_CHECKING:
    from pdip_mj.identification.fit import _Stages

__all__ = ["scan", "search"]


def scan(st: _Stages, free: list[str], index: np.ndarray, J: np.ndarray, delays: Iterable[int],
          max_nfev: int = 8) -> dict[int, tuple[float, Problem, np.ndarray]]:
    """(cost, problem, solution) of each whole-step delay with ``free`` and the start states refitted from the
    current point by chord iterations (the Jacobian ``J`` of ``free`` and the states, at the current point, held
    fixed: one rollout per evaluation).  Leaves the current point as it was."""
    values, delay, states = dict(st.values), st.delay, st.states.copy()
    out = {}
    for d in delays:
        p = st.problem(free, index, delay=d)
        r = solve(p, p.pack(states[index]), max_nfev, jac=J)
        st.evaluations += p.evaluations
        out[d] = (float(r.cost), p, r.x)
    st.values, st.delay, st.states = values, delay, states
    return out


def search(st: _Stages, free: list[str], index: np.ndarray,
           evaluations: int) -> tuple[dict[int, float], tuple[int, ...]]:
    """Stage C: the whole steps around the scan's best, ``free`` and the windows ``index``'s states fitted at
    each from the current point (fresh Jacobians, at most ``evaluations`` evaluations each), walking to a
    neighbour while it is better, and on while within χ²₁(0.95)/2 · s² of the best.  Moves the current point to
    the best; the cost of each delay tried, and the 95 % set (the delays within that threshold)."""
    values, states = dict(st.values), st.states.copy()
    tau = st.delay
    st.say(f"stage C: the delay over whole physics steps from {tau * PHYSICS_TIMESTEP * 1e3:.2f} ms")
    fits: dict[int, tuple[float, Problem, np.ndarray, float]] = {}

    def fit(d: int) -> None:
        st.values, st.delay, st.states = dict(values), float(d), states.copy()
        p = st.problem(free, index)
        r = solve(p, p.pack(states[index]), evaluations)
        st.evaluations += p.evaluations
        st.jacobians += p.jacobians
        fits[d] = (float(r.cost), p, r.x, float(r.fun @ r.fun / max(r.fun.size - r.x.size, 1)))
        st.say(f"  delay {d * PHYSICS_TIMESTEP * 1e3:.1f} ms: cost {r.cost:.6g} after {r.nfev} evaluations")

    fit(round(tau))
    while True:  # downhill, until the best has both neighbours fitted
        best = min(fits, key=lambda d: fits[d][0])
        nxt = [d for d in (best - 1, best + 1) if 0 <= d <= st.max_delay_steps and d not in fits]
        if not nxt:
            break
        for d in nxt:
            fit(d)
    best = min(fits, key=lambda d: fits[d][0])
    threshold = 0.5 * float(scipy.special.chdtri(1, 1 - 0.95)) * fits[best][3]
    for step in (-1, 1):  # outward while within the threshold
        d = best + step
        while 0 <= d <= st.max_delay_steps:
            if d not in fits:
                fit(d)
            if fits[d][0] - fits[best][0] > threshold:
                break
            d += step
    cost, p, x, _ = fits[best]
    st.values, st.states = values, states
    st.absorb(p, index, x)
    st.delay = float(best)
    costs = {d: c for d, (c, _, _, _) in sorted(fits.items())}
    delay_set = tuple(d for d, c in costs.items() if c - cost <= threshold)
    st.say(f"stage C: the delay is {best * PHYSICS_TIMESTEP * 1e3:.1f} ms ({best} physics steps); 95 % set "
           f"{', '.join(f'{d * PHYSICS_TIMESTEP * 1e3:g}' for d in delay_set)} ms")
    return costs, delay_set
