"""The decisive experiment's rules as docs/decisive.md fixed them: the pilot reads its pair's level only, and the
primary endpoint pairs by seed, over 600–800k steps, the runs that have passed the window."""

import shutil

import numpy as np
import pytest

from lambert_tutorial import intervals
from lambert_tutorial.analysis.decisive import Endpoint, pilot_levels, pilot_pick, primary_endpoint
from tests.test_analysis_claims import fake_run

UPDATES = 100  # of 8,064 steps: the window 600–800k holds updates 75–99


def flat(level, updates=UPDATES, dip=0.0):
    """A return of `level` at every update, `dip` lower inside 600–800k steps."""
    return [level - (dip if 75 <= u + 1 <= 99 else 0.0) for u in range(updates)]


@pytest.mark.parametrize("lam, noml, pick", [(0.95, 0.92, "harder"), (0.95, 0.85, "paper"), (0.3, 0.35, "easier"),
                                             (0.3, 0.95, "paper"), (0.5, 0.5, "paper")])
def test_the_pilot_picks_the_tasks_by_both_levels_alone(tmp_path, lam, noml, pick):
    fake_run(tmp_path, "multitask", "lambert", 0, flat(lam))
    fake_run(tmp_path, "multitask", "lambert-noml", 0, flat(noml))
    levels = pilot_levels(tmp_path)
    assert levels == pytest.approx({"lambert": lam, "lambert-noml": noml})
    assert pilot_pick(levels) == pick


def test_the_pilot_levels_are_those_of_the_window_and_wait_for_both_runs(tmp_path):
    fake_run(tmp_path, "multitask", "lambert", 0, flat(0.95, dip=0.5))  # 0.95 outside the window, 0.45 inside
    fake_run(tmp_path, "multitask", "lambert-noml", 0, flat(0.95, updates=90))  # still training
    assert pilot_levels(tmp_path) is None
    shutil.rmtree(tmp_path / "multitask" / "lambert-noml")
    fake_run(tmp_path, "multitask", "lambert-noml", 0, flat(0.95))  # now past the window
    assert pilot_levels(tmp_path) == pytest.approx({"lambert": 0.45, "lambert-noml": 0.95})


def test_the_primary_endpoint_pairs_the_finished_pairs_by_seed(tmp_path):
    rng = np.random.default_rng(0)
    levels = {seed: 0.6 + 0.1 * rng.standard_normal() for seed in range(5)}
    for seed, level in levels.items():
        fake_run(tmp_path, "multitask", "lambert", seed, flat(level + 0.02 * seed))
        fake_run(tmp_path, "multitask", "lambert-noml", seed, flat(level, updates=UPDATES if seed < 4 else 60))
    endpoint = primary_endpoint(tmp_path)
    assert isinstance(endpoint, Endpoint) and endpoint.seeds == [0, 1, 2, 3]  # seed 4's pair is still training
    assert endpoint.differences == pytest.approx([0.0, 0.02, 0.04, 0.06])
    lam, noml = [levels[s] + 0.02 * s for s in range(4)], [levels[s] for s in range(4)]
    assert endpoint.interval == pytest.approx(intervals.seed_interval(lam, noml, paired=True))
    assert endpoint.sign_flip_p == pytest.approx(intervals.sign_flip_p(endpoint.differences))
    assert endpoint.mean == pytest.approx(0.03)


def test_no_endpoint_before_two_pairs(tmp_path):
    fake_run(tmp_path, "multitask", "lambert", 0, flat(0.5))
    fake_run(tmp_path, "multitask", "lambert-noml", 0, flat(0.5))
    assert primary_endpoint(tmp_path) is None
