"""Paper-style figures of runs: outputs with the ±x_max cart limits, controls with the ±u_max limits, several
controllers overlaid.  Each function returns a `matplotlib.figure.Figure` (a notebook shows it inline) and
saves it as PNG when given a ``path``.  Figures are built without pyplot, so no display is needed and the
user's matplotlib backend (a notebook's inline one) is left alone."""

from __future__ import annotations

import collections.abc
import json
import os
import pathlib
import textwrap
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from pdip_mj.params import CART_OUTPUTS, POLE_OUTPUTS
from pdip_mj.render import POSTER_KEY
from pdip_mj.trajectory import Trajectory

__all__ = ["Runs", "plot_controls", "plot_estimation_error", "plot_outputs"]

#: What the plots take: one `Trajectory`, or several to overlay.
Runs = Trajectory | collections.abc.Iterable[Trajectory]
#: Where a figure is saved as PNG (None: not saved).
_Path = str | os.PathLike[str] | None

_LABELS = ("$x_1$ (m)", r"$\theta_1$ (rad)", "$x_2$ (m)", r"$\theta_2$ (rad)")
#: The 8 states (`STATES`) as the legends name them.
_STATE_LABELS = ("$x_1$", r"$\theta_1$", "$x_2$", r"$\theta_2$", r"$\dot x_1$", r"$\dot\theta_1$", r"$\dot x_2$",
                 r"$\dot\theta_2$")
_STYLES = ("-", "--", ":", "-.")


