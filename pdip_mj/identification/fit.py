"""`identify`: the fit, stage by stage (the method is `pdip_mj.identification`'s docstring).

Each stage is `scipy.optimize.least_squares` (trust-region reflective) on the multiple-shooting problem
(`pdip_mj.identification.problem`), stopped by the gain criterion (`pdip_mj.identification.problem.GAIN`):

- 0: the window start states alone, at the start parameters, on `CORE_WINDOWS` windows spread over the logs;
- A: on those windows, the *core* (`CORE`: the cart masses, the spring, the dry cart frictions) at the start
   delay; then every `SCAN_STEP`-th whole-step delay by chord iterations (that fit's Jacobian held fixed: one
   rollout per evaluation), to rank them; the noise level from the residuals;
- C: the delay over whole physics steps on the same windows: the core and the states fitted at each candidate
   with fresh Jacobians, from the scan's best, walking downhill until the best has both neighbours, then
   outward while within χ²₁(0.95)/2 · s² of it (the delay's 95 % set); then the other windows' start states;
- B: the identifiability screen (`pdip_mj.identification.screen`) at that delay on every window, from one
   Jacobian with every requested parameter: what the data cannot tell is fixed at its start value, and said;
- D: every kept parameter on every window, fresh Jacobians; the intervals from the last one; a parameter whose
   interval is still over half its value is fixed and D repeated.

Why whole steps and no continuous delay: the rig's effects delay by whole 2.5 ms steps, and a blend of two
neighbouring shifts (the prototype's continuous relaxation) is a low-pass of the input the other parameters
partly absorb (3.4 steps for a true 2 in the prototype; 22.8 ms for a true 10 here): the search is cheaper done
on whole steps from the start.

The held-out windows (each log's last stretch) are then predicted window by window: each window's start state
fitted on that window alone, the fitted parameters fixed.
"""

from __future__ import annotations

import math
import os
import pathlib
import sys
import time
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from pdip_mj.controllers.blas_threads import one_blas_thread
from pdip_mj.errors import InputError, real
from pdip_mj.identification import delay_search
from pdip_mj.identification.logs import Log, read_log
from pdip_mj.identification.parameters import (
    CORE,
    DEFAULT_FIT,
    PARAMETERS,
    ModelBuilder,
    check_fit,
    make_parameters,
    start_value,
    to_params,
)
from pdip_mj.identification.problem import Problem, solve
from pdip_mj.identification.result import Estimate, HeldOut, Identification
from pdip_mj.identification.screen import marginal, relative, screen
from pdip_mj.identification.toolbox import require
from pdip_mj.identification.windows import Rollouts, Windows, make_windows
from pdip_mj.params import OUTPUTS, PHYSICS_TIMESTEP, Params, as_params

__all__ = ["identify"]

#: The start of a fitted delay, s, unless one is given.
DELAY_START = 0.025
#: At least this many fitted windows.
MIN_WINDOWS = 4
#: Stages 0 and A fit this many windows, spread over the logs (12 s of a 20 Hz log: enough for a start, at a
#: quarter of the cost of 50).
CORE_WINDOWS = 12
#: Each of stage A's fits stops after this many evaluations (a start for the screen and the delay search).
CORE_EVALUATIONS = 10
#: A fit of window start states alone runs this many evaluations; the windows are fitted `STATE_CHUNK` at a
#: time, each chunk its own problem (one trust region for many independent windows moves as slowly as the worst
#: of them: 38 windows fitted 12 at a time were left at 6-9× the cost of the noise).
STATE_EVALUATIONS = 15
STATE_CHUNK = 4
#: Stage A scans the delay in whole physics steps of this stride (chord iterations: cheap, enough to rank).
SCAN_STEP = 2
#: A converged fit (stage A's with the delay, each delay candidate's, stage D's) stops after at most this many
#: evaluations; the gain criterion (`pdip_mj.identification.problem.GAIN`) ends it sooner.
FIT_EVALUATIONS = 15


