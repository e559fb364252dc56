"""
Score your controller
=====================

A scorecard scores a controller's performance and robustness by a fixed protocol (:doc:`/scorecard`), so that
any two controllers' numbers compare. The standard protocol runs about 1,000 runs of 10 s (a minute or two for
the OfMPC on 2 cores); ``QUICK`` (3 values a criterion, one random start) is a first look in seconds, and its
card says it is not the standard one. Here the naive PD of :doc:`plugin_controller`, scored beside the
saturated LQR. The command line does the same for a ``module:Class`` of yours::

    pdip-mj score mymodule:PD --task balance --out pd-card --jobs 2
"""

import numpy as np

import pdip_mj
from pdip_mj.scorecard import QUICK
from pdip_mj.scorecard.plot import plot_card


class PD:
    """A naive decoupled PD on each pendulum angle (a baseline, not a design)."""

    name, label = "pd", "PD"

    def reset(self):
        pass

    def __call__(self, time_step):
        theta = time_step.observation["position"][[1, 3]]
        omega = time_step.observation["velocity"][[1, 3]]
        return np.clip(-(60.0 * theta + 8.0 * omega), -5, 5)


cards = [pdip_mj.score(PD(), task="balance", protocol=QUICK), pdip_mj.score("lqr", task="balance", protocol=QUICK)]
for card in cards:
    print(f"{card.label}: overall {card.overall:.3f}, performance {card.performance:.3f}, "
          f"robustness {card.robustness:.3f}")

# %%
# Each criterion's score, in [0, 1]. A run succeeds only if it settles within 1 cm / 0.01 rad; the PD never
# brings its carts back, so it succeeds nowhere and scores 0 on every criterion, however gentle its forces.
for name, value in cards[0].scores().items():
    print(f"{name:>18}: PD {value:.3f}, LQR {cards[1].scores()[name]:.3f}")

# %%
# score.png draws the card's bars beside the committed leaderboard's (:doc:`/leaderboard`).
figure = plot_card(cards[0])
