"""The region-of-attraction map of a sweep, roa.png: every run in exactly one cell (`plot_roa`), coloured by
its outcome (`pdip_mj.sweep.outcomes`) or its settling time.  Built without pyplot, so no display is needed;
matplotlib is imported where a map is drawn, so that ``import pdip_mj`` (which imports the sweeps for the
scorecards) does not pay its 0.4 s."""

from __future__ import annotations

import itertools
import json
import os
import pathlib
import textwrap
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from pdip_mj import paper
from pdip_mj.params import STATES, UNITS
from pdip_mj.render import POSTER_KEY
from pdip_mj.sweep.outcomes import outcome
from pdip_mj.trajectory import band_text

if TYPE_CHECKING:  # for the annotations only
    from matplotlib.axes import Axes
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure, SubFigure

    from pdip_mj.sweep.grid import Axis, SweepGrid

__all__ = ["plot_roa"]

#: Where a figure is saved as PNG (None: not saved).
_Path = str | os.PathLike[str] | None


#: What a cell holding one run that did not stabilise is coloured by: its outcome → (legend text, colour).  A
#: stabilised run's cell is coloured by its settling time on `_ROA_SETTLE_CMAP`; a cell pooling Monte-Carlo
#: samples by the fraction of them stabilised, on `_ROA_FRACTION_CMAP`.
_ROA_OUTCOMES = {"held": ("held, not settled", "#f2d0a4"), "rails": ("left the rails", "#b03a2e"),
                 "fell": ("fell", "#808080")}
_ROA_SETTLE_CMAP = "viridis"
_ROA_FRACTION_CMAP = "cividis"


class _Dim(NamedTuple):
    """One dimension of a sweep's grid: a state axis (``axis`` set) or a parameter axis (``axis`` None)."""

    label: str
    unit: str
    values: np.ndarray
    axis: Axis | None

    @property
    def title(self) -> str:
        return f"{self.label} ({self.unit})"

    def value(self, i: int) -> str:
        return f"{self.label} = {self.values[i]:g} {self.unit}"


