import torch

from lambert_tutorial.runlog import load_checkpoint
from lambert_tutorial.sweep import Job, sweep, sweep_jobs


def test_the_sweep_starts_multitask_then_transfer_then_scratch_lambert_models_first():
    order = sweep_jobs(seeds=(0, 1))
    assert [j.setting for j in order] == ["multitask"] * 6 + ["transfer"] * 6 + ["scratch"] * 6
    assert order[:4] == [Job("multitask", "lambert", 0), Job("multitask", "lambert", 1),
                         Job("multitask", "lambert-noml", 0), Job("multitask", "lambert-noml", 1)]


def test_two_jobs_train_the_same_runs_as_one_after_another(tmp_path):
    runs = {}
    for jobs in (1, 2):
        runs[jobs] = sweep("quick", tmp_path / f"jobs{jobs}", seeds=(0,), models=("cnn-gru",), jobs=jobs,
                           episodes=4, progress=False)
    assert [r.relative_to(tmp_path / "jobs1") for r in runs[1]] == [r.relative_to(tmp_path / "jobs2") for r in runs[2]]
    for one, two in zip(runs[1], runs[2]):  # one thread per job either way: bit-identical
        a, b = load_checkpoint(one / "checkpoint.pt"), load_checkpoint(two / "checkpoint.pt")
        assert a["complete"] and b["complete"]
        assert all(torch.equal(a["agent"][k], b["agent"][k]) for k in a["agent"])
        assert (one / "per_mission.json").read_text() == (two / "per_mission.json").read_text()
