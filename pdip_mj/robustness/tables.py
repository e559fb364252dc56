"""report.md and the summary table of a robustness report (`markdown`, `summary_table`), from report.json's
numbers; see `pdip_mj.robustness`."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from pdip_mj.params import UNITS
from pdip_mj.trajectory import as_band, band_text

__all__ = ["markdown", "summary_table"]


def _pct(k: int, n: int) -> str:
    return "–" if n == 0 else f"{100 * k / n:.1f} %"


def _table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _short_band(settings: dict) -> str:
    """The report's band in a table header: ``2 cm`` (its cart bound) when the angle bound is the same number in
    rad, else the whole band."""
    b = as_band(settings["band"])
    return f"{100 * b[0]:g} cm" if np.all(b == b[0]) else band_text(b)


def _band_words(settings: dict) -> tuple[str, str]:
    return (f"{band_text(settings['band'])} over the last {settings['hold_s']:g} s",
            "1 cm / 0.01 rad over the last 1 s")


def _mass_text(search: dict, direction: int) -> str:
    if search["holds_to"] is None:
        return "×1 does not hold"
    text = f"×{search['holds_to']:g}"
    if search["range_end"]:
        return f"{'≥' if direction > 0 else '≤'} {text} (range end)"
    return text


def _mass_detail(search: dict) -> str:
    f = search["fails"]
    if f is None:
        return "–"
    return f"×{search['fails_at']:g}: {f['stabilised']}/{f['runs']} in band, {f['fell']} fell"


def summary_table(report: dict) -> str:
    """The summary: one row per configuration (markdown)."""
    settings = report["settings"]
    rows = []
    for text, c in report["configs"].items():
        t = c["totals"]
        five, scaled = t["five"], t["scaled"]
        row = [f"`{text}`", c["label"],
               f"{_pct(five['stabilised'], five['runs'])} / {_pct(five['stabilised_1cm_1s'], five['runs'])}",
               f"{five['fell']} ({five['fell_inner']})" if five["runs"] else "–",
               f"{_pct(scaled['stabilised'], scaled['runs'])} / {_pct(scaled['stabilised_1cm_1s'], scaled['runs'])}",
               f"{scaled['fell']} ({scaled['fell_inner']})" if scaled["runs"] else "–"]
        dry = t["dry_friction"]
        row += [f"{_pct(dry['stabilised'], dry['runs'])}, {dry['fell']} fell" if dry["runs"] else "–"]
        j = c.get("joint")
        row += ([f"{_pct(j['stabilised'], j['runs'])} / {_pct(j['stabilised_1cm_1s'], j['runs'])}", str(j["fell"])]
                if j else ["–", "–"])
        m = c["mass_scale"]
        row += ["×1 does not hold" if m["up"]["holds_to"] is None else
                f"{_mass_text(m['down'], -1)} … {_mass_text(m['up'], 1)}"]
        rows.append(row)
    b = _short_band(settings)
    header = ["configuration", "controller + observer", f"one at a time, the five: in {b} / 1 cm band",
              "fell (in ×[0.7, 1.3])", f"every scaled parameter: in {b} / 1 cm", "fell (in ×[0.7, 1.3])",
              f"dry friction: in {b}", f"joint ±{100 * settings['spread']:g} %: in {b} / 1 cm", "fell",
              f"masses × s: every seed in {b}"]
    return _table(header, rows)


def markdown(report: dict) -> str:
    """report.md: the settings, the summary, then each study's tables."""
    s = report["settings"]
    wide, narrow = _band_words(s)
    x0 = ", ".join(f"{v:g}" for v in s["initial_state"][:4])
    lines = ["# Robustness report", "",
             f"`{report['command']} --out DIR`", "",
             f"Every run starts from x̿ (x1, θ1, x2, θ2 = {x0}, at rest), lasts {s['duration_s']:g} s with "
             f"{s['noise_snr_db']:g} dB noise on the measured outputs, and stops once a pendulum falls or a cart "
             "leaves the rails; each controller keeps its design model (Table I, or its preset's), only the simulated "
             "plant changes.", "",
             f"**Stabilised**: ran its whole duration, never fell, carts on the rails, and every output within "
             f"**{wide}** (the band of Figs 8–9: the report's verdict), or within {narrow} (the package "
             "default, noise-limited from x̿: ERRATA 14); both from the same runs.  **Fell**: a pendulum fell or "
             "the physics diverged.", "",
             "## Summary", "",
             f"Per configuration: the fraction of runs stabilised in each band and the falls (in parentheses: those "
             f"at scales within ×[{s['inner_range'][0]:g}, {s['inner_range'][1]:g}]).  One at a time: "
             f"{s['steps']} values × {s['seeds']} noise seeds per parameter; the five are M1, M2, m1, m2, k_s (those "
             f"of the robust presets' floors).  Joint: {s['samples']} plants.  Masses × s: the range of the grid "
             f"1 ± k·{s['mass_step']:g} (within {s['mass_range'][0]:g} … {s['mass_range'][1]:g}) over which every "
             f"scale from 1 held all {s['seeds']} seeds in the {band_text(s['band'])} band.", "",
             summary_table(report)]
    lines += ["## One parameter at a time", "",
              f"Each parameter alone, the others nominal, {s['steps']} values, {s['seeds']} noise seeds each "
              f"(seeds {s['seed']} … {s['seed'] + s['seeds'] - 1}).  Scaled parameters run nominal × "
              f"{s['scale_range'][0]:g} … {s['scale_range'][1]:g}"
              + ("; dry friction (0 in Table I, no value in the paper) runs absolute ranges, this package's choice: "
                 + ", ".join(f"{k} {v[0]:g} … {v[1]:g} {'N' if k.startswith('F') else 'N·m'}"
                             for k, v in s["absolute_ranges"].items()) if s["absolute_ranges"] else "") + "."
              + f"  Each cell: % of seeds inside the {band_text(s['band'])} band (over the last {s['hold_s']:g} s) / "
              "inside the 1 cm band (1 s); `F n`: n seeds fell; `R n`: n seeds took a cart past the rail end.", ""]
    for text, c in report["configs"].items():
        lines += [f"### `{text}`: {c['label']}", ""]
        groups: dict[tuple, list[str]] = {}
        for name, entry in c["one_at_a_time"].items():
            head = (tuple(f"×{v:g}" for v in entry["scales"]) if entry["scales"] is not None else
                    tuple(f"{v:g} {UNITS[name]}" for v in entry["values"]))
            groups.setdefault(head, []).append(name)
        for head, names in groups.items():
            rows = []
            for name in names:
                e = c["one_at_a_time"][name]
                cells = [f"{round(100 * a / n)}/{round(100 * b / n)}" + (f" F{f}" if f else "")
                         + (f" R{r}" if r else "")
                         for a, b, f, r, n in zip(e["stabilised"], e["stabilised_1cm_1s"], e["fell"], e["off_rails"],
                                                  e["runs"])]
                rows.append([name, f"{e['nominal']:g}", *cells, str(sum(e["fell"]))])
            lines += [_table(["parameter", "nominal", *head, "fell"], rows)]
        total_rows = []
        for group, title in (("five", "the five (M1, M2, m1, m2, ks)"), ("scaled", "every scaled parameter"),
                             ("dry_friction", "dry friction")):
            t = c["totals"][group]
            if t["runs"]:
                total_rows.append([title, str(t["cases"]), str(t["runs"]), _pct(t["stabilised"], t["runs"]),
                                   _pct(t["stabilised_1cm_1s"], t["runs"]), str(t["fell"]),
                                   "–" if t["fell_inner"] is None else str(t["fell_inner"]),
                                   f"{t['cases_held']}/{t['cases']}"])
        b = _short_band(s)
        lines += ["Totals:", "", _table(["parameters", "cases", "runs", f"in {b} band", "in 1 cm band", "fell",
                                          "fell in ×[0.7, 1.3]", f"cases every seed in {b}"], total_rows)]
    if s["samples"]:
        lines += ["## Joint Monte-Carlo", "",
                  f"{s['samples']} plants, each drawing {', '.join(s['joint_vary'])} as nominal × (1 + U(−"
                  f"{s['spread']:g}, {s['spread']:g})) independently, sample i with noise seed {s['seed']} + i "
                  "(`pdip-mj sweep --samples`).", "",
                  _table(["configuration", "controller + observer", "samples", f"in {_short_band(s)} band",
                          "in 1 cm band", "fell",
                          "off the rails"],
                         [[f"`{t}`", c["label"], str(c["joint"]["runs"]),
                           f"{c['joint']['stabilised']} ({_pct(c['joint']['stabilised'], c['joint']['runs'])})",
                           f"{c['joint']['stabilised_1cm_1s']} "
                           f"({_pct(c['joint']['stabilised_1cm_1s'], c['joint']['runs'])})",
                           str(c["joint"]["fell"]), str(c["joint"]["off_rails"])]
                          for t, c in report["configs"].items()])]
    lines += ["## Uniform mass scale", "",
              f"Every mass (M1, M2, m1, m2) × s, {s['seeds']} noise seeds per s, on the grid 1 ± k·{s['mass_step']:g}"
              f" within {s['mass_range'][0]:g} … {s['mass_range'][1]:g}, searched from 1 upward and downward until "
              f"a scale where not every seed is stabilised in the {band_text(s['band'])} band.  *Holds to*: every "
              "grid scale from 1 to it held every seed (one further may hold again: the search stops at the first "
              "miss).", "",
              _table(["configuration", "controller + observer", "largest s", "first miss above", "smallest s",
                      "first miss below"],
                     [[f"`{t}`", c["label"], _mass_text(c["mass_scale"]["up"], 1),
                       _mass_detail(c["mass_scale"]["up"]), _mass_text(c["mass_scale"]["down"], -1),
                       _mass_detail(c["mass_scale"]["down"])] for t, c in report["configs"].items()])]
    return "\n".join(lines)
