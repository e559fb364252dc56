"""Directives that write the documentation's tables from the code, so no page types a fact the code holds.

* ``controller-options NAME`` (``:form:``): the options of a controller, from its frozen ``Options`` dataclass
  (`pdip_mj.cli.listing.option_rows`, what ``pdip-mj controllers`` prints);
* ``controller-listing NAME``: that controller's block of ``pdip-mj controllers`` (``:presets:``: its presets'
  lines only), or ``observers`` for the observers' block;
* ``cli-reference``: every subcommand of the ``pdip-mj`` parser with its usage and flags (`pdip_mj.cli.build_parser`);
* ``summary-schema``: the keys of ``summary.json`` as a short run writes them, with their definitions
  (`pdip_mj.trajectory.SUMMARY_DOC`), and ``csv-columns`` the columns of ``trajectory.csv``
  (`pdip_mj.Trajectory.COLUMNS`);
* ``scenarios``: the named scenarios (`pdip_mj.scenarios.DESCRIPTIONS`);
* ``bench-table FILE``: a table a bench wrote as JSON (``docs/bench/*.json``: the commit, machine, versions and
  values it measured; `pdip_mj.benchjson`), with where and when it was measured.

Each builds docutils nodes itself, so it reads the same under MyST and reST.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import pathlib
import re
from typing import Any

from docutils import nodes
from docutils.parsers.rst import directives
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective

DOCS = pathlib.Path(__file__).resolve().parents[1]


def _cell(value: Any, code: bool = False) -> nodes.entry:
    entry = nodes.entry()
    text = "" if value is None else str(value)
    entry += nodes.paragraph("", "", nodes.literal(text, text) if code and text else nodes.Text(text))
    return entry


def table(headers: list[str], rows: list[list[Any]], code_columns: tuple[int, ...] = (0,),
          ids: list[str] | None = None) -> nodes.table:
    """A docutils table of ``rows`` under ``headers``; the cells of ``code_columns`` as code, each row's first
    cell given the anchor of ``ids`` where given (a row's id, so a link can name an option or a flag)."""
    tab = nodes.table(classes=["pdip-generated"])
    group = nodes.tgroup(cols=len(headers))
    tab += group
    for _ in headers:
        group += nodes.colspec(colwidth=1)
    head = nodes.thead()
    group += head
    row = nodes.row()
    for h in headers:
        row += _cell(h)
    head += row
    body = nodes.tbody()
    group += body
    for i, values in enumerate(rows):
        row = nodes.row()
        for j, value in enumerate(values):
            cell = _cell(value, j in code_columns)
            if j == 0 and ids:
                cell["ids"].append(ids[i])
            row += cell
        body += row
    return tab


class ControllerOptions(SphinxDirective):
    """The options table of a controller (``:form:``: of that form); further names are controllers that take the
    same options (``nmpc nmpc-rti``), checked, and anchored on the same rows."""

    required_arguments = 1
    optional_arguments = 3
    option_spec = {"form": directives.unchanged}

    def run(self) -> list[nodes.Node]:
        """The nodes that stand in the page for the directive (the class docstring says which)."""
        from pdip_mj.cli.listing import option_rows

        names, form = self.arguments, self.options.get("form")
        rows = option_rows(names[0], form)
        for other in names[1:]:
            if option_rows(other, form) != rows:
                raise self.error(f"{other} does not take the options of {names[0]}: give it a table of its own")
        anchors = [f"{name}-{form}" if form else name for name in names]
        tab = table(["option", "default", "what it is"], [list(r) for r in rows], (0, 1))
        for row, (option, _, _) in zip(tab.findall(nodes.row), [("", "", ""), *rows]):
            if option:
                row.children[0]["ids"].extend(nodes.make_id(f"option-{anchor}-{option}") for anchor in anchors)
        return [tab]


def listing_block(name: str) -> str:
    """Controller ``name``'s block of ``pdip-mj controllers`` (``observers``: the observers' block)."""
    from pdip_mj.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        main(["controllers"])
    blocks: dict[str, list[str]] = {}
    current = None
    for line in out.getvalue().splitlines():
        if not line.startswith(" "):
            current = line.split(":")[0].split(" ")[0]
            blocks[current] = []
        blocks[current].append(line)  # type: ignore[index]
    if name not in blocks:
        raise ValueError(f"pdip-mj controllers lists no {name!r}: {sorted(blocks)}")
    return "\n".join(blocks[name])


class ControllerListing(SphinxDirective):
    """A controller's block of ``pdip-mj controllers``, as the command prints it; ``:presets:`` leaves out its
    ``--option`` lines (the options table shows them) for what its presets set."""

    required_arguments = 1
    option_spec = {"presets": directives.flag}

    def run(self) -> list[nodes.Node]:
        """The nodes that stand in the page for the directive (the class docstring says which)."""
        lines = listing_block(self.arguments[0]).splitlines()
        if "presets" in self.options:
            lines = [lines[0], *(line for line in lines[1:] if not line.lstrip().startswith("--option "))]
        text = "$ pdip-mj controllers\n" + "\n".join(lines)
        block = nodes.literal_block(text, text)
        block["language"] = "text"
        return [block]


def _flags(action: argparse.Action) -> str:
    if not action.option_strings:
        return action.metavar or action.dest  # type: ignore[return-value]
    shown = ", ".join(action.option_strings)
    if action.nargs != 0:
        shown += f" {action.metavar or action.dest.upper()}"
    return shown


def _default(action: argparse.Action) -> str:
    if action.nargs == 0 or action.default in (None, argparse.SUPPRESS, False) or action.required:
        return "required" if action.required else ""
    return str(action.default)


class CliReference(SphinxDirective):
    """Every subcommand of ``pdip-mj``: its help, usage and a table of its flags."""

    def run(self) -> list[nodes.Node]:
        """The nodes that stand in the page for the directive (the class docstring says which)."""
        from pdip_mj.cli import build_parser

        parser = build_parser()
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        helps = {choice.dest: choice.help for choice in sub._choices_actions}
        out: list[nodes.Node] = []
        for name, command in sub.choices.items():
            section = nodes.section(ids=[f"cli-{name}"], names=[f"pdip-mj {name}"])
            section += nodes.title(f"pdip-mj {name}", f"pdip-mj {name}")
            section += nodes.paragraph("", helps.get(name) or "")
            usage = command.format_usage().strip()
            block = nodes.literal_block(usage, usage)
            block["language"] = "text"
            section += block
            if command.description:
                section += nodes.paragraph("", command.description)
            actions = [a for a in command._actions if not isinstance(a, argparse._HelpAction)]
            section += table(["flag", "default", "what it does"],
                             [[_flags(a), _default(a), (a.help or "") % {"default": a.default}
                               if "%(default)" in (a.help or "") else a.help or ""] for a in actions], (0, 1),
                             ids=[nodes.make_id(f"cli-{name}-{(a.option_strings or [a.dest])[-1]}") for a in actions])
            out.append(section)
        return out


class SummarySchema(SphinxDirective):
    """The keys of summary.json, from a run's own summary, with their definitions."""

    def run(self) -> list[nodes.Node]:
        """The nodes that stand in the page for the directive (the class docstring says which)."""
        import pdip_mj
        from pdip_mj.trajectory import SUMMARY_DOC

        summary = pdip_mj.simulate(pdip_mj.Run("lqr", initial_state=pdip_mj.paper.X_BAR, duration=0.1)).summary()
        rows = [[key, type(value).__name__ if value is not None else "null", SUMMARY_DOC.get(key, "")]
                for key, value in summary.items() if key != "definitions"]
        rows.append(["definitions", "dict", "these definitions, written into every summary.json"])
        return [table(["key", "type (this run)", "definition"], rows, (0, 1),
                      ids=[nodes.make_id(f"summary-{r[0]}") for r in rows])]


class CsvColumns(SphinxDirective):
    """The columns of trajectory.csv."""

    def run(self) -> list[nodes.Node]:
        """The nodes that stand in the page for the directive (the class docstring says which)."""
        from pdip_mj import Trajectory

        text = ",".join(Trajectory.COLUMNS)
        block = nodes.literal_block(text, text)
        block["language"] = "text"
        return [block]


class Scenarios(SphinxDirective):
    """The named scenarios."""

    def run(self) -> list[nodes.Node]:
        """The nodes that stand in the page for the directive (the class docstring says which)."""
        from pdip_mj import scenarios

        return [table(["scenario", "what it runs"], [[n, d] for n, d in scenarios.DESCRIPTIONS.items()])]


class BenchTable(SphinxDirective):
    """A table from a bench's JSON (``docs/bench/NAME.json``): ``tables[KEY]`` (``:table:``) as headers and rows,
    with the commit, machine and versions it was measured with."""

    required_arguments = 1
    option_spec = {"table": directives.unchanged_required}

    def run(self) -> list[nodes.Node]:
        """The nodes that stand in the page for the directive (the class docstring says which)."""
        path = DOCS / "bench" / self.arguments[0]
        self.env.note_dependency(str(path))
        data = json.loads(path.read_text())
        wanted = self.options["table"]
        if wanted not in data["tables"]:
            raise self.error(f"{path.name} has no table {wanted!r}: {sorted(data['tables'])}")
        tab = data["tables"][wanted]
        if any(len(row) != len(tab["headers"]) for row in tab["rows"]):
            raise self.error(f"{path.name}'s table {wanted!r} has rows of another width than its headers")
        where = data["measured"]
        versions = ", ".join(f"{k} {v}" for k, v in where["versions"].items())
        note = (f"Measured by {data['bench']} at commit {where['commit']}, {where['date']}: {where['machine']}; "
                f"{versions}. {where.get('note', '')}").strip()
        return [table(tab["headers"], tab["rows"], code_columns=()),
                nodes.paragraph("", "", nodes.emphasis(note, note))]


def _math_inline(self: Any, node: nodes.Element) -> None:
    self.body.append(self.starttag(node, "code", "", CLASS="math"))
    self.body.append(self.encode(node.astext()) + "</code>")
    raise nodes.SkipNode


def _math_block(self: Any, node: nodes.Element) -> None:
    self.body.append(self.starttag(node, "pre", "", CLASS="math"))
    self.body.append(self.encode(node.astext()) + "</pre>\n")
    raise nodes.SkipNode


def _figure_scraper(block: Any, block_vars: dict[str, Any], gallery_conf: dict[str, Any]) -> str:
    """sphinx-gallery's scraper for the figures `pdip_mj.plots` returns, which are made without pyplot (so its
    own matplotlib scraper does not see them): each new one an example holds in a variable is shown once."""
    from matplotlib.figure import Figure
    from sphinx_gallery.scrapers import figure_rst

    shown = block_vars.setdefault("pdip_figures_shown", set())
    paths = []
    for value in list(block_vars["example_globals"].values()):
        if isinstance(value, Figure) and value.canvas.manager is None and id(value) not in shown:
            shown.add(id(value))
            path = next(block_vars["image_path_iterator"])
            value.savefig(path, dpi=80)
            paths.append(path)
    return figure_rst(paths, gallery_conf["src_dir"])


def _get_sg_image_scraper() -> Any:
    """The scraper sphinx-gallery takes by this module's name (``"pdip_docs"`` in ``image_scrapers``)."""
    return _figure_scraper


_LITERAL = re.compile(r"(``.+?``)")


def _absolute_values(app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """The docstrings write |x| for an absolute value, which reST reads as a substitution: escape each bar
    outside inline literals, in place."""
    for i, line in enumerate(lines):
        if "|" in line:
            lines[i] = "".join(part if part.startswith("``") else part.replace("|", "\\|")
                               for part in _LITERAL.split(line))


def setup(app: Sphinx) -> dict[str, Any]:
    """Register the directives, the docstrings' absolute-value bars and the maths renderer."""
    app.connect("autodoc-process-docstring", _absolute_values)
    # The docstrings' few formulae shown as their source, so no page loads a maths renderer from the network.
    app.add_html_math_renderer("source", (_math_inline, None), (_math_block, None))
    for name, directive in (("controller-options", ControllerOptions), ("controller-listing", ControllerListing),
                            ("cli-reference", CliReference), ("summary-schema", SummarySchema),
                            ("csv-columns", CsvColumns), ("scenarios", Scenarios), ("bench-table", BenchTable)):
        app.add_directive(name, directive)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