class _Stages:
    """The fit's state between stages: the current value of every parameter, every window's start state, the
    noise level; the windows, the model builder, the rollout pool, and the history it prints."""

    def __init__(self, logs: list[Log], start: Params, windows: Windows, delay_steps: float, max_delay_steps: int,
                 threads: int, progress: bool) -> None:
        self.logs, self.start, self.windows = logs, start, windows
        self.build = ModelBuilder(start)
        self.rollouts = Rollouts(threads)
        self.max_delay_steps = max_delay_steps
        self.values: dict[str, float] = {}
        self.delay = float(delay_steps)
        self.states = windows.initial_guess()
        self.sigma = np.full(4, 1e-3)
        self.progress, self.history = progress, list[str]()
        self.clock, self.cpu = time.perf_counter(), time.process_time()
        self.jacobians = self.evaluations = 0

    def say(self, text: str) -> None:
        line = f"[{time.perf_counter() - self.clock:6.1f} s] {text}"
        self.history.append(line)
        if self.progress:
            print(f"pdip-mj identify: {line}", file=sys.stderr, flush=True)

    def problem(self, free: Iterable[str], index: np.ndarray, delay: float | None = None) -> Problem:
        values = {**self.values, "delay": self.delay if delay is None else float(delay)}
        parameters = make_parameters(self.start, free, self.delay, self.max_delay_steps, values)
        return Problem(parameters, self.windows.subset(index), self.sigma, self.rollouts, self.build)

    def run(self, problem: Problem, index: np.ndarray, max_nfev: int, jac: Any = None) -> Any:
        """Solve ``problem`` (its windows ``index``) from the current values; keep the result as current."""
        result = solve(problem, problem.pack(self.states[index]), max_nfev, jac=jac)
        self.absorb(problem, index, result.x)
        self.jacobians += problem.jacobians
        self.evaluations += problem.evaluations
        problem.jacobians = problem.evaluations = 0
        return result

    def absorb(self, problem: Problem, index: np.ndarray, z: np.ndarray) -> None:
        values, states = problem.unpack(z)
        for name, value in zip(problem.names, values):
            if name == "delay":
                self.delay = float(value)
            else:
                self.values[name] = float(value)
        self.states[index] = states

    def noise(self, problem: Problem, residual: np.ndarray, unknowns: int) -> np.ndarray:
        """The noise level of each channel from residuals in units of ``problem.sigma``, corrected for the
        unknowns fitted."""
        r = residual.reshape(-1, 4) * problem.sigma
        return np.sqrt(np.mean(r**2, axis=0) * r.size / max(r.size - unknowns, 1))


def identify(logs: str | os.PathLike[str] | Log | Sequence[str | os.PathLike[str] | Log],
             fit: Iterable[str] | str = DEFAULT_FIT, params: Params | None = None, *,
             input_delay: float | None = None, holdout: float | None = None, window: float = 1.0,
             max_delay: float = 0.1, threads: int = 2, progress: bool = False) -> Identification:
    """Identify the rig from its logs: the fitted `Params`, a 95 % interval for each fitted parameter, their
    correlations, the residuals, the input delay, what the data cannot tell (`pdip_mj.identify`).

    logs: a log or several (paths of CSVs, `pdip_mj.identification.read_log`, or `Log` values), one rate.
    fit: the parameters to fit (`PARAMETERS`; default `DEFAULT_FIT`), the others fixed at ``params``.
    params: the start, and every value not fitted (default Table I).  input_delay: s, the delay's start if
    ``"delay"`` is fitted (default 25 ms), else its value (default 0).  holdout: s at the end of each log kept
    out of the fit and predicted after it (default: a sixth of each log, in whole windows; 0: none).
    window: s per shooting window (default 1).  max_delay: the longest delay searched, s.  threads: rollout
    threads.  progress: a line per stage on stderr.

    Raises:
      InputError: a log cannot be read or is too short, an unknown parameter, a bad option.
    """
    require()
    names = check_fit(fit)
    start = as_params(params)
    window = real("window", window, low=0.1, high=5.0, unit="s")
    max_delay = real("max_delay", max_delay, low=PHYSICS_TIMESTEP, high=1.0, unit="s")
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= 64:
        raise InputError(f"threads must be an integer in 1 … 64, got {threads!r}")
    logs_ = _read(logs)
    max_steps = int(math.ceil(max_delay / PHYSICS_TIMESTEP - 1e-9))
    if input_delay is None:
        delay0 = DELAY_START / PHYSICS_TIMESTEP if "delay" in names else 0.0
    else:
        delay0 = real("input_delay", input_delay, low=0.0, high=max_delay, unit="s") / PHYSICS_TIMESTEP
        if "delay" not in names and abs(delay0 - round(delay0)) > 1e-6:
            raise InputError(f"input_delay must be a whole number of {PHYSICS_TIMESTEP:g} s physics steps, got "
                             f"{input_delay!r}")
    fit_until, held = _split(logs_, holdout, window)
    pad = max_steps + 2
    windows = make_windows(logs_, window, fit_until, pad)
    if windows.n < MIN_WINDOWS:
        raise InputError(f"the logs give {windows.n} fitted window(s) of {window:g} s after {sum(held):g} s held out; "
                         f"a fit needs at least {MIN_WINDOWS}: give longer logs")
    stages = _Stages(logs_, start, windows, delay0, max_steps, threads, progress)
    try:
        with one_blas_thread:  # SciPy's SVD of the Jacobian: 0.3 s on one thread, 11 s on two on a busy machine
            result = _fit(stages, names, window)
            heldout = _held_out(stages, result, logs_, fit_until, window, pad) if any(h > 0 for h in held) else None
    finally:
        stages.rollouts.close()
    return result.with_heldout(heldout, stages.rollouts.physics_steps)


