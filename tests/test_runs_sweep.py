import json

import pytest
import torch

from lambert_tutorial.cli.parser import main
from lambert_tutorial.config import quick
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runs.files import load_checkpoint, save_checkpoint
from lambert_tutorial.runs.sweep import Job, JobOptions, sweep, sweep_jobs, sweep_plan
from lambert_tutorial.runs.train import train


def test_the_sweep_starts_multitask_then_transfer_then_scratch_seed_by_seed_lambert_models_first():
    order = sweep_jobs(seeds=(0, 1))
    assert [j.setting for j in order] == ["multitask"] * 6 + ["transfer"] * 6 + ["scratch"] * 6
    assert order[:4] == [Job("multitask", "lambert", 0), Job("multitask", "lambert-noml", 0),
                         Job("multitask", "cnn-gru", 0), Job("multitask", "lambert", 1)]
    assert sweep_jobs(seeds=(0,), settings=("multitask", "transfer")) == [
        Job(s, m, 0) for s in ("multitask", "transfer") for m in ("lambert", "lambert-noml", "cnn-gru")]


def test_a_transfer_run_waits_for_its_multitask_run_only_when_the_sweep_trains_that_too():
    multitask, transfer, scratch = (Job(s, "lambert", 0) for s in ("multitask", "transfer", "scratch"))
    assert sweep_plan(models=("lambert",), seeds=(0,)) == {multitask: None, transfer: multitask, scratch: None}
    assert sweep_plan(models=("lambert",), seeds=(0,), settings=("transfer",)) == {transfer: None}  # trained before


def test_two_jobs_train_the_same_runs_as_one_after_another(tmp_path):
    runs = {}
    for jobs in (1, 2):
        runs[jobs] = sweep("quick", tmp_path / f"jobs{jobs}", seeds=(0,), models=("cnn-gru",), jobs=jobs,
                           options=JobOptions(episodes=4), progress=False)
    assert [r.relative_to(tmp_path / "jobs1") for r in runs[1]] == [r.relative_to(tmp_path / "jobs2") for r in runs[2]]
    for one, two in zip(runs[1], runs[2]):  # one thread per job either way: bit-identical
        a, b = load_checkpoint(one / "checkpoint.pt"), load_checkpoint(two / "checkpoint.pt")
        assert a["complete"] and b["complete"]
        assert all(torch.equal(a["agent"][k], b["agent"][k]) for k in a["agent"])
        assert (one / "per_mission.json").read_text() == (two / "per_mission.json").read_text()


def test_final_weights_only_ships_each_finished_run_and_it_still_serves_transfer_evaluate_and_train(tmp_path, capsys):
    runs = sweep("quick", tmp_path, seeds=(0,), models=("cnn-gru",), progress=False,
                 options=JobOptions(episodes=4, weights_only=True))
    assert [r.parent.parent.name for r in runs] == ["multitask", "transfer", "scratch"]  # transfer read weights.pt
    for run in runs:
        assert {p.name for p in run.iterdir()} == {"config.json", "log.csv", "history.json", "per_mission.json",
                                                   "weights.pt", "train.lock"}
        assert set(torch.load(run / "weights.pt", weights_only=True)) == {"agent", "update", "step", "complete",
                                                                          "wall_s"}
    train = ["train", "--setting", "multitask", "--model", "cnn-gru", "--preset", "quick", "--out", str(tmp_path)]
    capsys.readouterr()
    assert main(train) == 0 and "complete (2 updates, 128 steps); nothing to do" in capsys.readouterr().out
    assert main(train + ["--steps", "256"]) == 2
    assert "cannot be lengthened" in capsys.readouterr().err
    assert main(["evaluate", "--run", str(runs[0]), "--episodes", "4"]) == 0
    _, agent, _ = RunDir(runs[0]).load_agent()
    assert all(torch.equal(v, RunDir(runs[0]).final_state()["agent"][k]) for k, v in agent.state_dict().items())


