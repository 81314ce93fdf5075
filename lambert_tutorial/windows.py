"""The windows of a run's budget that comparisons average its training return over: one definition for `claims`,
`tune`, the notebooks and the docs.

A window holds the logged updates with low < step <= high. The first and the last 20% of a budget of 100 updates
are updates 1-20 and 81-100, 20 updates each; the paper's multitask window, 600-800k steps, holds updates 75-99 of
8,064 steps each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SHARE = 0.2  # the share of the budget a first or last window covers


@dataclass(frozen=True)
class Window:
    low: float  # excluded
    high: float  # included
    name: str

    def holds(self, steps) -> np.ndarray:
        """Which of `steps` (an array, or one step) fall in the window."""
        steps = np.asarray(steps, dtype=float)
        return (steps > self.low) & (steps <= self.high)


def first(budget: float) -> Window:
    """The first 20% of a budget of env steps."""
    return Window(0.0, SHARE * budget, "the first 20%")


def last(budget: float) -> Window:
    """The last 20% of a budget of env steps."""
    return Window((1 - SHARE) * budget, float(budget), "the last 20%")


def whole(budget: float) -> Window:
    """Every update of a budget."""
    return Window(0.0, float(budget), "the whole budget")


PAPER = Window(600_000, 800_000, "600–800k steps")  # where the paper compares its multitask models (Fig. 4b)
