"""docs/scorecard.md states the protocol's constants as `pdip_mj.scorecard.protocol` holds them: each criterion's row of
its tables (normalising constants, weights, ranges), the version, the seeds, the push and the delay told."""

import pathlib
import re

from pdip_mj.scorecard import PROTOCOL_VERSION
from pdip_mj.scorecard import leaderboard as lb
from pdip_mj.scorecard import protocol as P

PAGE = (pathlib.Path(__file__).resolve().parents[2] / "docs" / "scorecard.md").read_text()


def _row(name: str) -> list[str]:
    """The cells of the table row of criterion ``name`` (a row starting ``| `name` |``)."""
    lines = [line for line in PAGE.splitlines() if line.startswith(f"| `{name}` |")]
    assert len(lines) == 1, name
    return [cell.strip() for cell in re.split(r"(?<!\\)\|", lines[0])[1:-1]]


def test_the_tables_are_the_protocols_constants():
    assert list(P.PERFORMANCE) == [name for name in P.PERFORMANCE if _row(name)]
    for name in P.PERFORMANCE_WEIGHTS:
        cells = _row(name)
        assert [float(c) for c in cells[2:]] == [P.NORMALISATION["balance"][name], P.NORMALISATION["swingup"][name],
                                                 P.PERFORMANCE_WEIGHTS[name]], name
    for name in P.ROBUSTNESS:
        first, last = P.SCALE_RANGE if name == "model" else P.RIG_RANGES[name][1:]
        assert [float(c) for c in _row(name)[2:]] == [first, last, P.ROBUSTNESS_WEIGHTS[name]], name
    assert " ".join(p for p in P.MODEL_PARAMETERS if not p.startswith(("Fc", "Tc"))) in _row("model")[1]
    assert sum(P.PERFORMANCE_WEIGHTS.values()) == 1.0 and sum(P.ROBUSTNESS_WEIGHTS.values()) == 1.0


def test_the_pages_numbers_are_the_protocols():
    assert f"## The protocol (version {PROTOCOL_VERSION})" in PAGE
    assert P.RANDOM_SEEDS == tuple(range(1, 9)) and "with the seeds 1 … 8" in PAGE
    assert (P.PUSH.magnitude, P.PUSH.kind) == ((0.5, 0.0, 0.0, 0.0), "constant") and "a push of 0.5 N on cart 1" in PAGE
    assert P.ROBUSTNESS_SEED == 0 and "seed 0 for its sensor and force noise" in PAGE
    assert lb.DELAY_TOLD == 0.05 and "`robust` with `--option delay=0.05`" in PAGE
