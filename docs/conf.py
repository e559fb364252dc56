"""Sphinx configuration of the pdip-mj documentation (`make docs`): MyST pages, the executed example gallery,
the API from the docstrings with links to the source, and the tables generated from the code (`_ext/pdip_docs.py`).

The build needs no network: the theme, MathJax-free pages (the maths is Unicode text, as in the docstrings) and
the gallery's own outputs are all local.
"""

import pathlib
import shutil
import sys

DOCS = pathlib.Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS / "_ext"))

import pdip_mj  # noqa: E402

project = "pdip-mj"
author = "The pdip-mj authors"
copyright = "the pdip-mj authors, Apache-2.0"
release = version = pdip_mj.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "sphinx.ext.doctest",
    "sphinx_gallery.gen_gallery",
    "pdip_docs",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build"]
root_doc = "index"
# Quotes and ellipses made typographic, dashes never: "--samples" in a flag's help stays two hyphens.
smartquotes_action = "qe"

# The docstrings write `name` for a reference, as this project always has: resolved where Sphinx knows the name,
# shown as code where it does not (a number type, a parameter).
default_role = "py:obj"
myst_enable_extensions = ["colon_fence", "deflist"]
html_math_renderer = "source"
myst_heading_anchors = 3

autosummary_generate = True
autosummary_imported_members = False
# Each name documented where it is defined: a package's page lists its modules, not the names it re-exports.
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True,
                           "member-order": "bysource", "ignore-module-all": True}
napoleon_google_docstring = True
napoleon_numpy_docstring = False
autodoc_typehints = "description"
autodoc_typehints_format = "short"
autodoc_preserve_defaults = True
# The package maps controllers/ to pdip_mj.controllers; the source links follow the import names.
viewcode_line_numbers = True
viewcode_follow_imported_members = False

# make docs-linkcheck (external links; needs the network, so CI does not run it)
linkcheck_timeout = 15
linkcheck_retries = 1

html_theme = "furo"
html_title = f"pdip-mj {release}"
html_static_path: list[str] = []
html_show_sourcelink = False
html_last_updated_fmt = None

# The gallery runs a scratch copy of examples/, so its outputs (videos, sweep folders) never land in the checkout;
# each example is run by the tests too (tests/test_examples.py), as a user runs it.
_SCRATCH = DOCS / "_build" / "examples-src"
if _SCRATCH.exists():
    shutil.rmtree(_SCRATCH)
shutil.copytree(ROOT / "examples", _SCRATCH, ignore=shutil.ignore_patterns("__pycache__", "*.mp4", "*.png", "*_out"))

sphinx_gallery_conf = {
    "examples_dirs": str(_SCRATCH),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/",  # run every example, not only plot_*.py
    "ignore_pattern": r"__init__\.py",
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "show_memory": False,
    "matplotlib_animations": False,
    "image_scrapers": ("pdip_docs", "matplotlib"),  # those pdip_mj.plots returns (before pyplot's are closed), pyplot's
    "abort_on_example_error": True,
    "plot_gallery": "True",
    "min_reported_time": 0,
    # its timing pages load scripts from the network; each example's page still gives its running time
    "write_computation_times": False,
}