def plot_roa(sweep: SweepGrid, rows: list[dict[str, Any]], path: _Path = None) -> Figure:
    """Where each controller stabilises: every run of ``sweep`` in exactly one cell, every dimension shown.

    ``rows`` are the sweep's finished runs (the lines of runs.jsonl), every one, in the order of `Sweep.runs`.

    **Layout.** The dimensions are the state axes, then the parameter axes, in the sweep's order; each is drawn
    alike, labelled with its name as the sweep gives it and its unit (`pdip_mj.params.UNITS`), a tick at each
    cell's centre (up to 9 values).  The first dimension is every panel's x axis and the second its y axis;
    with one dimension (a state or a parameter) each panel is a 1-D strip.  A third dimension splits the panels
    into rows, one per value, and any further ones into columns, one per combination of their values; such a
    panel's title names its values (``theta2 = 0.1 rad; M1 = 1.2 kg``) and counts its runs.  Each controller
    has a block of panels, side by side, titled with its count (``lqr: 12 of 27 runs stabilised (44 %)``); the
    figure's title counts all the runs, each drawn once, and the colour scale and legend are below the maps.
    A pure Monte-Carlo study (no axes) draws one cell per controller, holding all its samples.

    **Colours.** A cell holding one run (no samples, or one) shows its outcome: stabilised (`SUCCESS_DOC`),
    coloured by its settling time on viridis from 0 s to the run's duration; else fell (a pendulum fell, or
    the physics diverged: grey), left the rails (dark red), or held but not settled (light tan).  A cell of
    ``samples`` ≥ 2 pools the Monte-Carlo samples of its point, and shows the fraction of them stabilised on
    cividis from 0 to 1, with ``k/n`` written in it (up to 100 cells a panel); the scale, the title and a note
    say so.  Thin white lines part the cells.

    **Starts.** The paper's x̄, x̿ are marked where a run of the sweep would start from them: the states no axis
    sets are theirs, they lie on every state axis, and on the panel's values; a red star, or a red dashed line
    across a parameter the panel draws (a start holds for every plant).
    """
    dims = [_Dim(a.label, _unit(a), a.values, a) for a in sweep.axes]
    dims += [_Dim(a.label, _unit(a), a.values, None) for a in sweep.params]
    drawn, split = dims[:2], dims[2:]
    outcome, settle = _roa_outcomes(sweep, rows)
    pooled = sweep.samples > 1
    runs_per_cell = max(1, sweep.samples)
    panel_rows = len(split[0].values) if split else 1
    panel_cols = int(np.prod([len(d.values) for d in split[1:]]))
    width, height = {2: (2.8, 2.4), 1: (3.6, 0.95), 0: (1.7, 1.5)}[len(drawn)]
    height += 0.2 * (len(split) + 1) if split else 0.0  # the panel titles
    block_width, legend_height = panel_cols * width, 1.1
    fig_width = max(7.0, len(sweep.controllers) * block_width + 0.3)
    from matplotlib import colormaps
    from matplotlib.colors import Normalize, to_rgba
    from matplotlib.figure import Figure

    fig = Figure(figsize=(fig_width, panel_rows * height + 0.9 + legend_height), layout="constrained")
    maps, legend = fig.subfigures(2, 1, squeeze=False, height_ratios=[panel_rows * height + 0.9, legend_height])[:, 0]
    blocks: list[SubFigure] = list(maps.subfigures(1, len(sweep.controllers), squeeze=False, wspace=0.03)[0])
    settle_norm = Normalize(0.0, sweep.base.duration)
    start = np.asarray(next(sweep.points()).state, dtype=float)  # the states no axis sets are its
    for block, name in zip(blocks, sweep.controllers):
        mine, times = outcome[name], settle[name]
        done = int((mine == "stabilised").sum())
        block.suptitle(f"{name}: {_count(done, mine.size)}", fontsize=10)
        axes = block.subplots(panel_rows, panel_cols, sharex=True, sharey=True, squeeze=False)
        for index in itertools.product(*(range(len(d.values)) for d in split)):
            ax = axes[index[0] if split else 0, int(np.ravel_multi_index(index[1:], [len(d.values) for d in split[1:]]))
                      if len(split) > 1 else 0]
            where = (slice(None),) * len(drawn) + index
            cells, cell_settle = mine[where], times[where]  # (x, y, sample), (x, sample) or (sample,)
            stabilised = cells == "stabilised"
            if pooled:
                colours = np.asarray(colormaps[_ROA_FRACTION_CMAP](stabilised.mean(axis=-1)))
            else:
                colours = np.zeros(cells.shape[:-1] + (4,))
                for kind, (_, colour) in _ROA_OUTCOMES.items():
                    colours[cells[..., 0] == kind] = to_rgba(colour)
                ok = stabilised[..., 0]
                colours[ok] = colormaps[_ROA_SETTLE_CMAP](settle_norm(cell_settle[..., 0][ok]))
            image = _as_image(colours, len(drawn))
            extent = [*(_edges(drawn[0].values) if drawn else (0.0, 1.0)),
                      *(_edges(drawn[1].values) if len(drawn) > 1 else (0.0, 1.0))]
            ax.imshow(image, origin="lower", extent=extent, aspect="auto", interpolation="nearest")
            _cell_borders(ax, image.shape[:2], extent)
            if pooled and image.shape[0] * image.shape[1] <= 100:
                _write_fractions(ax, _as_image(stabilised.sum(axis=-1), len(drawn)), runs_per_cell, image, extent)
            if split:
                values = "; ".join(d.value(i) for d, i in zip(split, index))
                ax.set_title(f"{values}\n{_count(int(stabilised.sum()), stabilised.size)}", fontsize=8)
            _mark_paper_starts(ax, sweep, dims, index, start, extent)
        for ax in axes.flat:
            _roa_axes(ax, drawn)
        for ax in axes[-1]:
            if drawn:
                ax.set_xlabel(drawn[0].title)
        for ax in axes[:, 0]:
            if len(drawn) > 1:
                ax.set_ylabel(drawn[1].title)
    _roa_legend(legend, sweep, pooled, runs_per_cell, settle_norm, fig_width)
    total = sum(int((outcome[n] == "stabilised").sum()) for n in sweep.controllers)
    every = sum(outcome[n].size for n in sweep.controllers)
    what = (f"each cell pools {runs_per_cell} Monte-Carlo samples" if pooled else
            "one run per cell, its plant drawn as Monte-Carlo sample 0" if sweep.samples else "one run per cell")
    fig.suptitle(f"where each controller stabilises: {_count(total, every)}\n"
                 f"{sweep.base.duration:g} s runs, {what}; stabilised: within {band_text(sweep.band)} over the "
                 f"last {sweep.window:g} s", fontsize=11)
    if path is not None:  # the PNG says which sweep it maps, so the command that made it can be checked
        fig.savefig(pathlib.Path(path), dpi=110, metadata={POSTER_KEY: json.dumps(sweep.spec())})
    return fig


