"""What became of one run of a sweep: the columns of results.csv after its inputs (`OUTCOMES`), and the one
outcome each run counts as (`outcome`), which the summary counts and the map colours."""

from __future__ import annotations

from typing import Any

__all__ = ["OUTCOMES", "OUTCOME_NAMES", "outcome", "text"]

#: Outcome columns of results.csv, after the inputs: ``success`` is the sweep's verdict (its band and hold),
#: ``success_1cm_1s`` the default one (`pdip_mj.trajectory.SUCCESS_DOC`) of the same run; ``settling_time_s`` is for
#: the sweep's band.
OUTCOMES = ("success", "success_1cm_1s", "settling_time_s", "fell", "fell_at_s", "off_rails_at_s", "fallbacks",
            "max_abs_u_N", "max_abs_x_m")
#: Each `outcome` as the sweep's summary counts it: every run in exactly one.
OUTCOME_NAMES = {"stabilised": "stabilised", "fell": "fell", "rails": "off_rails", "held": "held"}


def outcome(row: dict[str, Any], x_max: float) -> str:
    """A run's outcome: stabilised; else fell (a pendulum fell, or the physics diverged); else left the rails;
    else held, not settled."""
    if row["success"]:
        return "stabilised"
    if row["fell"]:
        return "fell"
    if row["max_abs_x_m"] is not None and row["max_abs_x_m"] > x_max:
        return "rails"
    return "held"


def text(value: Any) -> str:
    """Deterministic CSV text: shortest round-trip floats, true/false, empty for None."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)
