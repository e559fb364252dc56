"""roa.png: every run of a sweep in exactly one drawn cell, coloured as results.csv says, its axes with units.

Each sweep below is run as `pdip-mj sweep` runs it; the figure `Sweep.run` saves as roa.png is caught on its way
out of `pdip_mj.sweep.roa_map.plot_roa` and read back: each panel's image (`AxesImage` RGBA data and extent), its
title, the block and figure titles, and the axis labels.  The layout read is the one `plot_roa` documents:
dimensions are the state axes then the parameter axes; the first two are a panel's x and y, the others are named
in its title.
"""

import csv
import dataclasses
import re

import numpy as np
import pytest
from matplotlib import colormaps
from matplotlib.colors import to_rgba

from pdip_mj import Params, sweep
from pdip_mj.params import STATES, UNITS
from pdip_mj.sweep import roa_map, storage

SWEEPS = {
    "two states": dict(axes=["theta1=-0.2:0.2:3", "x1,-x2=-0.1:0.1:3"]),
    "state x parameter": dict(axes=["theta1=-0.2:0.2:3"], params=["M1=0.8:1.6:3"]),
    "three axes": dict(axes=["theta1=-0.2:0.2:3", "theta2=-0.2:0.2:3"], params=["M1=0.8:1.6:2"]),
    "one axis, Monte-Carlo": dict(axes=["theta1=-0.2:0.2:3"], samples=3, vary="M2,m1"),
    "Monte-Carlo only": dict(samples=4),
    "parameter only": dict(params=["ks=10:40:3"]),
}
DURATION = 3.0


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """name → (the sweep, the rows of its results.csv, the figure it saved as roa.png)."""
    figures, out = [], {}
    real = roa_map.plot_roa
    with pytest.MonkeyPatch.context() as patch:  # the figure each sweep saves, as storage writes it
        patch.setattr(storage, "plot_roa", lambda *args, **kwargs: figures.append(real(*args, **kwargs)))
        for name, fields in SWEEPS.items():
            folder = tmp_path_factory.mktemp("roa")
            s = sweep.Sweep.build("lqr,ofmpc", duration=DURATION, **fields)
            s.run(folder, jobs=1, progress=False)
            assert (folder / "roa.png").stat().st_size > 0
            out[name] = (s, list(csv.DictReader((folder / "results.csv").open())), figures[-1])
    assert len(figures) == len(SWEEPS)  # every sweep draws its map, with or without state axes
    return out


def _dims(s):
    """(label, unit, results.csv column, sign) of each dimension, in plot_roa's order."""
    dims = [(a.label, UNITS[a.names[0]], a.names[0], a.signs[0]) for a in s.axes]
    return dims + [(a.label, UNITS[a.names[0]], a.names[0], 1.0) for a in s.params]


def _expected(row):
    """results.csv's outcome of a row, as plot_roa's classes (x_max is the default 1 m in these sweeps)."""
    if row["success"] == "true":
        return "stabilised"
    if row["fell"] == "true":
        return "fell"
    return "rails" if float(row["max_abs_x_m"]) > Params().x_max else "held"


def _on_scale(rgba, name):
    """Where on colormap ``name`` (0 to 1, to its 1/255 steps) the colour ``rgba`` is; it must be one of its."""
    cmap = colormaps[name]
    scale = cmap(np.arange(cmap.N))
    best = np.abs(scale - rgba).sum(axis=1).argmin()
    assert np.allclose(scale[best], rgba, atol=1e-6), f"{rgba} is no colour of {name}"
    return best / (cmap.N - 1)


def _decode(rgba, pooled):
    """A drawn cell's colour read back: the fraction on the fraction scale, or an outcome and settling time."""
    if pooled:
        return _on_scale(rgba, roa_map._ROA_FRACTION_CMAP)
    for kind, (_, colour) in roa_map._ROA_OUTCOMES.items():
        if np.allclose(rgba, to_rgba(colour)):
            return kind, None
    return "stabilised", _on_scale(rgba, roa_map._ROA_SETTLE_CMAP) * DURATION


def _panel_values(title, dims):
    """The values of the dimensions a panel's title names (those past the first two)."""
    if len(dims) <= 2:
        return {}
    first = title.splitlines()[0]
    values = dict(part.split(" = ", 1) for part in first.split("; "))
    out = {}
    for label, unit, _, _ in dims[2:]:
        number, shown_unit = values[label].rsplit(" ", 1)
        assert shown_unit == unit
        out[label] = float(number)
    return out


def _cells(s, fig):
    """Every drawn cell: (controller, {dimension label: value}, colour RGBA), read from the figure."""
    dims = _dims(s)
    maps = fig.subfigs[0]
    cells = []
    for block, controller in zip(maps.subfigs, s.controllers):
        assert block.texts[0].get_text().startswith(f"{controller}: ")
        for ax in block.axes:
            assert len(ax.images) == 1
            image = ax.images[0]
            rgba = np.asarray(image.get_array())
            left, right, bottom, top = image.get_extent()
            rows, cols = rgba.shape[:2]
            fixed = _panel_values(ax.get_title(), dims)
            for r in range(rows):
                for c in range(cols):
                    at = dict(fixed)
                    if len(dims) >= 1:
                        at[dims[0][0]] = left + (c + 0.5) * (right - left) / cols
                    if len(dims) >= 2:
                        at[dims[1][0]] = bottom + (r + 0.5) * (top - bottom) / rows
                    cells.append((controller, at, rgba[r, c], ax))
    return cells