def _unit(axis: Axis) -> str:
    """The unit of an axis's values: that of its names (``m, rad`` if a linked axis mixes them)."""
    return ", ".join(dict.fromkeys(UNITS[name] for name in axis.names))


def _count(stabilised: int, runs: int) -> str:
    return f"{stabilised} of {runs} runs stabilised ({100 * stabilised / runs:.0f} %)"


def _roa_outcomes(sweep: SweepGrid, rows: list[dict[str, Any]]) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Per controller, each run's outcome (``stabilised``, or a key of `_ROA_OUTCOMES`) and settling time (s, NaN
    unless stabilised), shaped (axis values..., parameter values..., samples) as `Sweep.runs` orders them."""
    runs = list(sweep.points())
    if [r["key"] for r in rows] != [p.key for p in runs]:
        raise ValueError("plot_roa needs the sweep's rows, every one, in the order of the sweep's rows")
    shape = tuple(a.count for a in sweep.axes + sweep.params) + (max(1, sweep.samples),)
    per = len(rows) // len(sweep.controllers)
    kinds_of, settle = {}, {}
    for c, name in enumerate(sweep.controllers):
        mine = list(zip(rows[c * per:(c + 1) * per], runs[c * per:(c + 1) * per]))
        kinds = [outcome(row, point.plant.get("x_max", sweep.base.params.x_max)) for row, point in mine]
        kinds_of[name] = np.array(kinds, dtype=object).reshape(shape)
        times = [row["settling_time_s"] if kind == "stabilised" else None for kind, (row, _) in zip(kinds, mine)]
        settle[name] = np.array(times, dtype=float).reshape(shape)  # None → NaN
    return kinds_of, settle


def _edges(values: np.ndarray) -> tuple[float, float]:
    """The outer edges of cells centred on the evenly spaced ``values`` (first to last, so a falling axis falls)."""
    step = (values[-1] - values[0]) / (len(values) - 1) if len(values) > 1 else (0.2 * abs(values[0]) or 1.0)
    return float(values[0] - step / 2), float(values[-1] + step / 2)


def _as_image(cells: np.ndarray, drawn: int) -> np.ndarray:
    """Cells indexed (x, y, ...), (x, ...) or (...) as an image's (row = y, column = x, ...)."""
    return np.swapaxes(cells, 0, 1) if drawn == 2 else cells[None] if drawn == 1 else cells[None, None]


def _write_fractions(ax: Axes, counts: np.ndarray, n: int, image: np.ndarray, extent: list[float]) -> None:
    """``k/n`` at the centre of each pooled cell, dark on light cells and light on dark ones."""
    rows, cols = image.shape[:2]
    for r, c in itertools.product(range(rows), range(cols)):
        x = extent[0] + (c + 0.5) * (extent[1] - extent[0]) / cols
        y = extent[2] + (r + 0.5) * (extent[3] - extent[2]) / rows
        red, green, blue = image[r, c, :3]
        light = 0.299 * red + 0.587 * green + 0.114 * blue > 0.5
        ax.text(x, y, f"{counts[r, c]}/{n}", ha="center", va="center", fontsize=7 if rows * cols > 16 else 9,
                color="black" if light else "white")


def _roa_axes(ax: Axes, drawn: list[_Dim]) -> None:
    """Ticks at the cell centres of a short axis; none on an axis the panel does not draw."""
    for dim, ticks in zip(drawn, (ax.set_xticks, ax.set_yticks)):
        if len(dim.values) <= 9:
            ticks(list(dim.values), [f"{v:g}" for v in dim.values])
    if len(drawn) < 2:
        ax.set_yticks([])
    if not drawn:
        ax.set_xticks([])
    ax.tick_params(labelsize=8)


def _cell_borders(ax: Axes, shape: tuple[int, ...], extent: list[float]) -> None:
    """Thin white lines between cells (unless they are too many to see), so equal neighbours stay apart."""
    rows, cols = shape
    if cols <= 40:
        ax.vlines(np.linspace(extent[0], extent[1], cols + 1)[1:-1], extent[2], extent[3], colors="white", lw=0.6)
    if rows <= 40:
        ax.hlines(np.linspace(extent[2], extent[3], rows + 1)[1:-1], extent[0], extent[1], colors="white", lw=0.6)


