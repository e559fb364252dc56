"""The examples in the package's docstrings run as doctests (``make test``), module by module."""

import doctest
import importlib
import pkgutil

import pytest

import pdip_mj

MODULES = sorted(m.name for m in pkgutil.walk_packages(pdip_mj.__path__, "pdip_mj."))


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, verbose=False,
                             report=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {name} failed (rerun with -v)"


def test_the_docstrings_hold_examples():
    """The examples the modules' doctests run: at least the ones of the Params, band, CLI option and
    registry docstrings."""
    attempted = {name: doctest.testmod(importlib.import_module(name), report=False).attempted for name in
                 ("pdip_mj.params", "pdip_mj.trajectory", "pdip_mj.cli.common", "pdip_mj.controllers.registry")}
    assert all(attempted.values()), attempted
