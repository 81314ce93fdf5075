"""The 95% intervals: t intervals over seeds that keep their promise under the null (simulated), with the difference
they could detect; a bootstrap over episodes that agrees with the normal approximation; Clopper-Pearson for a rate."""

import numpy as np
import pytest

from lambert_tutorial.intervals import detectable_difference, interval, rate_interval, seed_interval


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


# --- the intervals over seeds: their promise checked by simulation under the null ---
DRAWS = 4000  # the standard error of a 5% rate over 4,000 draws is 0.34%
WITHIN_SIMULATION_ERROR = 0.05 + 3 * np.sqrt(0.05 * 0.95 / DRAWS)


def false_positive_rate(n, paired, draws=DRAWS, seed=0):
    """How often the 95% interval of the difference excludes 0 when both samples come from one normal."""
    rng = np.random.default_rng(seed)
    excluded = 0
    for _ in range(draws):
        a, b = rng.normal(0.5, 0.1, n), rng.normal(0.5, 0.1, n)
        if paired:  # a shared part per seed (its start), which pairing removes
            shared = rng.normal(0, 0.2, n)
            a, b = a + shared, b + shared
        low, high = seed_interval(a, b, paired=paired)
        excluded += low > 0 or high < 0
    return excluded / draws


@pytest.mark.parametrize("n", [3, 8])
@pytest.mark.parametrize("paired", [False, True], ids=["welch", "paired"])
def test_the_seed_interval_calls_noise_a_difference_at_most_one_time_in_twenty(n, paired):
    assert false_positive_rate(n, paired) <= WITHIN_SIMULATION_ERROR


def test_the_percentile_bootstrap_over_three_seeds_would_call_noise_a_difference_far_more_often():
    """Why seeds get t intervals: the bootstrap can never be wider than the seeds' range."""
    rng = np.random.default_rng(0)
    draws = 300
    excluded = sum(not (low <= 0 <= high) for low, high in
                   (interval(rng.normal(0, 1, 3), rng.normal(0, 1, 3)) for _ in range(draws)))
    assert excluded / draws > 0.12  # ~21%, against the t interval's <= 5% above


def test_the_detectable_difference_is_found_four_times_in_five():
    x = np.random.default_rng(1).normal(0, 1, 8)
    x = (x - x.mean()) / x.std(ddof=1)  # an SD of exactly 1 over 8 pairs
    delta = detectable_difference(x, np.zeros(8), paired=True)
    assert delta == pytest.approx(1.16, abs=0.01)  # docs/decisive.md: 0.065 at an SD of 0.056
    rng = np.random.default_rng(2)
    found = sum(seed_interval(rng.normal(delta, 1, 8))[0] > 0 for _ in range(DRAWS)) / DRAWS
    assert found == pytest.approx(0.8, abs=0.025)


def test_paired_seeds_see_a_difference_that_the_seed_to_seed_spread_hides_from_welch():
    start = np.array([0.3, 0.6, 0.9])  # each seed's own level
    lambert, noml = start + np.array([0.05, 0.06, 0.04]), start
    assert seed_interval(lambert, noml, paired=True)[0] > 0
    low, high = seed_interval(lambert, noml)
    assert low < 0 < high
    assert detectable_difference(lambert, noml, paired=True) < 0.1 < detectable_difference(lambert, noml)


def test_a_seed_interval_without_spread_is_its_estimate_twice_and_detects_nothing():
    assert seed_interval([0.4]) == (0.4, 0.4) and seed_interval([0.5, 0.5], [0.5, 0.5], paired=True) == (0, 0)
    assert np.isnan(detectable_difference([0.4])) and np.isnan(detectable_difference([0.5] * 3, [0.5] * 3))
    with pytest.raises(ValueError, match="differ in length"):
        seed_interval([1, 2, 3], [1, 2], paired=True)


def test_the_sign_flip_test_counts_every_assignment_of_signs():
    from lambert_tutorial.intervals import sign_flip_p

    assert sign_flip_p([0.1] * 8) == pytest.approx(2 / 256)  # all one way: only it and its mirror are as far
    assert sign_flip_p([0.1, -0.1, 0.2, -0.2]) == 1.0  # a mean of 0: every assignment is as far
    assert sign_flip_p([0.3, 0.1, 0.2]) == pytest.approx(2 / 8)
    rng = np.random.default_rng(3)
    rejected = np.mean([sign_flip_p(rng.normal(0, 1, 8)) <= 0.05 for _ in range(400)])
    assert rejected <= 0.05 + 3 * np.sqrt(0.05 * 0.95 / 400)  # it keeps its 5% under the null
    with pytest.raises(ValueError, match="too many"):
        sign_flip_p(np.ones(21))
