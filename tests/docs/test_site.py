"""The built documentation site (``make docs`` builds it, then runs these, marked ``docs``): its pages load in a
real browser offline, its internal links resolve, every public function, controller option and CLI flag is on
it, and each gallery example ran within its budget.

The docs extra's packages (Sphinx, docutils, Playwright) are imported in the tests that use them, so that
``make test``, whose venv may not have them, still collects this file (and deselects it)."""

import argparse
import html.parser
import importlib
import inspect
import os
import pathlib
import pkgutil
import re
import shutil
import urllib.parse

import pytest

import pdip_mj
from pdip_mj import controllers
from pdip_mj.cli import build_parser
from pdip_mj.cli.listing import option_rows

pytestmark = pytest.mark.docs

ROOT = pathlib.Path(__file__).resolve().parents[2]
SITE = ROOT / "docs" / "_build" / "html"
SCREENSHOTS = ROOT / "docs" / "_build" / "screenshots"
#: The longest a gallery example may take to run, s.
EXAMPLE_BUDGET_S = 30.0
#: The pages opened in the browser: the home page, a controller's, a gallery example's; each with text it shows.
PAGES = {"index.html": "parallel-type double inverted pendulum",
         "controllers/ofmpc.html": "velocity-form offset-free MPC",
         "auto_examples/simulate_and_plot.html": "Reproduce Figs. 4–5"}


@pytest.fixture(scope="module")
def site() -> pathlib.Path:
    assert (SITE / "index.html").is_file(), f"no site in {SITE}: make docs builds it, then runs these tests"
    return SITE


