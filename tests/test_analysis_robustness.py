"""analysis/robustness.py: a run fails when it collapsed on one of its last 5 logged updates or does not read a
task at the end; the counts, their intervals and the exact paired and unpaired tests."""

import csv

import numpy as np
import pytest

from lambert_tutorial.analysis import robustness
from lambert_tutorial.config import preset_config, to_dict
from lambert_tutorial.runs.directory import RunDir

TASK = "GoToObject-6x6-N2"


def fake_run(root, model, seed, gap=0.5, collapse_at=None, updates=10):
    """A finished scratch run: health every update (collapsed from `collapse_at` on), a probe every 2 updates."""
    cfg = preset_config("small", "scratch", model, seed)
    cfg.total_steps = 2016 * updates
    run = RunDir.of(root, "scratch", model, seed)
    run.path.mkdir(parents=True)
    run.write_config(to_dict(cfg))
    with open(run.log_file, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["update", "step", "return_mean", "pi_spread", "value_spread", f"eval_return/{TASK}",
                         f"cf_return/{TASK}"])
        for u in range(1, updates + 1):
            spread = 0.0 if collapse_at is not None and u >= collapse_at else 0.3
            probe = [0.1 + gap, 0.1] if u % 2 == 0 else ["", ""]
            writer.writerow([u, 2016 * u, 0.5, spread, spread, *probe])
    return run


def test_a_run_fails_when_it_collapsed_late_or_does_not_read(tmp_path):
    cases = {0: dict(), 1: dict(gap=0.1), 2: dict(collapse_at=7), 3: dict(collapse_at=2, updates=10)}
    for seed, kwargs in cases.items():
        fake_run(tmp_path, "lambert", seed, **kwargs)
    found = {o.seed: o for o in robustness.outcomes(tmp_path, "scratch")["lambert"]}
    assert not found[0].failed and found[0].gaps == {TASK: pytest.approx(0.5)}
    assert found[1].failed and not found[1].reads and not found[1].collapsed
    assert found[2].collapsed and found[2].failed and found[2].collapse_from == "log"
    assert found[3].collapsed  # still collapsed over its last 5 updates


def test_paired_and_pooled_tests_count_the_discordant_pairs(tmp_path):
    for lr, noml_fails in (("a", (0, 1, 2, 3)), ("b", (0, 1, 2))):
        for seed in range(6):
            fake_run(tmp_path / lr, "lambert", seed)
            fake_run(tmp_path / lr, "lambert-noml", seed, gap=0.0 if seed in noml_fails else 0.5)
    groups = {lr: robustness.outcomes(tmp_path / lr, "scratch") for lr in ("a", "b")}
    assert robustness.mcnemar(groups["a"]["lambert"], groups["a"]["lambert-noml"]) == (0, 4, pytest.approx(0.125))
    table = robustness.failure_table(groups)
    assert "| a | lamBERT (w/o ML) | 6 | 0 | 4 | 4 of 6 [0.22, 0.96] |" in table[3]
    assert "only lamBERT failed 0, only w/o ML 7; McNemar p = 0.016" in table[-1]  # 2 x 0.5^7
    collapses = robustness.failure_table(groups, "collapsed")  # none collapsed: the failures were all not reading
    assert "| a | lamBERT (w/o ML) | 6 | 0 | 4 | 0 of 6 [0.00, 0.46] |" in collapses[3]
    assert "only lamBERT collapsed 0, only w/o ML 0; McNemar p = 1" in collapses[-1]
    with pytest.raises(ValueError, match="'reads'"):
        robustness.failure_table(groups, "reads")
    del groups["b"]["lambert"][0]  # one run without its pair: the pooled test is Fisher's
    assert "not all paired: Fisher p = " in robustness.failure_table(groups)[-1]


def test_the_health_table_gives_each_models_median_and_range_at_the_last_update(tmp_path):
    for seed, (spread, norm) in enumerate([(0.5, 10.0), (0.7, 14.0), (0.6, 30.0)]):
        run = fake_run(tmp_path, "lambert", seed)
        rows = run.log_file.read_text().splitlines()
        rows[0] += ",repr_spread,max_sublayer_norm"
        rows[1:] = [f"{r},0.1,1.0" for r in rows[1:-1]] + [f"{rows[-1]},{spread},{norm}"]  # only the last row counts
        run.log_file.write_text("\n".join(rows) + "\n")
    fake_run(tmp_path, "lambert-noml", 0)  # a log without these columns
    table = robustness.health_table({"a": robustness.outcomes(tmp_path, "scratch")})
    assert table[2] == "| a | lamBERT (prop.) | 3 | 6.0e-01 [5.0e-01, 7.0e-01] | 14.0 [10.0, 30.0] |"
    assert table[3] == "| a | lamBERT (w/o ML) | 1 | — | — |"


# --- the count's statistics keep their promise at ten pairs (exact sums over the binomial, not simulations) ---
def test_the_clopper_pearson_interval_covers_the_true_rate_at_least_95_percent_of_the_time_at_n_10():
    from scipy import stats

    from lambert_tutorial.intervals import rate_interval

    bounds = [rate_interval(k / 10, 10) for k in range(11)]
    for q in np.linspace(0.01, 0.99, 99):
        coverage = sum(stats.binom.pmf(k, 10, q) for k, (low, high) in enumerate(bounds) if low <= q <= high)
        assert coverage >= 0.95 - 1e-9, q


def test_the_exact_mcnemar_test_calls_noise_a_difference_at_most_one_time_in_twenty_over_ten_pairs():
    from scipy import stats

    for discordant_rate in (0.1, 0.3, 0.5, 0.8, 1.0):  # how often a pair's two runs differ, the same both ways
        size = sum(stats.binom.pmf(m, 10, discordant_rate) * stats.binom.pmf(k, m, 0.5)
                   for m in range(11) for k in range(m + 1) if robustness.mcnemar_p(k, m - k) < 0.05)
        assert size <= 0.05, discordant_rate


def test_the_detectable_failure_rate_is_found_four_times_in_five():
    q = robustness.detectable_failure_rate(10)
    assert 0.6 < q < 0.75 and np.isnan(robustness.detectable_failure_rate(5))  # 5 pairs: p = 0.0625 at best
    rng = np.random.default_rng(0)
    found = np.mean([robustness.mcnemar_p(0, int(rng.binomial(10, q))) < 0.05 for _ in range(4000)])
    assert found == pytest.approx(0.8, abs=0.02)