def _read(logs: Any) -> list[Log]:
    if isinstance(logs, (str, os.PathLike, Log)):
        logs = [logs]
    try:
        items = list(logs)
    except TypeError:
        raise InputError(f"logs must be a log (a path or a Log) or several, got {type(logs).__name__}") from None
    if not items:
        raise InputError("identify needs at least one log")
    out = []
    for item in items:
        if isinstance(item, Log):
            out.append(item)
        elif isinstance(item, (str, os.PathLike)):
            out.append(read_log(pathlib.Path(item)))
        else:
            raise InputError(f"a log is a path or a pdip_mj.identification.Log, got {type(item).__name__}")
    rates = sorted({log.steps for log in out})
    if len(rates) > 1:
        periods = ", ".join(f"{r * PHYSICS_TIMESTEP:g} s" for r in rates)
        raise InputError(f"the logs are at different rates ({periods}); give logs of one rate")
    return out


def _split(logs: list[Log], holdout: float | None, window: float) -> tuple[list[float], list[float]]:
    """Each log's fitted stretch [0, until) and held-out length, s."""
    until, held = [], []
    for log in logs:
        span = len(log) * log.Ts
        if holdout is None:
            h = math.floor(span / 6 / window) * window
        else:
            h = real("holdout", holdout, low=0.0, high=span, unit="s")
        until.append(span - h)
        held.append(h)
    return until, held


