"""The committed leaderboard's data, ``pdip_mj/scorecard/leaderboard.json`` (package data, written by ``make
leaderboard``): read as data (`committed`), never run; see `pdip_mj.scorecard.leaderboard`."""

from __future__ import annotations

import importlib.resources
import json
from typing import Any

from pdip_mj.errors import InputError
from pdip_mj.scorecard.card import Scorecard

__all__ = ["BOARD_FORMAT", "DATA", "committed", "committed_cards", "read_board"]

#: The file's name in the package.
DATA = "leaderboard.json"
#: The version of leaderboard.json's format.
BOARD_FORMAT = 1


def read_board(text: str) -> dict[str, Any]:
    """A leaderboard.json's data, checked: {"format", "protocol", "pdip_mj", "tasks": {task: [row, ...]}}, each row
    {"rank", "entry", "command", "card"} with ``card`` a `Scorecard` dict; else an `InputError`."""
    try:
        data = json.loads(text)
        assert isinstance(data, dict) and data.get("format") == BOARD_FORMAT
        for rows in data["tasks"].values():
            for row in rows:
                Scorecard.from_dict(row["card"])
                assert isinstance(row["command"], str) and isinstance(row["entry"], str)
    except (ValueError, KeyError, TypeError, AttributeError, AssertionError):
        raise InputError("this is not a pdip-mj leaderboard (leaderboard.json)") from None
    return dict(data)


def committed() -> dict[str, Any] | None:
    """The leaderboard committed with this package, or None if it has none (yet)."""
    resource = importlib.resources.files("pdip_mj.scorecard").joinpath(DATA)
    if not resource.is_file():
        return None
    return read_board(resource.read_text())


def committed_cards(task: str) -> list[Scorecard]:
    """The committed leaderboard's cards of ``task``, ranked (empty without one)."""
    board = committed()
    if board is None:
        return []
    return [Scorecard.from_dict(row["card"]) for row in board["tasks"].get(task, [])]