@pytest.mark.parametrize("name", SWEEPS)
def test_each_cell_is_coloured_as_results_csv_says_and_holds_its_own_runs(drawn, name):
    s, rows, fig = drawn[name]
    dims = _dims(s)
    pooled = s.samples > 1
    used = []
    kinds = set()
    for controller, at, rgba, _ in _cells(s, fig):
        mine = [i for i, row in enumerate(rows) if row["controller"] == controller and all(
            np.isclose(float(row[column]) * sign, at[label], atol=1e-9) for label, _, column, sign in dims)]
        assert len(mine) == max(1, s.samples), f"{controller} {at}: {len(mine)} runs in the cell"
        used += mine
        if pooled:
            fraction = np.mean([rows[i]["success"] == "true" for i in mine])
            assert _decode(rgba, pooled=True) == pytest.approx(fraction, abs=1 / 255)
            kinds.add(fraction)
        else:
            row = rows[mine[0]]
            kind, settle = _decode(rgba, pooled=False)
            assert kind == _expected(row), f"{controller} {at}"
            if kind == "stabilised":
                assert settle == pytest.approx(float(row["settling_time_s"]), abs=DURATION / 255)
            kinds.add(kind)
    assert sorted(used) == list(range(len(rows)))  # every run in exactly one cell: none pooled away, none twice
    if name in ("two states", "state x parameter", "three axes", "one axis, Monte-Carlo"):
        assert len(kinds) >= 2, f"{name}: one colour class only, the sweep tests little"


def test_the_three_axis_sweep_tells_a_pooled_map_from_a_split_one(drawn):
    """Some start ends differently at M1 = 0.8 kg and 1.6 kg: a map pooling M1 (the old one drew 9 cells for 27
    runs, coloured if any succeeded) would fail the test above."""
    _, rows, _ = drawn["three axes"]
    by_start = {}
    for row in rows:
        by_start.setdefault((row["controller"], row["theta1"], row["theta2"]), set()).add(_expected(row))
    assert any(len(kinds) > 1 for kinds in by_start.values())


@pytest.mark.parametrize("name", SWEEPS)
def test_titles_count_the_runs_of_results_csv(drawn, name):
    s, rows, fig = drawn[name]

    def counts(text):
        match = re.search(r"(\d+) of (\d+) runs stabilised \((\d+) %\)", text)
        assert match, text
        done, runs, percent = map(int, match.groups())
        assert percent == round(100 * done / runs)
        return done, runs

    assert counts(fig.texts[0].get_text()) == (sum(r["success"] == "true" for r in rows), len(rows))
    for block, controller in zip(fig.subfigs[0].subfigs, s.controllers):
        mine = [r for r in rows if r["controller"] == controller]
        assert counts(block.texts[0].get_text()) == (sum(r["success"] == "true" for r in mine), len(mine))
    if s.samples > 1:
        assert f"each cell pools {s.samples} Monte-Carlo samples" in fig.texts[0].get_text()
    dims = _dims(s)
    if len(dims) > 2:  # a panel's title counts the runs its cells hold
        for controller, block in zip(s.controllers, fig.subfigs[0].subfigs):
            for ax in block.axes:
                fixed = _panel_values(ax.get_title(), dims)
                mine = [r for r in rows if r["controller"] == controller and all(
                    np.isclose(float(r[column]), fixed[label]) for label, _, column, _ in dims[2:])]
                assert counts(ax.get_title()) == (sum(r["success"] == "true" for r in mine), len(mine))


@pytest.mark.parametrize("name", SWEEPS)
def test_every_axis_label_carries_its_unit(drawn, name):
    s, _, fig = drawn[name]
    dims = _dims(s)
    for block in fig.subfigs[0].subfigs:
        xlabels = {ax.get_xlabel() for ax in block.axes} - {""}
        ylabels = {ax.get_ylabel() for ax in block.axes} - {""}
        assert xlabels == ({f"{dims[0][0]} ({dims[0][1]})"} if dims else set())
        assert ylabels == ({f"{dims[1][0]} ({dims[1][1]})"} if len(dims) > 1 else set())
    for ax in fig.get_axes():
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            assert not label or re.search(r"\([^()]+\)$", label), label


def test_units_cover_every_state_and_parameter():
    """Every name an axis can set has its unit: the states, the Params fields, the rig's effects and the
    controllers' delay."""
    fields = {f.name for f in dataclasses.fields(Params)}
    assert set(UNITS) == set(STATES) | fields | set(sweep.RIG_AXES) | set(sweep.CONTROLLER_AXES)
    assert UNITS["input_delay"] == UNITS["delay"] == "s" and UNITS["force_noise_std"] == "N"
    assert UNITS["theta1_dot"] == "rad/s" and UNITS["ks"] == "N/m" and UNITS["v1"] == "N·m·s/rad"


def test_outcome_colours_are_apart_from_each_other_and_from_the_settling_scale():
    colours = [np.array(to_rgba(c)) for _, c in roa_map._ROA_OUTCOMES.values()]
    scale = colormaps[roa_map._ROA_SETTLE_CMAP](np.linspace(0, 1, 256))
    for i, colour in enumerate(colours):
        assert np.abs(scale - colour)[:, :3].sum(axis=1).min() > 0.2
        assert all(np.abs(colour - other).sum() > 0.2 for other in colours[i + 1:])
