import pytest

from lambert_tutorial.envs import FETCH, GOTO_DOOR, Episode
from lambert_tutorial.experiments import episode_stats


def test_multitask_return_is_the_mean_of_the_task_means():
    episodes = [Episode(0, 0, "get a red key", 1.0, 3), Episode(1, 1, "go to the red door", 0.0, 1),
                Episode(1, 1, "go to the red door", 0.2, 1), Episode(1, 1, "go to the red door", 0.4, 1)]
    row = episode_stats(episodes, (FETCH, GOTO_DOOR))
    assert row["episodes"] == 4
    assert row["return_mean/Fetch-5x5-N2"] == 1.0
    assert row["return_mean/GoToDoor-5x5"] == pytest.approx(0.2)
    assert row["return_mean"] == pytest.approx(0.6)  # not 0.4, the mean over episodes
    assert row["return_std"] == pytest.approx(0.37417, abs=1e-5)  # population std of all four returns, every task


def test_return_std_is_zero_for_one_episode_and_absent_for_none():
    assert episode_stats([Episode(0, 0, "get a red key", 1.0, 3)], (FETCH,))["return_std"] == 0.0
    assert "return_std" not in episode_stats([], (FETCH,))


def test_no_overall_return_until_every_task_finished_an_episode():
    row = episode_stats([Episode(0, 0, "get a red key", 1.0, 3)], (FETCH, GOTO_DOOR))
    assert "return_mean" not in row and row["return_mean/Fetch-5x5-N2"] == 1.0
    assert episode_stats([], (GOTO_DOOR,)) == {"episodes": 0}


def test_transfer_resets_the_value_head_only_when_asked_and_keeps_everything_else(tmp_path):
    import torch

    from lambert_tutorial.config import quick
    from lambert_tutorial.experiments import train
    from lambert_tutorial.runlog import load_checkpoint

    source = train(quick("multitask", "cnn-gru"), tmp_path, progress=False)
    carried = load_checkpoint(source / "checkpoint.pt")["agent"]
    # the start of a transfer run, read through a run of one update at lr 0: its weights stay where they began
    for value_head in ("carry", "reset"):
        out = tmp_path / value_head
        (out / "multitask").mkdir(parents=True)
        (out / "multitask" / "cnn-gru").symlink_to(source.parent, target_is_directory=True)
        cfg = quick("transfer", "cnn-gru")
        cfg.transfer_value_head, cfg.total_steps, cfg.ppo.lr = value_head, cfg.steps_per_update, 0.0
        start = load_checkpoint(train(cfg, out, progress=False) / "checkpoint.pt")["agent"]
        for name, value in carried.items():
            same = torch.equal(start[name], value)
            assert same == (value_head == "carry" or not name.startswith("heads.critic")), (value_head, name)
