"""mypy on the package as it installs: every file of every package in pyproject's [tool.setuptools], each
under its installed module name.

pyproject maps ``pdip_mj.controllers`` to ``controllers/`` and ``pdip_mj.models`` to ``models/``
(setuptools ``package-dir``).  mypy names a file by its folder (``controllers/base.py`` would be the
top-level module ``controllers.base``) and cannot see the editable install's import hook, so
``mypy -p pdip_mj`` would skip those folders and take ``pdip_mj.controllers`` for a missing import.  This
script reads the packages and the mapping from pyproject.toml and hands mypy's build the files with their
module names; the configuration is pyproject's [tool.mypy], and mypy options on the command line pass
through (``--verbose`` lists each file with its module name).  Exit status 1 if mypy reports an error.

Usage: python .ci/typecheck.py [mypy options]
"""

from __future__ import annotations

import os
import pathlib
import sys
import tomllib

from mypy import build, util
from mypy.errors import CompileError
from mypy.fscache import FileSystemCache
from mypy.main import process_options
from mypy.modulefinder import BuildSource

ROOT = pathlib.Path(__file__).resolve().parents[1]


def package_sources(root: pathlib.Path = ROOT) -> list[BuildSource]:
    """A `BuildSource` per ``.py`` file of each package in pyproject, named by setuptools' ``package-dir``."""
    setuptools = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    mapping = setuptools.get("package-dir", {})
    sources = []
    for package in setuptools["packages"]:
        parts = package.split(".")
        # As setuptools resolves it: the longest mapped prefix ("" maps the root) gives the folder, the rest
        # of the name its subfolders.
        cut = max((n for n in range(1, len(parts) + 1) if ".".join(parts[:n]) in mapping), default=0)
        folder = root / mapping.get(".".join(parts[:cut]), "") / pathlib.Path(*parts[cut:])
        for path in sorted(folder.glob("*.py")):
            module = package if path.stem == "__init__" else f"{package}.{path.stem}"
            sources.append(BuildSource(str(path.relative_to(root)), module, None, str(root)))
    return sources


def main(args: list[str]) -> int:
    os.chdir(ROOT)  # mypy reports the paths relative to the checkout, and finds pyproject's [tool.mypy] here
    sources = package_sources()
    fscache = FileSystemCache()
    _, options = process_options(args, require_targets=False, fscache=fscache)
    if options.verbosity:
        for source in sources:
            print(f"{source.path}: {source.module}", file=sys.stderr)
    try:
        messages = build.build(sources, options, fscache=fscache).errors
    except CompileError as error:  # a blocking error (a syntax error, say): mypy stops at it
        messages = error.messages
    for message in messages:
        print(message)
    errors, _, files = util.count_stats(messages)
    if errors:
        print(f"Found {errors} error{'s' * (errors != 1)} in {files} file{'s' * (files != 1)} "
              f"(checked {len(sources)} source files)")
        return 1
    print(f"Success: no issues found in {len(sources)} source files")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
