"""Paper-style figures as PNG: outputs with the ±x_max cart limits, controls with the ±u_max limits, several
controllers overlaid.  Figures are built with `matplotlib.figure.Figure`, not pyplot, so no display is needed
and the user's matplotlib backend (a notebook's inline one) is left alone."""

from __future__ import annotations

import pathlib

import numpy as np
from matplotlib.figure import Figure

from pdip_mj.params import CART_OUTPUTS
from pdip_mj.trajectory import Trajectory

_LABELS = ("$x_1$ (m)", r"$\theta_1$ (rad)", "$x_2$ (m)", r"$\theta_2$ (rad)")
_STYLES = ("-", "--", ":", "-.")


def plot_outputs(trajectories: list[Trajectory], path, title: str = "") -> pathlib.Path:
    """Four panels y = [x1, θ1, x2, θ2] against t; dashed ±x_max on the cart panels."""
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
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(title or "outputs")
    return _save(fig, path)


def plot_controls(trajectories: list[Trajectory], path, title: str = "") -> pathlib.Path:
    """Two panels u1, u2 (N) as held over each control step; dashed ±u_max."""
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
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(title or "control")
    return _save(fig, path)


def plot_estimation_error(trajectories: list[Trajectory], path, title: str = "") -> pathlib.Path:
    """x̂ − x of the four positions (top) and four velocities (bottom) at the control steps; with a
    disturbance observer, its estimate d̂ of the cart forces as well."""
    from pdip_mj.params import STATES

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


def _save(fig, path) -> pathlib.Path:
    path = pathlib.Path(path)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path