def _fit(st: _Stages, names: tuple[str, ...], window: float) -> Identification:
    n = st.windows.n
    everything = np.arange(n)
    half = np.unique(np.linspace(0, n - 1, min(n, CORE_WINDOWS)).round().astype(int))
    other = np.setdiff1d(everything, half)
    fit_delay = "delay" in names
    core = [c for c in CORE if c in names]
    # 0: the start states alone, at the start parameters
    p = st.problem([], half)
    r = st.run(p, half, STATE_EVALUATIONS)
    st.say(f"stage 0: the start states of {len(half)} windows at the start parameters: cost {r.cost:.4g}")
    # A: the core at the start delay; a whole-step scan of the delay by chord iterations

    if core:
        p = st.problem(core, half)
        r = st.run(p, half, CORE_EVALUATIONS)
        st.say(f"stage A: {', '.join(core)} on {len(half)} windows: cost {r.cost:.4g} after {r.nfev} evaluations")
    if fit_delay:
        scan = delay_search.scan(st, core, half, np.asarray(r.jac), range(0, st.max_delay_steps + 1, SCAN_STEP))
        best = min(scan, key=lambda d: scan[d][0])
        _, problem, x = scan[best]
        st.absorb(problem, half, x)
        st.delay = float(best)
        st.say(f"stage A: delay scan every {SCAN_STEP * PHYSICS_TIMESTEP * 1e3:g} ms: least cost at "
               f"{best * PHYSICS_TIMESTEP * 1e3:g} ms")
    st.sigma = st.noise(p, r.fun, r.x.size)
    st.say(f"noise estimate {', '.join(f'{s * 1e3:.3g}' for s in st.sigma)} mm/mrad")
    # C: the delay over whole physics steps on the same windows, each candidate's fit converged
    costs: dict[int, float] = {}
    delay_set: tuple[int, ...] = ()
    if fit_delay:
        costs, delay_set = delay_search.search(st, core, half, FIT_EVALUATIONS)
    # the other windows' start states, a chunk at a time, each started where its fitted predecessor ends
    fitted, cost = set(half.tolist()), 0.0
    while len(fitted) < n:
        after = np.array([i for i in range(1, n) if i not in fitted and i - 1 in fitted
                          and st.windows.log[i] == st.windows.log[i - 1]
                          and st.windows.first[i] == st.windows.first[i - 1] + st.windows.W], dtype=int)
        batch = after if len(after) else np.array(sorted(set(range(n)) - fitted), dtype=int)
        if len(after):
            p = st.problem([], after - 1)
            st.states[after] = st.rollouts.onward(p.build(p.parameters), st.windows.subset(after - 1),
                                                  st.states[after - 1], st.delay)
        for chunk in np.array_split(batch, math.ceil(len(batch) / STATE_CHUNK)):
            cost += st.run(st.problem([], chunk), chunk, STATE_EVALUATIONS).cost
        fitted.update(batch.tolist())
    if len(other):
        st.say(f"stage C: the start states of the other {len(other)} windows, each from where the one before "
               f"ends, {STATE_CHUNK} at a time: cost {cost:.4g}")
    # B: the screen at that delay, every requested parameter, every window
    screened_names = [name for name in names if name != "delay"]
    p = st.problem(screened_names, everything)
    z = p.pack(st.states)
    J = p.jacobian(z)
    st.jacobians += 1
    res = p.residual(z)
    values = p.parameters.as_vector()
    flagged, combos = screen(J, res, p.names, values, p.scale, n, st.windows.W * 4)
    _, half_widths = marginal(J, res, p.ng, n, st.windows.W * 4)
    screened = {name: float(h * s) for name, h, s in zip(p.names, half_widths, p.scale)}
    for name, why in flagged.items():
        st.say(f"screen: {name} not identifiable from these logs: {why}")
    kept = [name for name in screened_names if name not in flagged]
    # D: every kept parameter at that delay, every window, fresh Jacobians; the intervals from the last one
    while True:
        p = st.problem(kept, everything)
        st.say(f"stage D: fitting {', '.join(kept) or 'the start states'} on {n} windows"
               f"{f' at the delay {st.delay * PHYSICS_TIMESTEP * 1e3:.1f} ms' if fit_delay else ''}")
        r = st.run(p, everything, FIT_EVALUATIONS)
        st.say(f"stage D: cost {r.cost:.4g} after {r.nfev} evaluations")
        J, res = np.asarray(r.jac), r.fun
        covariance, half_widths = marginal(J, res, p.ng, n, st.windows.W * 4)
        values = p.unpack(r.x)[0]
        rel = relative(p.names, values, half_widths * p.scale)
        late = {name: f"95 % half-width {h * s:.3g} {PARAMETERS[name].unit} at the optimum ({100 * q:.0f} % of "
                      "its value): fixed at its start value"
                for name, h, s, q in zip(p.names, half_widths, p.scale, rel) if q > 0.5}
        if not late:
            break
        for name, why in late.items():
            st.say(f"stage D: {name} not identifiable from these logs: {why}")
        flagged.update(late)
        for name in late:
            st.values.pop(name, None)
        kept = [k for k in kept if k not in late]
    s2 = float(res @ res / max(res.size - r.x.size, 1))
    sigma_hat = st.noise(p, res, r.x.size)
    cov_phys = covariance * np.outer(p.scale, p.scale)
    d = np.sqrt(np.clip(np.diag(cov_phys), 1e-300, None))
    correlation = cov_phys / np.outer(d, d) if len(d) else np.zeros((0, 0))
    estimates = {name: Estimate(name, float(v), float(h * s), start_value(name, st.start, 0.0), PARAMETERS[name].unit,
                                PARAMETERS[name].what)
                 for name, v, h, s in zip(p.names, values, half_widths, p.scale)}
    final = make_parameters(st.start, kept, st.delay, st.max_delay_steps, {**st.values, "delay": st.delay})
    predicted = p.predict(r.x)
    residuals = st.windows.y - predicted
    wall, cpu = time.perf_counter() - st.clock, time.process_time() - st.cpu
    st.say(f"done: s² {s2:.3f}, noise {', '.join(f'{s * 1e3:.3g}' for s in sigma_hat)} mm/mrad; "
           f"{wall:.0f} s wall, {cpu:.0f} s CPU")
    return Identification(
        params=to_params(final, st.start), input_delay=round(st.delay) * PHYSICS_TIMESTEP if fit_delay
        else st.delay * PHYSICS_TIMESTEP, delay_fitted=fit_delay,
        delay_set=tuple(k * PHYSICS_TIMESTEP for k in delay_set),
        delay_costs={k * PHYSICS_TIMESTEP: v for k, v in sorted(costs.items())},
        gain=float(final["gain"].value[0]), estimates=estimates, correlation=correlation,
        not_identifiable={name: why for name, why in flagged.items()}, combinations=tuple(combos),
        screen_half_widths=screened, noise=dict(zip(OUTPUTS, sigma_hat.tolist())), s2=s2,
        residuals=residuals, window_starts=tuple(zip(st.windows.log.tolist(), st.windows.t0.tolist())),
        logs=tuple(log.describe() for log in st.logs), start=st.start, fit=names, window=window,
        wall_s=wall, cpu_s=cpu, jacobians=st.jacobians, evaluations=st.evaluations, physics_steps=0,
        history=tuple(st.history), heldout=None)


