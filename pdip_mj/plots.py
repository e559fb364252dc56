"""Paper-style figures: outputs with the ±x_max cart limits, controls with the ±u_max limits, several
controllers overlaid.  Each function returns a `matplotlib.figure.Figure` (a notebook shows it inline) and
saves it as PNG when given a ``path``.  Figures are built without pyplot, so no display is needed and the
user's matplotlib backend (a notebook's inline one) is left alone."""

from __future__ import annotations

import collections.abc
import os
import pathlib
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from pdip_mj import paper
from pdip_mj.params import CART_OUTPUTS, STATES
from pdip_mj.trajectory import Trajectory

if TYPE_CHECKING:  # for the annotations only: pdip_mj.sweep imports this module to draw its map
    from pdip_mj.sweep import Axis, Sweep

__all__ = ["Runs", "plot_controls", "plot_estimation_error", "plot_outputs", "plot_roa"]

#: What the plots take: one `Trajectory`, or several to overlay.
Runs = Trajectory | collections.abc.Iterable[Trajectory]
#: Where a figure is saved as PNG (None: not saved).
_Path = str | os.PathLike[str] | None

_LABELS = ("$x_1$ (m)", r"$\theta_1$ (rad)", "$x_2$ (m)", r"$\theta_2$ (rad)")
_STYLES = ("-", "--", ":", "-.")


def plot_outputs(trajectories: Runs, path: _Path = None, title: str = "") -> Figure:
    """Four panels y = [x1, θ1, x2, θ2] against t; dashed ±x_max on the cart panels."""
    trajectories = _runs(trajectories)
    fig = Figure(figsize=(7, 8))
    axes = fig.subplots(4, 1, sharex=True)
    for k, tr in enumerate(trajectories):
        for i, ax in enumerate(axes):
            ax.plot(tr.t, tr.y[:, i], _STYLES[k % 4], label=tr.label)
    x_max = trajectories[0].params.x_max
    for i in CART_OUTPUTS:
        for sign in (-1, 1):
            axes[i].axhline(sign * x_max, color="k", ls="--", lw=0.8)
    for ax, label in zip(axes, _LABELS):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    _legend(fig, axes[0], len(trajectories))
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(title or "outputs")
    return _save(fig, path)


def plot_controls(trajectories: Runs, path: _Path = None, title: str = "") -> Figure:
    """Two panels u1, u2 (N) as held over each control step; dashed ±u_max."""
    trajectories = _runs(trajectories)
    fig = Figure(figsize=(7, 5))
    axes = fig.subplots(2, 1, sharex=True)
    for k, tr in enumerate(trajectories):
        for j, ax in enumerate(axes):
            ax.step(tr.t[:-1], tr.u[:, j], _STYLES[k % 4], where="post", label=tr.label)
    u_max = trajectories[0].params.u_max
    for j, ax in enumerate(axes):
        for sign in (-1, 1):
            ax.axhline(sign * u_max, color="k", ls="--", lw=0.8)
        ax.set_ylim(-1.15 * u_max, 1.15 * u_max)
        ax.set_ylabel(f"$u_{j + 1}$ (N)")
        ax.grid(alpha=0.3)
    _legend(fig, axes[0], len(trajectories))
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(title or "control")
    return _save(fig, path)