class _Page(html.parser.HTMLParser):
    """The ids a page defines and the links (href, src) it makes."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: set[str] = set()
        self.links: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for key, value in attrs:
            if key in ("id", "name") and value:
                self.ids.add(value)
            if key in ("href", "src") and value:
                self.links.append(value)


def _parse(path: pathlib.Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


@pytest.mark.parametrize("page", list(PAGES))
def test_the_page_loads_in_chromium_offline(site, page):
    """Headless Chromium (Debian's, through Playwright) opens the page from disk with the network off: no request
    fails, none leaves the machine, the console logs no error; a screenshot is written for a person to look at."""
    from playwright.sync_api import sync_playwright

    chromium = os.environ.get("PDIP_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    assert chromium, "headless Chromium is needed: apt-get install chromium (.ci/run installs it)"
    problems: list[str] = []
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        context = browser.new_context(offline=True, viewport={"width": 1280, "height": 900})
        tab = context.new_page()
        tab.on("console", lambda m: problems.append(f"console {m.type}: {m.text}") if m.type == "error" else None)
        tab.on("pageerror", lambda e: problems.append(f"page error: {e}"))
        tab.on("requestfailed", lambda r: problems.append(f"failed: {r.url} {r.failure}"))

        def local_only(route):
            if route.request.url.startswith(("file://", "data:")):
                route.continue_()
            else:
                problems.append(f"left the machine: {route.request.url}")
                route.abort()

        tab.route("**/*", local_only)
        tab.goto((site / page).as_uri(), wait_until="load")
        tab.wait_for_load_state("networkidle")
        text = tab.inner_text("body")
        tab.screenshot(path=str(SCREENSHOTS / (page.replace("/", "_").removesuffix(".html") + ".png")),
                       full_page=False)
        browser.close()
    assert not problems, "\n".join(problems)
    assert PAGES[page] in text


def test_internal_links_resolve(site):
    """Every local href and src of every page names a file of the site, and its #fragment an id on that page."""
    pages = {path: _parse(path) for path in site.rglob("*.html")}
    broken = []
    for path, page in pages.items():
        for link in page.links:
            parts = urllib.parse.urlsplit(link)
            if parts.scheme or link.startswith("//"):
                continue
            target = (path.parent / urllib.parse.unquote(parts.path)).resolve() if parts.path else path
            if target.is_dir():
                target = target / "index.html"
            if not target.exists():
                broken.append(f"{path.relative_to(site)}: {link}")
            elif parts.fragment and target.suffix == ".html":
                ids = pages[target].ids if target in pages else _parse(target).ids
                if urllib.parse.unquote(parts.fragment) not in ids:
                    broken.append(f"{path.relative_to(site)}: {link} (no such anchor)")
    assert len(pages) > 50
    assert not broken, "\n".join(broken[:50])


def _public(module):
    """(name, object) of each public function and class a module defines (in its ``__all__``, or else every
    name without an underscore)."""
    names = getattr(module, "__all__", [n for n in vars(module) if not n.startswith("_")])
    for name in names:
        obj = getattr(module, name)
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == module.__name__:
            yield name, obj


def test_every_public_function_and_class_is_documented(site):
    from sphinx.util.inventory import InventoryFile

    inventory = InventoryFile.load((site / "objects.inv").open("rb"), "", os.path.join)
    documented = {name for kind in ("py:function", "py:class", "py:exception") for name in inventory.get(kind, {})}
    modules = [importlib.import_module(m.name) for m in pkgutil.walk_packages(pdip_mj.__path__, "pdip_mj.")]
    missing = [f"{module.__name__}.{name}" for module in modules for name, _ in _public(module)
               if f"{module.__name__}.{name}" not in documented]
    assert len(documented) > 100
    assert not missing, missing


def _controller_pages(site) -> set[str]:
    ids: set[str] = set()
    for path in [*(site / "controllers").glob("*.html"), site / "comparison.html"]:
        ids |= _parse(path).ids
    return ids


def test_every_controller_option_is_documented(site):
    """Each registered controller's options, as ``pdip-mj controllers`` lists them, in its page's table (the
    disturbance form's too)."""
    from docutils import nodes

    ids = _controller_pages(site)
    wanted = [(name, None) for name in controllers.available()] + [("ofmpc", "disturbance")]
    missing = [f"{name}{'/' + form if form else ''}: {option}" for name, form in wanted
               for option, _, _ in option_rows(name, form)
               if nodes.make_id(f"option-{name}-{form}-{option}" if form else f"option-{name}-{option}") not in ids]
    assert not missing, missing


def test_every_cli_flag_is_documented(site):
    from docutils import nodes

    ids = _parse(site / "cli.html").ids
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    flags = [(name, (a.option_strings or [a.dest])[-1]) for name, command in sub.choices.items()
             for a in command._actions if not isinstance(a, argparse._HelpAction)]
    missing = [f"pdip-mj {name} {flag}" for name, flag in flags if nodes.make_id(f"cli-{name}-{flag}") not in ids]
    assert len(flags) > 100
    assert not missing, missing
    text = (site / "cli.html").read_text()
    dashed = sorted({flag for _, flag in flags if flag.startswith("--") and f"\u2013{flag[2:]}" in text})
    assert not dashed, f"flags shown with a typographic dash: {dashed}"


def test_every_gallery_page_shows_a_figure(site):
    """Each example's page shows what it drew (pyplot's figures and those `pdip_mj.plots` returns), from files of
    the site."""
    blank = []
    for path in (site / "auto_examples").glob("*.html"):
        if path.name == "index.html":
            continue
        images = re.findall(r'<img src="([^"]+)"[^>]*class\s*=\s*"sphx-glr-(?:single|multi)-img"', path.read_text())
        if not images or not all((path.parent / src).is_file() for src in images):
            blank.append(path.name)
    assert not blank, blank


def test_every_gallery_example_ran_within_its_budget(site):
    """Each script of examples/ ran, none for longer than the budget: the time sphinx-gallery wrote on its page."""
    times = {}
    for path in (ROOT / "docs" / "auto_examples").glob("*.rst"):
        found = re.search(r"Total running time of the script:\*\* \((\d+) minutes ([\d.]+) seconds\)", path.read_text())
        if found:
            times[path.stem + ".py"] = int(found[1]) * 60 + float(found[2])
    assert set(times) == {p.name for p in (ROOT / "examples").glob("*.py")}
    slow = {name: t for name, t in times.items() if t > EXAMPLE_BUDGET_S}
    assert not slow, slow