def _roa_legend(strip: SubFigure, sweep: SweepGrid, pooled: bool, runs_per_cell: int, settle_norm: Normalize,
                width: float) -> None:
    """Below the maps: the colour scale and, for cells of one run, the outcomes that are not a settling time."""
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.patches import Patch

    cax = strip.add_axes((0.5 / width, 0.62, 2.8 / width, 0.16))  # 2.8 in long whatever the figure's width
    beside = (3.8 / width, 0.5)
    if pooled:
        scale = ScalarMappable(Normalize(0.0, 1.0), colormaps[_ROA_FRACTION_CMAP])
        strip.colorbar(scale, cax=cax, orientation="horizontal", label="stabilised: fraction of a cell's runs (k/n)")
        note = (f"each cell pools {runs_per_cell} Monte-Carlo samples: {', '.join(sweep.vary)} each drawn "
                f"× (1 + U(−{sweep.spread:g}, {sweep.spread:g})), and the noise seed; k/n in a cell: k of its n runs "
                f"stabilised")
        strip.text(*beside, textwrap.fill(note, 48), fontsize=8, va="center")
        return
    scale = ScalarMappable(settle_norm, colormaps[_ROA_SETTLE_CMAP])
    strip.colorbar(scale, cax=cax, orientation="horizontal", label="stabilised: settling time (s)")
    handles = [Patch(facecolor=colour, edgecolor="0.3", label=text) for text, colour in _ROA_OUTCOMES.values()]
    strip.legend(handles=handles, loc="center left", bbox_to_anchor=beside, fontsize=8, frameon=False,
                 title="one run per cell; not stabilised:", title_fontsize=8, alignment="left")


def _mark_paper_starts(ax: Axes, sweep: SweepGrid, dims: list[_Dim], index: tuple[int, ...], start: np.ndarray,
                       extent: list[float]) -> None:
    """x̄, x̿ where a run of the sweep would start from them (see `plot_roa`)."""
    set_by_axes = {name for a in sweep.axes for name in a.names}
    drawn, split = dims[:2], dims[2:]
    for label, x0 in (("x̄", paper.X_BAR), ("x̿", paper.X_BARBAR)):
        unset = [i for i, name in enumerate(STATES) if name not in set_by_axes]
        if not np.allclose(x0[unset], start[unset], rtol=0.0, atol=1e-12):
            continue  # the sweep's runs start elsewhere in the states no axis sets
        on = [_on_axis(d.axis, x0) if d.axis is not None else None for d in dims]
        if any(v is None for v, d in zip(on, dims) if d.axis is not None):
            continue  # off a (linked) state axis
        here = on[len(drawn):]
        if any(v is not None and not np.isclose(v, d.values[i], rtol=1e-9, atol=1e-12)
               for v, d, i in zip(here, split, index)):
            continue  # another panel's
        point = on[:len(drawn)]
        if not point or all(v is None for v in point):
            continue  # nothing the panel draws places it
        spans = [(extent[0], extent[1]), (extent[2], extent[3])]
        if any(v is not None and not min(s) <= v <= max(s) for v, s in zip(point, spans)):
            continue  # outside the grid
        x, y = point[0], point[1] if len(point) > 1 else 0.5
        if x is not None and y is not None:
            ax.plot([x], [y], "r*", ms=12)
            ax.annotate(label, (x, y), textcoords="offset points", xytext=(6, 6), color="red")
        elif x is not None:
            ax.axvline(x, color="red", ls="--", lw=1.2)
            ax.annotate(label, (x, 1.0), xycoords=("data", "axes fraction"), xytext=(4, -12),
                        textcoords="offset points", color="red")
        elif y is not None:
            ax.axhline(y, color="red", ls="--", lw=1.2)
            ax.annotate(label, (0.0, y), xycoords=("axes fraction", "data"), xytext=(4, 4),
                        textcoords="offset points", color="red")


def _on_axis(axis: Axis, x0: np.ndarray) -> float | None:
    """The axis value v at which state x0 lies on a linked axis (x_i = sign_i v for all its states), else None."""
    values = [sign * x0[STATES.index(name)] for name, sign in zip(axis.names, axis.signs)]
    return values[0] if np.allclose(values, values[0], atol=1e-12) else None
