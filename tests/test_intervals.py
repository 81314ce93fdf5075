"""The 95% intervals: a bootstrap of a mean that agrees with the normal approximation on a large sample, no interval
where nothing can vary, and Clopper-Pearson for a rate."""

import numpy as np
import pytest

from lambert_tutorial.intervals import interval, rate_interval


def test_the_bootstrap_interval_of_a_mean_matches_the_normal_approximation_on_many_episodes():
    returns = np.random.default_rng(0).uniform(0, 1, 1024)
    half_width = 1.96 * returns.std() / np.sqrt(len(returns))
    low, high = interval(returns)
    assert low == pytest.approx(returns.mean() - half_width, abs=0.004)
    assert high == pytest.approx(returns.mean() + half_width, abs=0.004)


def test_two_independent_samples_give_the_interval_of_the_difference_of_their_means():
    rng = np.random.default_rng(1)
    above, below = rng.normal(0.8, 0.1, 200), rng.normal(0.5, 0.1, 200)
    low, high = interval(above, below)
    assert low < 0.3 < high and high - low == pytest.approx(2 * 1.96 * 0.1 * np.sqrt(2 / 200), rel=0.15)


def test_a_sample_that_cannot_vary_has_its_statistic_as_both_ends():
    assert interval([0.4]) == (0.4, 0.4)
    assert interval([0.0] * 50) == (0.0, 0.0)


def test_a_rate_gets_the_clopper_pearson_interval():
    low, high = rate_interval(0.4, 610)
    assert low == pytest.approx(0.361, abs=0.002) and high == pytest.approx(0.440, abs=0.002)
    assert rate_interval(0.0, 100)[0] == 0.0
