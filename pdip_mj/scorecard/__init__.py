r"""Scorecards: one command scores any controller's performance and robustness by a fixed, versioned protocol
(`PROTOCOL_VERSION`), and the built-in controllers' cards make a leaderboard (`pdip_mj.scorecard.leaderboard`) that
anyone's controller joins by running the same command.  The protocol, its criteria, normalising constants and
weights, the outputs and how a plug-in joins: docs/scorecard.md; the constants: `pdip_mj.scorecard.protocol`.

::

    pdip-mj score ofmpc --preset robust --task balance --out card --jobs 2
    pdip-mj score mymodule:MyController --task balance --out mine --jobs 2    # PYTHONPATH=. for a local module

    card = pdip_mj.score("ofmpc", task="balance", preset="robust", jobs=2)    # a Scorecard
    card.overall, card.performance, card.robustness, card.criterion("delay").curve
"""

from pdip_mj.scorecard.card import Criterion, Part, Scorecard
from pdip_mj.scorecard.files import read_card
from pdip_mj.scorecard.protocol import PROTOCOL_VERSION, QUICK, STANDARD, Case, Protocol, cases
from pdip_mj.scorecard.scoring import Entry, score, score_many

__all__ = ["PROTOCOL_VERSION", "QUICK", "STANDARD", "Case", "Criterion", "Entry", "Part", "Protocol", "Scorecard",
           "cases", "read_card", "score", "score_many"]