def test_a_sweep_given_again_over_runs_kept_by_their_logs_alone_finds_them_complete(tmp_path):
    options = JobOptions(episodes=0, weights_only=True)  # as the decisive experiment's loop runs each pair
    runs = sweep("quick", tmp_path, seeds=(0,), models=("cnn-gru",), settings=("multitask", "transfer"),
                 progress=False, options=options)
    for run in runs:  # its pair done: the networks are removed, the logs stay
        (run / "weights.pt").unlink()
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    again = sweep("quick", tmp_path, seeds=(0,), models=("cnn-gru",), settings=("multitask", "transfer"),
                  progress=False, options=options)
    assert again == runs and {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before


def test_an_unfinished_run_does_not_drop_its_checkpoint(tmp_path):
    cfg = quick("scratch", "cnn-gru")
    run = train(cfg, tmp_path, progress=False)
    save_checkpoint(run / "checkpoint.pt", {**load_checkpoint(run / "checkpoint.pt"), "complete": False})
    with pytest.raises(ValueError, match="is not finished \\(step 128\\)"):
        RunDir(run).keep_final_weights()
    assert (run / "checkpoint.pt").exists() and not (run / "weights.pt").exists()


def test_the_sweep_indexes_its_runs_in_runs_json_as_each_finishes(tmp_path, monkeypatch):
    from lambert_tutorial.runs import sweep as sweep_module

    indexed_before = []  # what runs.json listed as each run started

    def run_job(job, **kwargs):
        index = tmp_path / "runs.json"
        indexed_before.append(sorted(json.loads(index.read_text())["runs"]) if index.exists() else None)
        return real_run_job(job, **kwargs)

    real_run_job = sweep_module.run_job
    monkeypatch.setattr(sweep_module, "run_job", run_job)
    sweep("quick", tmp_path, seeds=(0,), models=("cnn-gru",), settings=("scratch", "multitask"), progress=False)
    assert indexed_before == [None, ["multitask/cnn-gru/seed0"]]  # a sweep stopped between runs leaves its index
    runs = json.loads((tmp_path / "runs.json").read_text())["runs"]
    assert set(runs) == {"multitask/cnn-gru/seed0", "scratch/cnn-gru/seed0"}
    for run in runs.values():
        (stretch,) = run["stretches"]
        assert stretch["processor"] and stretch["cpu_count"] >= 1 and stretch["torch"] == torch.__version__
        assert stretch["device"] == "cpu" and run["steps"] == 128 and run["wall_h"] >= 0


def test_a_run_shipped_by_its_log_alone_is_complete_and_never_trained_anew(tmp_path, capsys):
    runs = sweep("quick", tmp_path, seeds=(0,), models=("cnn-gru",), settings=("scratch",), progress=False,
                 options=JobOptions(weights_only=True))
    (runs[0] / "weights.pt").unlink()  # as results/robustness ships seeds 1-9: config, log, history
    log = (runs[0] / "log.csv").read_bytes()
    capsys.readouterr()
    train = ["train", "--setting", "scratch", "--model", "cnn-gru", "--preset", "quick", "--out", str(tmp_path)]
    assert main(train) == 0 and "complete as shipped, by its log (128 steps); nothing to do" in capsys.readouterr().out
    assert sweep("quick", tmp_path, seeds=(0,), models=("cnn-gru",), settings=("scratch",), progress=False) == runs
    assert main(train + ["--steps", "256"]) == 2 and "cannot be lengthened to 256" in capsys.readouterr().err
    assert (runs[0] / "log.csv").read_bytes() == log and not (runs[0] / "checkpoint.pt").exists()


def test_a_transfer_shipped_by_its_log_needs_its_multitask_weights_no_more(tmp_path, capsys):
    runs = sweep("quick", tmp_path, seeds=(0,), models=("cnn-gru",), settings=("multitask", "transfer"),
                 progress=False, options=JobOptions(weights_only=True))
    for run in runs:  # as a decisive pair ships once its transfers have trained
        (run / "weights.pt").unlink()
    capsys.readouterr()
    assert main(["train", "--setting", "transfer", "--model", "cnn-gru", "--preset", "quick", "--out", str(tmp_path)]) == 0
    assert "complete as shipped, by its log" in capsys.readouterr().out
