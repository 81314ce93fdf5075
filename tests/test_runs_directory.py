"""runs/directory.py: RunDir, the one home of a run directory's files, and config differences."""

from pathlib import Path

import pytest
import torch

from lambert_tutorial.config import quick, to_dict
from lambert_tutorial.runs.directory import RunDir, config_differences
from lambert_tutorial.runs.files import save_checkpoint


def test_config_write_read_and_differences(tmp_path):
    config = {"seed": 1, "ppo": {"lr": 3e-4, "clip": 0.2}, "env": {"name": "MiniGrid", "size": [5, 5]}}
    run = RunDir(tmp_path)
    run.write_config(config)
    assert run.read_config() == config
    text = (tmp_path / "config.json").read_text()
    assert text.index('"env"') < text.index('"ppo"') < text.index('"seed"')
    assert config_differences(run.read_config(), config) == []
    wanted = {"seed": 1, "ppo": {"lr": 1e-4, "clip": 0.2, "epochs": 4}, "env": {"size": (5, 5)}}
    assert config_differences(config, wanted) == ["env.name", "ppo.epochs", "ppo.lr"]
    assert [p.name for p in tmp_path.iterdir()] == ["config.json"]


def test_read_config_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="config.json"):
        RunDir(tmp_path).read_config()
    (tmp_path / "config.json").write_text("{not json")
    with pytest.raises(ValueError, match="config.json"):
        RunDir(tmp_path).read_config()


def test_a_run_directory_or_one_of_its_checkpoints_loads_the_agent_and_a_missing_one_is_named(tmp_path, agent):
    run = RunDir.of(tmp_path, "multitask", "lambert", 0)
    run.write_config(to_dict(quick("multitask", "lambert")))
    save_checkpoint(run.checkpoint, {"agent": agent.state_dict(), "update": 1, "step": 64, "complete": False})
    for path in (run.path, run.checkpoint):
        cfg, loaded, _ = RunDir.holding(path).load_agent()
        torch.testing.assert_close(loaded.state_dict(), agent.state_dict())
        assert cfg.model.name == "lambert" and not loaded.training
    assert not run.is_finished() and RunDir.of(tmp_path, "multitask", "lambert", 0) == run
    with pytest.raises(FileNotFoundError, match="no checkpoint.pt or weights.pt in"):
        RunDir(tmp_path / "missing").load_agent()


def test_a_finished_run_keeps_only_its_final_weights_and_still_reads_as_finished(tmp_path, agent):
    run = RunDir(tmp_path)
    save_checkpoint(run.checkpoint, {"agent": agent.state_dict(), "optimizer": {}, "update": 2, "step": 128,
                                     "complete": True, "wall_s": 1.0})
    assert run.keep_final_weights() == run.weights and not run.checkpoint.exists()
    assert run.is_finished() and set(run.final_state()) == {"agent", "update", "step", "complete", "wall_s"}
    assert run.keep_final_weights() == run.weights  # again: nothing to do


def test_the_file_names_of_a_run_live_in_run_dir_alone():
    """Every file a run directory holds is named once, in RunDir; the rest of the package asks it."""
    package = Path(__file__).resolve().parents[1] / "lambert_tutorial"
    names = [RunDir.CONFIG, RunDir.LOG, RunDir.CHECKPOINT, RunDir.WEIGHTS, RunDir.HISTORY, RunDir.PER_MISSION,
             RunDir.LOCK, RunDir.HOLDER]
    for module in package.rglob("*.py"):
        if module.name == "directory.py":
            continue
        text = module.read_text()
        assert not [n for n in names if f'"{n}"' in text or f"'{n}'" in text], module


def test_the_log_of_a_live_run_reads_without_the_row_it_is_still_writing(tmp_path):
    run = RunDir(tmp_path)
    run.log_file.write_text("update,step,return_mean\n1,100,0.25\n2,200,0.5", encoding="utf-8")  # row 2 is torn
    assert [r["update"] for r in run.log_rows()] == ["1"]
    steps, returns = run.curve()
    assert steps.tolist() == [100.0] and returns.tolist() == [0.25]


def test_a_run_kept_without_its_network_has_a_complete_curve_only_if_its_log_reached_its_budget(tmp_path, agent):
    run = RunDir(tmp_path)
    run.write_config(to_dict(quick("multitask", "lambert")))  # 128 steps
    run.log_file.write_text("update,step,return_mean\n1,64,0.25\n", encoding="utf-8")
    assert not run.curve_is_complete()
    run.log_file.write_text("update,step,return_mean\n1,64,0.25\n2,128,0.5\n", encoding="utf-8")
    assert run.curve_is_complete() and not run.is_finished()  # no network to load, but the curve is whole
    save_checkpoint(run.checkpoint, {"agent": agent.state_dict(), "update": 2, "step": 128, "complete": False})
    assert not run.curve_is_complete()  # a network on disk decides: this one has not finished