def plot_outputs(trajectories: Runs, path: _Path = None, title: str = "") -> Figure:
    """Four panels y = [x1, θ1, x2, θ2] against t; dashed ±x_max on the cart panels.  A run that fell is drawn
    up to its fall, marked ✕ and "fell", and the y ranges are those of the runs that did not fall (when one
    did not), so a fallen pendulum's spin does not flatten the others."""
    trajectories = _runs(trajectories)
    fig = Figure(figsize=(7, 8), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    held = [tr for tr in trajectories if tr.fell_at is None]
    for k, tr in enumerate(trajectories):
        end = len(tr.t) if tr.fell_at is None else int(np.searchsorted(tr.t, tr.fell_at - 1e-9)) + 1
        for i, ax in enumerate(axes):
            ax.plot(tr.t[:end], tr.y[:end, i], _STYLES[k % 4], label=tr.label if i == 0 or tr.fell_at is None
                    else None)
        if tr.fell_at is not None:
            for i in POLE_OUTPUTS:
                axes[i].plot(tr.t[end - 1], tr.y[end - 1, i], "x", color="C3", ms=8)
                axes[i].annotate(f"{tr.label} fell", (tr.t[end - 1], tr.y[end - 1, i]), textcoords="offset points",
                                 xytext=(4, 4), fontsize=8, color="C3")
    if held and len(held) < len(trajectories):
        for i, ax in enumerate(axes):
            low = min(float(tr.y[:, i].min()) for tr in held)
            high = max(float(tr.y[:, i].max()) for tr in held)
            margin = 0.1 * max(high - low, 1e-3)
            ax.set_ylim(low - margin, high + margin)
    x_max = trajectories[0].params.x_max
    for i in CART_OUTPUTS:
        for sign in (-1, 1):
            axes[i].axhline(sign * x_max, color="k", ls="--", lw=0.8)
    for ax, label in zip(axes, _LABELS):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    _mark_switches(axes, trajectories)
    _legend(fig, axes[0], len(trajectories))
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(_wrapped(title) or "outputs")
    return _save(fig, path, trajectories)


def plot_controls(trajectories: Runs, path: _Path = None, title: str = "") -> Figure:
    """Two panels u1, u2 (N) as held over each control step; dashed ±u_max.  On a rig (`pdip_mj.rig`), the
    force applied (each step's mean) too, thin, beside the command."""
    trajectories = _runs(trajectories)
    fig = Figure(figsize=(7, 5), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for k, tr in enumerate(trajectories):
        for j, ax in enumerate(axes):
            line = ax.step(tr.t[:-1], tr.u[:, j], _STYLES[k % 4], where="post", label=tr.label)[0]
            if tr.u_applied is not None:
                ax.step(tr.t[:-1], tr.u_applied[:, j], where="post", color=line.get_color(), lw=0.7, alpha=0.6,
                        label=f"{tr.label}, applied")
    u_max = trajectories[0].params.u_max
    for j, ax in enumerate(axes):
        for sign in (-1, 1):
            ax.axhline(sign * u_max, color="k", ls="--", lw=0.8)
        ax.set_ylim(-1.15 * u_max, 1.15 * u_max)
        ax.set_ylabel(f"$u_{j + 1}$ (N)")
        ax.grid(alpha=0.3)
    _mark_switches(axes, trajectories)
    _legend(fig, axes[0], len(trajectories))
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(_wrapped(title) or "control")
    return _save(fig, path, trajectories)


def plot_estimation_error(trajectories: Runs, path: _Path = None, title: str = "") -> Figure:
    """x̂ − x of the four positions (top) and four velocities (middle) at the control steps, one column per
    run with an observer (a full-state run has no error to show); with a disturbance observer, its estimate
    d̂ of the cart forces as well (bottom).  Each column has its own legend of at most four lines."""
    trajectories = [tr for tr in _runs(trajectories) if np.isfinite(tr.estimation_error).all()
                    and np.abs(tr.estimation_error).max() > 0] or _runs(trajectories)
    with_d = any(np.isfinite(tr.d_hat).any() for tr in trajectories)
    rows, columns = (3 if with_d else 2), len(trajectories)
    fig = Figure(figsize=(5 * columns + 1, 9 if with_d else 6), layout="constrained")
    axes = np.asarray(fig.subplots(rows, columns, sharex=True, squeeze=False))
    for k, tr in enumerate(trajectories):
        error, column = tr.estimation_error, axes[:, k]
        for i, label in enumerate(_STATE_LABELS):
            column[i // 4].plot(tr.t[:-1], error[:, i], _STYLES[i % 4], lw=0.8, label=label)
        if with_d:
            for j in range(2):
                column[2].plot(tr.t[:-1], tr.d_hat[:, j], _STYLES[j], label=f"$\\hat d_{j + 1}$")
        column[0].set_title(tr.label)
        for ax in column:
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right", fontsize=7, ncol=2)
        column[-1].set_xlabel("t (s)")
    axes[0, 0].set_ylabel("position error (m, rad)")
    axes[1, 0].set_ylabel("velocity error (m/s, rad/s)")
    if with_d:
        axes[2, 0].set_ylabel("estimated cart force (N)")
    fig.suptitle(_wrapped(title) or "estimation error")
    return _save(fig, path, trajectories)


def _mark_switches(axes: Any, trajectories: list[Trajectory]) -> None:
    """A dotted vertical line, labelled with the new mode, where a switching controller changed law (the
    swing-up's pump → balance); the first step's mode is not a switch."""
    for tr in trajectories:
        for switch in tr.switches[1:]:
            for ax in axes:
                ax.axvline(switch["t"], color="0.35", ls=":", lw=1.0)
            axes[0].annotate(f"{switch['to']} at {switch['t']:.2f} s", (switch["t"], 0.5),
                             xycoords=("data", "axes fraction"), xytext=(3, 0), textcoords="offset points",
                             fontsize=8, color="0.25", va="center",
                             bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8})


def _wrapped(title: str, width: int = 70) -> str:
    """A long title over two lines or more, so it fits the figure."""
    return "\n".join(textwrap.wrap(title, width))


def _legend(fig: Figure, ax: Axes, runs: int) -> None:
    """One legend under the panels, up to three runs a row, so it covers neither the title nor the limit lines
    (the constrained layout makes room for it)."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=max(1, min(runs, 3)), frameon=False)


def _runs(trajectories: Runs) -> list[Trajectory]:
    """One `Trajectory` or several, as a list."""
    return [trajectories] if isinstance(trajectories, Trajectory) else list(trajectories)


def _save(fig: Figure, path: _Path, runs: list[Trajectory] | None = None) -> Figure:
    """Lay out and save (when given a path) a figure of ``runs``; the PNG holds their `Run` s under
    `POSTER_KEY`, so the command that made it can be checked against it."""
    if path is not None:
        metadata = None if runs is None else {POSTER_KEY: json.dumps({"runs": [tr.run.to_dict() for tr in runs]})}
        fig.savefig(pathlib.Path(path), dpi=110, metadata=metadata)
    return fig
