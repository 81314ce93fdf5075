"""One definition of a window of the budget: the first and last 20% hold a fifth of the updates each, the paper's
600-800k its updates 75-99, and `tune`'s selection reads the same updates as `claims`."""

from pathlib import Path

import numpy as np
import pytest

from lambert_tutorial import windows
from lambert_tutorial.analysis.claims import mean_in
from lambert_tutorial.runs.tuning import run_summary

BUDGET, STEP = 806_400, 8064
UPDATES = np.arange(1, 101)


def updates_in(window):
    return UPDATES[window.holds(UPDATES * STEP)]


def test_the_first_and_last_20_percent_are_a_fifth_of_the_updates_each():
    assert list(updates_in(windows.first(BUDGET))) == list(range(1, 21))
    assert list(updates_in(windows.last(BUDGET))) == list(range(81, 101))
    assert len(updates_in(windows.whole(BUDGET))) == 100


def test_the_papers_window_holds_the_updates_between_600k_and_800k_steps():
    assert list(updates_in(windows.PAPER)) == list(range(75, 100))


def test_tune_and_claims_read_the_last_20_percent_of_a_run_alike():
    run = Path(__file__).parent.parent / "results" / "small" / "multitask" / "lambert" / "seed0"
    assert run_summary(run)["last_return"] == pytest.approx(mean_in(run, windows.last(BUDGET)), abs=1e-12)