def plot_estimation_error(trajectories: Runs, path: _Path = None, title: str = "") -> Figure:
    """x̂ − x of the four positions (top) and four velocities (bottom) at the control steps; with a
    disturbance observer, its estimate d̂ of the cart forces as well."""
    trajectories = _runs(trajectories)
    with_d = any(np.isfinite(tr.d_hat).any() for tr in trajectories)
    fig = Figure(figsize=(7, 9 if with_d else 6))
    axes = fig.subplots(3 if with_d else 2, 1, sharex=True)
    for k, tr in enumerate(trajectories):
        error = tr.estimation_error
        for i, name in enumerate(STATES):
            axes[i // 4].plot(tr.t[:-1], error[:, i], _STYLES[k % 4], lw=0.8, label=f"{tr.label}: {name}")
        if with_d:
            for j in range(2):
                axes[2].plot(tr.t[:-1], tr.d_hat[:, j], _STYLES[k % 4], label=f"{tr.label}: $\\hat d_{j + 1}$")
    axes[0].set_ylabel("position error (m, rad)")
    axes[1].set_ylabel("velocity error (m/s, rad/s)")
    if with_d:
        axes[2].set_ylabel("estimated cart force (N)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=6, ncol=2)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(title or "estimation error")
    return _save(fig, path)


def plot_roa(sweep: Sweep, rows: list[dict[str, Any]], path: _Path = None) -> Figure:
    """Heat maps of a sweep's first two axes, one panel per controller: stabilised runs coloured by settling
    time, the others grey (fell) or white (held but not settled); the paper's starts marked where their
    coordinates on the two axes fall in the grid (a 1-axis sweep draws one row)."""
    a = sweep.axes[0]
    b = sweep.axes[1] if len(sweep.axes) > 1 else None
    fig = Figure(figsize=(4.2 * len(sweep.controllers) + 1, 4.2))
    axes = np.atleast_1d(fig.subplots(1, len(sweep.controllers), sharey=True))
    extent = [a.start, a.stop, b.start if b else -0.5, b.stop if b else 0.5]
    for ax, name in zip(axes, sweep.controllers):
        mine = [r for r in rows if r["controller"] == name]
        shape = (a.count, b.count if b else 1) + ((len(mine) // (a.count * (b.count if b else 1))),)
        settle = np.full(shape, np.nan)
        fell = np.zeros(shape, bool)
        for flat, row in enumerate(mine):
            index = np.unravel_index(flat, shape)
            fell[index] = row["fell"]
            if row["success"]:
                settle[index] = row["settling_time_s"]
        fraction = np.mean([r["success"] for r in mine])
        ax.imshow(np.where(fell.all(axis=2), 1.0, np.nan).T, origin="lower", extent=extent, aspect="auto",
                  cmap="Greys", vmin=0, vmax=2, interpolation="nearest")
        with warnings.catch_warnings():  # cells where no sample settled are NaN: drawn white
            warnings.simplefilter("ignore", RuntimeWarning)
            mean_settle = np.nanmean(settle, axis=2)
        image = ax.imshow(mean_settle.T, origin="lower", extent=extent, aspect="auto", cmap="viridis", vmin=0,
                          vmax=sweep.base.duration, interpolation="nearest")
        for label, x0 in (("x̄", paper.X_BAR), ("x̿", paper.X_BARBAR)):
            on_axes = [_on_axis(axis, x0) for axis in (a, b) if axis is not None]
            point = [v for v in on_axes if v is not None] + ([0.0] if b is None else [])
            if len(point) == 2 and _inside(point, extent):  # x0 lies on each axis, within the grid
                ax.plot(*point, "r*", ms=12)
                ax.annotate(label, point, textcoords="offset points", xytext=(6, 6), color="red")
        ax.set_title(f"{name}: {fraction:.0%} stabilised")
        ax.set_xlabel(a.label)
    axes[0].set_ylabel(b.label if b else "")
    fig.colorbar(image, ax=list(axes), label="settling time (s); grey: fell; white: held, not settled")
    fig.suptitle(f"where each controller stabilises ({sweep.base.duration:g} s runs)")
    if path is not None:
        fig.savefig(pathlib.Path(path), dpi=110)
    return fig


def _on_axis(axis: Axis, x0: np.ndarray) -> float | None:
    """The axis value v at which state x0 lies on a linked axis (x_i = sign_i v for all its states), else None."""
    values = [sign * x0[STATES.index(name)] for name, sign in zip(axis.names, axis.signs)]
    return values[0] if np.allclose(values, values[0], atol=1e-12) else None


def _inside(point: list[float], extent: list[float]) -> bool:
    (x, y), (x0, x1, y0, y1) = point, extent
    return min(x0, x1) <= x <= max(x0, x1) and min(y0, y1) <= y <= max(y0, y1)


def _legend(fig: Figure, ax: Axes, runs: int) -> None:
    """One legend above the panels, a column per run, so it covers none of the limit lines."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=max(1, runs), bbox_to_anchor=(0.5, 0.955), frameon=False)


def _runs(trajectories: Runs) -> list[Trajectory]:
    """One `Trajectory` or several, as a list."""
    return [trajectories] if isinstance(trajectories, Trajectory) else list(trajectories)


def _save(fig: Figure, path: _Path) -> Figure:
    fig.tight_layout(rect=(0, 0, 1, 0.93))  # room for the title and the legend above the panels
    if path is not None:
        fig.savefig(pathlib.Path(path), dpi=110)
    return fig
