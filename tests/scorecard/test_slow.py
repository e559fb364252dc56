"""The floors on the standard protocol itself (about 1.5 min each on one core): deselected by default, run by
`make test-slow` and CI."""

import pytest

from pdip_mj.scorecard import STANDARD, score


@pytest.mark.slow
@pytest.mark.parametrize("task", ["balance", "swingup"])
def test_a_controller_that_always_returns_zero_scores_zero_on_the_standard_protocol(task):
    """All 16 scores 0 over the 975 distinct runs of the balance card (974 of the swing-up's): measured."""
    card = score("tests.zero_controller:Zero", task, protocol=STANDARD)
    assert card.standard and set(card.scores().values()) == {0.0} and card.errors == 0
    assert card.runs == {"balance": 975, "swingup": 974}[task]
