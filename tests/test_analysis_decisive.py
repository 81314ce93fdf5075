"""The decisive experiment's rules as docs/decisive.md fixed them: the pilot reads its pair's level only, and the
primary endpoint pairs by seed, over 600–800k steps, the runs that have passed the window."""

import csv
import shutil

import numpy as np
import pytest

from lambert_tutorial import intervals
from lambert_tutorial.analysis.decisive import (Endpoint, endpoints, pilot_levels, pilot_pick, primary_endpoint,
                                               reference, report)
from lambert_tutorial.cli import main
from lambert_tutorial.config import DECISIVE_SEEDS
from lambert_tutorial.envs import task_name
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


def probed(root, setting, model, seed, returns, gap_from):
    """A fake run, healthy, whose reading probe's gap on each of its tasks is 0 before update `gap_from[task index]`
    and 0.8 from it on (None: never)."""
    run = fake_run(root, setting, model, seed, returns)
    tasks = [task_name(e) for e in run.config().env_ids]
    with open(run.log_file) as f:
        rows = list(csv.reader(f))
    header = rows[0] + ["pi_spread", "value_spread"] + [f"{kind}/{t}" for t in tasks for kind in ("eval_return", "cf_return")]
    body = [row + [0.1, 0.1] + [v for i, _ in enumerate(tasks)
                                for v in (0.8 if gap_from[i] is not None and int(row[0]) >= gap_from[i] else 0.0, 0.0)]
            for row in rows[1:]]
    with open(run.log_file, "w", newline="") as f:
        csv.writer(f).writerows([header, *body])
    return tasks


def test_every_endpoint_pairs_by_seed_and_says_ahead_earlier_or_level(tmp_path):
    rng = np.random.default_rng(1)
    for seed in range(5):
        level, ahead = 0.5 + 0.1 * rng.standard_normal(), 0.05 + 0.005 * rng.standard_normal()
        tasks = probed(tmp_path, "multitask", "lambert", seed, flat(level + ahead), [10 + seed, 30])
        probed(tmp_path, "multitask", "lambert-noml", seed, flat(level), [20 + 2 * seed, None if seed == 4 else 30])
        fake_run(tmp_path, "transfer", "lambert", seed, flat(0.7 + 0.01 * seed, updates=25))
        run = fake_run(tmp_path, "transfer", "lambert-noml", seed, flat(0.7 - 0.01 * seed, updates=25))
        if seed == 0:  # still training: 20 of its 25 updates logged
            run.log_file.write_text("".join(run.log_file.read_text().splitlines(keepends=True)[:21]))
    found = {e.name: e for e in endpoints(tmp_path)}
    primary = found["multitask: mean return over 600–800k steps (primary)"]
    assert primary.seeds == [0, 1, 2, 3, 4] and primary.interim  # five of the design's eight
    assert primary.verdict_text == (f"interim, 5 of 8 pairs: lamBERT ahead by {primary.mean:.3f} "
                                    f"[{primary.interval[0]:+.3f}, {primary.interval[1]:+.3f}]")
    assert found["multitask: mean return over the last 20%"].seeds == [0, 1, 2, 3, 4]
    first, second = (found[f"multitask: first step the probe's gap on {t} reaches 0.5"] for t in tasks)
    assert first.differences == pytest.approx([-8064 * (10 + s) for s in range(5)])  # 10+s against 20+2s updates
    assert first.verdict_text.startswith("interim, 5 of 8 pairs: lamBERT earlier by ") and not first.left_out
    assert second.seeds == [0, 1, 2, 3] and second.differences == [0.0] * 4  # seed 4's w/o ML never read it
    assert second.left_out == "never reached: lamBERT 0, w/o ML 1"
    assert second.verdict_text == "interim, 4 of 8 pairs: level"  # no spread: nothing to size a detectable difference by
    last = found["transfer: mean return over the last 20%"]
    assert last.seeds == [1, 2, 3, 4]  # seed 0's w/o ML transfer is still training
    assert last.differences == pytest.approx([0.02 * s for s in range(1, 5)])
    level = Endpoint("x", [0, 1, 2, 3], [0.5, 0.6, 0.5, 0.6], [0.6, 0.5, 0.5, 0.6])
    assert level.verdict_text == f"level (no difference ≥ {level.detectable:.3f} detectable)"
    rows = report(endpoints(tmp_path))
    assert len(rows) == 2 + len(found) and "| multitask: mean return over 600–800k steps (primary) | 5 |" in rows[2]


def test_the_verdict_is_called_interim_until_the_designs_eight_pairs_are_in():
    rng = np.random.default_rng(2)
    lam, noml = list(0.6 + 0.1 * rng.standard_normal(8)), list(0.5 + 0.1 * rng.standard_normal(8))
    assert len(DECISIVE_SEEDS) == 8  # docs/decisive.md: seeds 0-7, fixed before the pilot
    whole, early = Endpoint("x", list(range(8)), lam, noml, planned=8), Endpoint("x", [0, 1, 2], lam[:3], noml[:3], planned=8)
    assert not whole.interim and not whole.verdict_text.startswith("interim")
    assert early.interim and early.verdict_text.startswith("interim, 3 of 8 pairs: ")
    assert Endpoint("x", [0, 1, 2], lam[:3], noml[:3]).verdict_text == early.verdict_text.removeprefix("interim, 3 of 8 pairs: ")


def test_the_decisive_command_prints_the_pilots_pick_the_endpoints_and_the_health(tmp_path, capsys):
    for model in ("lambert", "lambert-noml"):
        probed(tmp_path, "multitask", model, 0, flat(0.95), [10, 10])
    assert main(["decisive", "--runs", str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "pilot (pair 0, mean return over 600–800k steps): lamBERT (prop.) 0.950, lamBERT (w/o ML) 0.950 -> tasks 'harder'"
    assert out[3].startswith("| multitask: mean return over 600–800k steps (primary) | 1 | 0.950 | 0.950 | +0.000 |")
    assert "1 pair: no interval yet" in out[3]
    assert "interim: 1 of the design's 8 pairs; its verdict reads all of them." in "\n".join(out)
    assert any(line.startswith(f"| {tmp_path} | lamBERT (w/o ML) | 1 | 0 | 0 | 0 of 1") for line in out)



def test_the_reference_shows_cnn_gru_beside_the_bert_models_each_over_its_own_seeds(tmp_path, capsys):
    for seed, level in enumerate((0.4, 0.5, 0.6)):
        probed(tmp_path, "multitask", "cnn-gru", seed, flat(level), [10, 10])
    probed(tmp_path, "multitask", "lambert", 0, flat(0.7), [10, 10])
    probed(tmp_path, "multitask", "lambert-noml", 0, flat(0.8, updates=60), [10, 10])  # short of the window
    table = reference(tmp_path)
    low, high = intervals.seed_interval([0.4, 0.5, 0.6])
    assert table[2:] == ["| lamBERT (prop.) | 1 | 0.700 |", f"| CNN+GRU | 3 | 0.500 [{low:.3f}, {high:.3f}] |"]
    assert reference(tmp_path / "none") == []
    assert main(["decisive", "--runs", str(tmp_path)]) == 0
    assert "\n".join(table) in capsys.readouterr().out
