"""The tuning protocol (tuning.py): one grid and one rule for every model, fixed before its runs."""

from lambert_tutorial.config import MODELS
from lambert_tutorial.tuning import GRID, SEEDS, Point, select, tuning_jobs


def summary(last_return, collapsed=False):
    return {"last_return": last_return, "collapsed": collapsed}


def test_every_model_gets_the_same_grid_and_seeds_apart_from_the_sweeps():
    jobs = tuning_jobs()
    for model in MODELS:
        assert sorted((p, j.seed) for p, j in jobs if j.model == model) == sorted(
            (p, s) for p in GRID for s in SEEDS)
    assert {p.lr for p in GRID} == {3e-4, 1e-3} and {p.minibatch_size for p in GRID} == {144, 576}
    assert not set(SEEDS) & {0, 1, 2} and {j.setting for _, j in jobs} == {"multitask"}
    assert [j.model for _, j in jobs[:8]] == ["cnn-gru"] * 8  # minutes each: first
    assert Point(3e-4, 144).overrides == ("ppo.lr=0.0003", "ppo.minibatch_size=144")


def test_the_rule_takes_the_best_mean_skips_collapsed_points_and_breaks_ties_to_the_lower_lr_then_larger_b():
    a, b, c, d = Point(3e-4, 144), Point(3e-4, 576), Point(1e-3, 144), Point(1e-3, 576)
    assert select({a: [summary(0.5), summary(0.6)], c: [summary(0.7), summary(0.8)]}) == c
    assert select({a: [summary(0.5), summary(0.6)], c: [summary(0.9, collapsed=True), summary(0.8)]}) == a
    assert select({a: [summary(0.1, True)] * 2, c: [summary(0.2, True)] * 2}) == c  # all collapsed: best of them
    assert select({a: [summary(0.795)] * 2, c: [summary(0.80)] * 2}) == a  # within 0.01: the lower lr
    assert select({a: [summary(0.80)] * 2, b: [summary(0.795)] * 2, d: [summary(0.5)] * 2}) == b  # then larger B
