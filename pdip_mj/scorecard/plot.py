"""score.png: a card's scores as bars beside the built-in controllers' (the committed leaderboard's), and each
robustness criterion's success over its values as a small curve; the leaderboard's plot is the same figure of
its cards (`plot_scores`).  Built without pyplot (as `pdip_mj.plots`): no display needed, the user's backend
left alone."""

from __future__ import annotations

import json
import os
import pathlib
from collections.abc import Sequence
from typing import TYPE_CHECKING

from pdip_mj.render import POSTER_KEY
from pdip_mj.scorecard.board import committed_cards
from pdip_mj.scorecard.card import Scorecard
from pdip_mj.scorecard.protocol import RIG_RANGES, ROBUSTNESS

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["metadata", "plot_card", "plot_scores"]

#: The axis label of each robustness criterion's values.
_X_LABELS = {"model": "each parameter × (dry friction: its range)", "noise": "sensor noise σ, m or rad",
             "force_noise": "force noise σ, N", "lag": "actuator lag τ, s", "delay": "input delay, s"}


def metadata(cards: Sequence[Scorecard]) -> dict:
    """What a plot's PNG records of its cards (checked against the command that made it)."""
    return {"cards": [{"task": c.task, "controller": c.controller, "preset": c.preset, "options": c.options,
                       "observer": c.observer, "observer_options": c.observer_options, "protocol": c.protocol,
                       "pdip_mj": c.pdip_mj, "scores": c.scores()} for c in cards]}


def plot_card(card: Scorecard, path: str | os.PathLike[str] | None = None) -> Figure:
    """score.png of ``card``: its bars beside those of the committed leaderboard's cards of its task."""
    others = [c for c in committed_cards(card.task) if (c.controller, c.preset, c.options, c.observer,
                                                         c.observer_options) != (card.controller, card.preset,
                                                                                 card.options, card.observer,
                                                                                 card.observer_options)]
    title = f"Scorecard: {card.label} on {card.task}" + ("" if card.standard else " (not the standard protocol)")
    return plot_scores([card], others, title, path)


def _name(card: Scorecard) -> str:
    text = card.controller + (f":{card.preset}" if card.preset else "")
    text += "".join(f" {k}={v}" for k, v in (card.options or {}).items())
    return text + (f" +{card.observer}" if card.observer else "")


def plot_scores(cards: Sequence[Scorecard], others: Sequence[Scorecard], title: str,
                path: str | os.PathLike[str] | None = None) -> Figure:
    """Every criterion's score as bars (``cards`` bold, ``others`` muted beside them), then per robustness
    criterion the fraction of runs that succeeded at each value."""
    everyone = list(cards) + list(others)
    names = [c.name for c in everyone[0].criteria] if everyone else []
    from matplotlib import colormaps  # here: `import pdip_mj` stays without matplotlib (0.4 s)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(15, 8.5), layout="constrained")
    grid = fig.add_gridspec(2, len(ROBUSTNESS), height_ratios=(1.25, 1.0))
    bars = fig.add_subplot(grid[0, :])
    width = 0.84 / max(1, len(everyone))
    muted, strong = colormaps["tab20"], colormaps["Set1"]
    colours = [strong(i % 9) for i in range(len(cards))] + [muted(i % 20) for i in range(len(others))]
    for i, card in enumerate(everyone):
        scores = card.scores()
        offsets = [j - 0.42 + (i + 0.5) * width for j in range(len(names))]
        bars.bar(offsets, [scores.get(n, 0.0) for n in names], width, color=colours[i],
                 edgecolor="black" if i < len(cards) else "none", linewidth=0.8 if i < len(cards) else 0,
                 alpha=1.0 if i < len(cards) else 0.75, label=_name(card))
    bars.set_xticks(range(len(names)), [n.replace("_", " ") for n in names], rotation=30, ha="right")
    bars.set_ylim(0, 1.05)
    bars.set_ylabel("score")
    for x in (7.5, 12.5):
        bars.axvline(x, color="grey", lw=0.8, ls=":")
    bars.set_title(title)
    bars.legend(fontsize=7, ncol=max(1, (len(everyone) + 5) // 6), loc="upper right", framealpha=0.8)
    for k, name in enumerate(ROBUSTNESS):
        ax = fig.add_subplot(grid[1, k])
        for i, card in enumerate(everyone):
            c = card.criterion(name)
            if c.values is None or c.curve is None:
                continue
            ax.plot(c.values, c.curve, color=colours[i], lw=2.2 if i < len(cards) else 1.0,
                    marker="o" if i < len(cards) else None, ms=3, zorder=3 if i < len(cards) else 2)
        ax.set_ylim(-0.03, 1.03)
        ax.set_title(f"{name.replace('_', ' ')}" + (f" ({RIG_RANGES[name][0]})" if name in RIG_RANGES else ""),
                     fontsize=9)
        ax.set_xlabel(_X_LABELS[name], fontsize=8)
        if k == 0:
            ax.set_ylabel("fraction of runs that succeeded")
    if path is not None:
        fig.savefig(pathlib.Path(path), dpi=100, format="png",
                    metadata={POSTER_KEY: json.dumps(metadata(list(cards) + list(others)))})
    return fig
