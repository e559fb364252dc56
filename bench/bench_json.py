"""What a bench measured, as the documentation shows it: ``docs/bench/NAME.json`` holds the bench's tables (headers
and rows, the numbers already formatted as the bench prints them) with where they were measured: the commit (and
whether the work tree had changes), the date, the machine and the versions.  The documentation's ``bench-table``
directive renders them (docs/_ext/pdip_docs.py), so a page shows only numbers its bench produced.
"""

from __future__ import annotations

import datetime
import json
import os
import pathlib
import platform
import subprocess
from importlib import metadata

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "bench"
#: The packages whose versions a measurement records.
PACKAGES = ("pdip-mj", "mujoco", "dm-control", "numpy", "scipy", "daqp", "osqp", "casadi", "do-mpc")


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()


def measured() -> dict:
    """Where and when this process measures: commit, date, machine, load, versions of the packages installed."""
    dirty = bool(_git("status", "--porcelain", "--untracked-files=no"))
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return {"commit": _git("rev-parse", "--short", "HEAD") + (" (with local changes)" if dirty else ""),
            "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at the "
                       f"end",
            "versions": versions}


def write(name: str, bench: str, tables: dict[str, dict]) -> pathlib.Path:
    """``docs/bench/<name>.json``: ``tables`` ({key: {"headers": [...], "rows": [[...], ...]}}) measured by
    ``bench`` (its path from the repository root), with `measured`."""
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"{name}.json"
    path.write_text(json.dumps({"bench": bench, "measured": measured(), "tables": tables}, indent=1,
                               ensure_ascii=False) + "\n")
    print(f"wrote {path.relative_to(ROOT)}")
    return path