def _held_out(st: _Stages, result: Identification, logs: list[Log], fit_until: list[float], window: float,
              pad: int) -> HeldOut:
    """Each held-out window predicted with its start state fitted on it alone, started where the window before
    it ends (the last fitted window's fitted state, rolled on), the fitted parameters fixed; and the same with
    the start's (no delay, unless it was given) (`HeldOut`)."""
    sigma = np.array([result.noise[name] for name in OUTPUTS])  # the fit's noise estimate
    windows = make_windows(logs, window, [None] * len(logs), pad, since=fit_until)
    out: dict[str, Any] = {}
    start_delay = 0.0 if result.delay_fitted else result.input_delay / PHYSICS_TIMESTEP
    for label, params, delay in (("fitted", result.params, result.input_delay / PHYSICS_TIMESTEP),
                                 ("start", st.start, start_delay)):
        build = ModelBuilder(params)
        parameters = make_parameters(params, [], delay, st.max_delay_steps)
        predicted = np.empty_like(windows.y)
        model = build(parameters)
        previous: tuple[int, np.ndarray] | None = None  # (log, where it ends) of the window before
        for i, state in enumerate(windows.initial_guess()):
            log, t0 = int(windows.log[i]), float(windows.t0[i])
            before = [j for j in range(st.windows.n) if st.windows.log[j] == log
                      and abs(st.windows.t0[j] + window - t0) < 1e-9]
            if before:  # the last fitted window of its log: start where it ends
                j = before[0]
                state = st.rollouts.onward(model, st.windows.subset([j]), st.states[[j]], delay)[0]
            elif previous is not None and previous[0] == log:
                state = previous[1]
            p = Problem(parameters, windows.subset([i]), sigma, st.rollouts, build)
            x = solve(p, p.pack(state[None]), STATE_EVALUATIONS).x
            predicted[i] = p.predict(x)[0]
            previous = (log, st.rollouts.onward(model, windows.subset([i]), p.unpack(x)[1], delay)[0])
        out[label] = predicted
    err = (windows.y - out["fitted"]) / sigma
    err0 = (windows.y - out["start"]) / sigma
    st.say(f"held out: {windows.n} windows, rms {np.sqrt(np.mean(err**2)):.3f} σ (the start model "
           f"{np.sqrt(np.mean(err0**2)):.3f} σ)")
    return HeldOut(rms_over_sigma=float(np.sqrt(np.mean(err**2))),
                   start_rms_over_sigma=float(np.sqrt(np.mean(err0**2))),
                   per_window=tuple(np.sqrt(np.mean(err.reshape(windows.n, -1) ** 2, axis=1)).tolist()),
                   sigma=tuple(sigma.tolist()), measured=windows.y, predicted=out["fitted"],
                   start_predicted=out["start"], window_starts=tuple(zip(windows.log.tolist(), windows.t0.tolist())),
                   Ts=logs[0].Ts)
