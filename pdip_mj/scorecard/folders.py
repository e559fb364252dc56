"""A scorecard's folder: its marker (scorecard.json, or scorecards.json for a folder of several), which names
what the folder holds and the pdip-mj and protocol versions that made it, and its finished runs (runs.jsonl),
reused only when made by this pdip-mj and protocol version."""

from __future__ import annotations

import json
import pathlib
from typing import Any

from pdip_mj import version
from pdip_mj.errors import InputError
from pdip_mj.output_folders import check_kind, writable_dir
from pdip_mj.scorecard.protocol import PROTOCOL_VERSION
from pdip_mj.scorecard.runs import METRICS

__all__ = ["check_marker", "read_log", "write_marker"]

#: The version of the folders' marker files.
_MARKER_FORMAT = 1


def check_marker(out: pathlib.Path, marker: str, contents: dict[str, Any], what: str) -> None:
    """An `InputError` unless ``out`` can hold ``what`` (new, empty, or holding the same; of another pdip-mj or
    protocol version too, whose runs are then computed again)."""
    check_kind(out, marker)
    path = out / marker
    if not path.exists():
        return
    try:
        held = json.loads(path.read_text())
        assert isinstance(held, dict)
    except (OSError, ValueError, AssertionError):
        raise InputError(f"{str(path)!r} is not a pdip-mj marker; use another folder") from None
    mine = {k: v for k, v in held.items() if k not in ("format", "pdip_mj", "protocol")}
    if mine != json.loads(json.dumps(contents)):
        raise InputError(f"{str(out)!r} holds {what} of {_describe(held)}; use another folder (or the same command "
                         "as before, to resume it)")


def _describe(held: dict[str, Any]) -> str:
    card = held.get("card")
    if isinstance(card, dict):
        return f"{card.get('controller')!r} on {card.get('task')!r}" + (
            f" (preset {card['preset']})" if card.get("preset") else "") + (" with other settings" if card.get(
                "options") or card.get("observer") else "")
    return "other controllers"


def write_marker(out: pathlib.Path, marker: str, contents: dict[str, Any], stale: dict[str, set[str]]) -> None:
    """Mark ``out`` as holding ``contents``, with this pdip-mj and protocol version; a marker of other versions
    replaced is recorded in ``stale`` (folder → what made it), for the one warning line."""
    out = writable_dir(out)
    path = out / marker
    if path.exists():
        held = json.loads(path.read_text())
        if (held.get("pdip_mj"), held.get("protocol")) != (version.__version__, PROTOCOL_VERSION):
            stale.setdefault(str(out), set()).add(_made_by(held.get("pdip_mj"), held.get("protocol")))
    path.write_text(json.dumps({"format": _MARKER_FORMAT, "pdip_mj": version.__version__,
                                "protocol": PROTOCOL_VERSION, **contents}, indent=2) + "\n")


def _made_by(package: Any, protocol: Any) -> str:
    return f"pdip-mj {package} (scorecard protocol {protocol})"


#: A runs.jsonl row's fields and their JSON types (None: null).
_NUMBER = (int, float, type(None))
_ROW_TYPES: dict[str, tuple[type, ...]] = {"key": (str,), "pdip_mj": (str,), "protocol": (int,), "success": (bool,),
                                           "fell": (bool,), "error": (str, type(None)), "wall_s": (int, float),
                                           **{name: _NUMBER for name in METRICS}}


def read_log(path: pathlib.Path) -> tuple[dict[str, dict], set[str]]:
    """(key → row of runs.jsonl made by this pdip-mj and protocol version; the other versions it holds).  A line
    cut short by a kill, or not a row, is skipped (that run is simply redone)."""
    rows: dict[str, dict] = {}
    others: set[str] = set()
    if not path.exists():
        return rows, others
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except ValueError:
            continue
        if not isinstance(row, dict) or not all(
                name in row and isinstance(row[name], types) and not (isinstance(row[name], bool) and bool not in types)
                for name, types in _ROW_TYPES.items()):
            continue
        if (row["pdip_mj"], row["protocol"]) == (version.__version__, PROTOCOL_VERSION):
            rows[row["key"]] = row
        else:
            others.add(_made_by(row["pdip_mj"], row["protocol"]))
    return rows, others
