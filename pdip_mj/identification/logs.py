"""The logs an identification reads: a rig's CSV or the package's own ``trajectory.csv``, checked and put on a
uniform grid of whole physics steps.

A rig's CSV has the columns `LOG_COLUMNS` (any order, others ignored, a header row first): ``t`` (s), ``u1``,
``u2`` (the commanded cart forces, N, each held from its sample to the next), ``x1``, ``theta1``, ``x2``,
``theta2`` (the measured positions, m and rad, the package's signs: `pdip_mj.params`).  A ``trajectory.csv``
(`pdip_mj.Trajectory.to_csv`) is read by its measured positions (``x1_measured`` …) and its commanded forces
(``u1``, ``u2``; the last row has none), never by its true states or its applied forces, as a rig's log would.

Refused, with the row (the file's line number, the header being row 1) and the column named: a missing column,
an empty cell or one that is not a number, NaN or infinity, a time that does not increase, a gap (a step over
`GAP_FACTOR` times the median step), a log too short to fit.  A log whose median step is a whole number of
2.5 ms physics steps and whose samples lie within a quarter step of that grid is used as it is; any other rate is
resampled onto the grid of the nearest whole number of physics steps: the forces by zero-order hold (a rig's
force is held between commands), the positions linearly.  Several logs must share one rate.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import os
import pathlib

import numpy as np

from pdip_mj.errors import InputError, read_text
from pdip_mj.params import ACTUATORS, OUTPUTS, PHYSICS_TIMESTEP

__all__ = ["GAP_FACTOR", "LOG_COLUMNS", "Log", "log_from_arrays", "read_log"]

#: The columns of a rig's log: time (s), the commanded forces (N), the measured positions (m, rad).
LOG_COLUMNS = ("t", *ACTUATORS, *OUTPUTS)
#: A step longer than this many median steps is a gap.
GAP_FACTOR = 1.5
#: The measured-position columns of the package's trajectory.csv.
_MEASURED = tuple(f"{o}_measured" for o in OUTPUTS)
#: A sample within this many physics steps of the uniform grid is on it.
_ON_GRID = 0.25


@dataclasses.dataclass(frozen=True, eq=False)
class Log:
    """One log on a uniform grid: ``t`` (K,) s from 0, ``u`` (K, 2) the commanded forces (N), ``u[k]`` held over
    [t_k, t_k+1) (the last is never used), ``y`` (K, 4) the measured positions [x1, θ1, x2, θ2] (m, rad).

    name: what it is called (the file's name).  steps: physics steps per sample (the period is ``steps`` ×
    2.5 ms).  source: ``"rig csv"`` or ``"trajectory.csv"``.  resampled_from: the median step of the file, s,
    if it was resampled, else None."""

    name: str
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    steps: int
    source: str = "arrays"
    resampled_from: float | None = None

    @property
    def Ts(self) -> float:
        """The sample period, s."""
        return self.steps * PHYSICS_TIMESTEP

    @property
    def duration(self) -> float:
        """From the first sample to the last, s."""
        return float(self.t[-1])

    def __len__(self) -> int:
        return len(self.t)

    def describe(self) -> dict:
        """What was read, as the result records it."""
        return {"name": self.name, "source": self.source, "samples": len(self), "period_s": self.Ts,
                "duration_s": round(self.duration, 9), "resampled_from_s": self.resampled_from}


def read_log(path: str | os.PathLike[str]) -> Log:
    """The `Log` of the CSV at ``path`` (module docstring), or an `InputError` naming the row and column."""
    path = pathlib.Path(path)
    text = read_text(path, "log ")
    rows = list(csv.reader(io.StringIO(text)))
    rows = [row for row in rows if any(cell.strip() for cell in row)]
    if not rows:
        raise InputError(f"log {str(path)!r} is empty; a log is a CSV with the columns {', '.join(LOG_COLUMNS)}")
    header = [cell.strip() for cell in rows[0]]
    trajectory = all(name in header for name in _MEASURED)
    wanted = ("t", *ACTUATORS, *(_MEASURED if trajectory else OUTPUTS))
    missing = [name for name in wanted if name not in header]
    if missing:
        raise InputError(f"log {str(path)!r}: missing column(s) {', '.join(missing)}; a log needs the columns "
                         f"{', '.join(LOG_COLUMNS)} (t in s, u in N, x in m, theta in rad), or is a pdip-mj "
                         "trajectory.csv")
    twice = sorted({name for name in wanted if header.count(name) > 1})
    if twice:
        raise InputError(f"log {str(path)!r}: column(s) {', '.join(twice)} given twice")
    index = [header.index(name) for name in wanted]
    table = np.empty((len(rows) - 1, len(wanted)))
    last = len(rows) - 1
    for r, row in enumerate(rows[1:], start=1):
        for c, (name, i) in enumerate(zip(wanted, index)):
            cell = row[i].strip() if i < len(row) else ""
            if not cell and trajectory and r == last and name in ACTUATORS:
                table[r - 1, c] = 0.0  # trajectory.csv: no command at the last sample (it is never used)
                continue
            try:
                value = float(cell)
            except ValueError:
                raise InputError(f"log {str(path)!r}: row {r + 1}, column {name!r}: "
                                 f"{'empty' if not cell else f'not a number ({cell!r})'}") from None
            if not np.isfinite(value):
                raise InputError(f"log {str(path)!r}: row {r + 1}, column {name!r}: {cell} (NaN or infinite)")
            table[r - 1, c] = value
    return _on_grid(path.name, table[:, 0], table[:, 1:3], table[:, 3:7],
                    "trajectory.csv" if trajectory else "rig csv", f"log {str(path)!r}", first_row=2)


def log_from_arrays(t: np.ndarray, u: np.ndarray, y: np.ndarray, name: str = "log") -> Log:
    """A `Log` of arrays: ``t`` (K,) s, ``u`` (K, 2) N, ``y`` (K, 4) m and rad, checked as a file is (the rows
    named from 0)."""
    where = f"log {name!r}"
    arrays = []
    for label, value, width in (("t", t, None), ("u", u, 2), ("y", y, 4)):
        try:
            array = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{where}: {label} must be numbers") from None
        if (array.ndim != 1) if width is None else (array.ndim != 2 or array.shape[1] != width):
            shape = "(K,)" if width is None else f"(K, {width})"
            raise InputError(f"{where}: {label} must have shape {shape}, got {array.shape}")
        arrays.append(array)
    t_, u_, y_ = arrays
    if not len(t_) == len(u_) == len(y_):
        raise InputError(f"{where}: t, u and y must have one row per sample, got {len(t_)}, {len(u_)}, {len(y_)}")
    for array, names in ((t_[:, None], ("t",)), (u_, ACTUATORS), (y_, OUTPUTS)):
        bad = np.argwhere(~np.isfinite(array))
        if bad.size:
            r, c = bad[0]
            raise InputError(f"{where}: row {r}, column {names[c]!r}: {array[r, c]} (NaN or infinite)")
    return _on_grid(name, t_, u_, y_, "arrays", where, first_row=0)


def _on_grid(name: str, t: np.ndarray, u: np.ndarray, y: np.ndarray, source: str, where: str,
             first_row: int) -> Log:
    """The checked log on a uniform grid of whole physics steps (module docstring)."""
    if len(t) < 3:
        raise InputError(f"{where}: {len(t)} sample(s); a log needs many (a fit needs at least two 1 s windows)")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        k = bad[0] + 1
        raise InputError(f"{where}: row {k + first_row}, column 't': time {t[k]:g} s does not increase (the row "
                         f"before has {t[k - 1]:g} s)")
    median = float(np.median(dt))
    gap = np.flatnonzero(dt > GAP_FACTOR * median)
    if gap.size:
        k = gap[0] + 1
        raise InputError(f"{where}: row {k + first_row}, column 't': a gap of {dt[k - 1]:.4g} s after {t[k - 1]:g} s "
                         f"(the median step is {median:.4g} s; a log must be sampled without gaps: cut it in two)")
    steps = max(1, round(median / PHYSICS_TIMESTEP))
    period = steps * PHYSICS_TIMESTEP
    t0 = t - t[0]
    grid = np.round(t0 / period)
    on_grid = np.abs(t0 - grid * period).max() <= _ON_GRID * PHYSICS_TIMESTEP and np.all(grid == np.arange(len(t)))
    if on_grid:
        return Log(name, grid * period, u.copy(), y.copy(), steps, source)
    times = np.arange(0.0, t0[-1] + 1e-12, period)
    held = np.clip(np.searchsorted(t0, times + 1e-9, side="right") - 1, 0, len(t0) - 1)
    y_new = np.column_stack([np.interp(times, t0, y[:, j]) for j in range(y.shape[1])])
    return Log(name, times, u[held], y_new, steps, source, resampled_from=median)
