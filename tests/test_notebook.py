"""The notebooks' shared helpers: their modes never let quick mode touch results/ or runs/."""

import pytest

import lambert_tutorial.notebook as notebook
from lambert_tutorial.envs import GOTO_DOOR
from lambert_tutorial.health import COLLAPSE_TOLERANCE
from lambert_tutorial.notebook import (always_trains, finished_run, parameters, read_only, runs_are_complete,
                                      train_live)
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runs.files import save_checkpoint
from lambert_tutorial.runs.sweep import sweep


def test_quick_mode_trains_in_a_fresh_temporary_directory_outside_results_and_runs(monkeypatch):
    monkeypatch.setenv("LAMBERT_QUICK", "1")
    first, second = parameters(), parameters(train_yourself=True)
    for p in (first, second):
        assert p.quick and p.trains and p.preset == "quick" and p.seeds == [0]
        assert p.runs.is_dir() and list(p.runs.iterdir()) == []
        assert notebook.REPO not in p.runs.parents  # so runs/quick of `reproduce --preset quick` is never seen
    assert first.runs != second.runs


def test_the_default_mode_reads_the_shipped_runs_and_training_yourself_writes_under_runs(monkeypatch, tmp_path):
    monkeypatch.setenv("LAMBERT_QUICK", "0")
    monkeypatch.setattr(notebook, "SHIPPED", tmp_path / "results" / "small")
    with pytest.raises(FileNotFoundError, match="set TRAIN = True to train them yourself"):
        parameters()
    (tmp_path / "results" / "small" / "scratch" / "lambert" / "seed0").mkdir(parents=True)
    (tmp_path / "results" / "small" / "scratch" / "lambert" / "seed0" / "log.csv").write_text("update\n")
    shipped = parameters()
    assert not shipped.trains and shipped.runs == notebook.SHIPPED and shipped.seeds == [0, 1, 2]
    own = parameters(train_yourself=True)
    assert own.trains and own.runs == notebook.REPO / "runs" / "small" and own.preset == "small"


def test_runs_are_complete_checks_every_update_of_every_seed(monkeypatch):
    monkeypatch.setenv("LAMBERT_QUICK", "1")
    p = parameters()
    sweep("quick", p.runs, seeds=(0,), models=("cnn-gru",), settings=("scratch",), progress=False)
    assert runs_are_complete(p, "scratch", models=("cnn-gru",))
    log = p.runs / "scratch" / "cnn-gru" / "seed0" / "log.csv"
    log.write_text("".join(log.read_text().splitlines(keepends=True)[:-1]))  # the last update's row lost
    with pytest.raises(AssertionError):
        runs_are_complete(p, "scratch", models=("cnn-gru",))


def test_the_live_run_trains_in_every_mode_into_a_fresh_temporary_directory(monkeypatch):
    shipped = notebook.Parameters(quick=False, trains=False, preset="small", seeds=[0, 1, 2], runs=notebook.SHIPPED)
    monkeypatch.setenv("LAMBERT_QUICK", "1")
    for mode, preset in ((shipped, "small"), (parameters(), "quick")):
        live = always_trains(mode, "small")
        assert live.trains and live.preset == preset and live.seeds == [0] and list(live.runs.iterdir()) == []
        assert notebook.REPO not in live.runs.parents and live.runs != mode.runs


def test_train_live_takes_the_task_and_steps_draws_the_target_and_every_point(monkeypatch):
    monkeypatch.setenv("LAMBERT_QUICK", "1")
    live = always_trains(parameters(), "small")
    fig = train_live(live, "scratch", models=("cnn-gru",), env=GOTO_DOOR, steps=192, target=0.8)  # 3 quick updates
    run = RunDir.of(live.runs, "scratch", "cnn-gru", 0)
    config = run.read_config()
    assert config["envs"]["scratch"] == [GOTO_DOOR] and config["total_steps"] == 192
    target, curve = fig.axes[0].get_lines()
    assert list(target.get_ydata()) == [0.8, 0.8] and target.get_linestyle() == "--"
    steps, returns = run.curve()
    assert list(curve.get_xdata()) == list(steps) == [64.0, 128.0, 192.0] and list(curve.get_ydata()) == list(returns)
    assert fig.axes[0].get_title().startswith("scratch, GoToDoor-5x5: done in")


def test_train_live_trains_runs_side_by_side_with_overrides_and_draws_each_return_and_gap(monkeypatch):
    monkeypatch.setenv("LAMBERT_QUICK", "1")
    live = always_trains(parameters(), "small")
    fig = train_live(live, "scratch", models=("lambert", "lambert-noml"), overrides=("ppo.epochs=1",), jobs=2,
                     gap=True)
    returns, gaps = fig.axes
    assert gaps.get_ylabel().startswith("gap") and returns.get_xlim() == gaps.get_xlim()
    for model, line, gap_line in zip(("lambert", "lambert-noml"), returns.get_lines(), gaps.get_lines()[1:]):
        run = RunDir.of(live.runs, "scratch", model, 0)
        assert run.read_config()["ppo"]["epochs"] == 1 and run.is_finished()
        assert list(line.get_xdata()) == list(run.curve()[0])
        true, false = run.curve("eval_return/GoToObject-6x6-N2")[1], run.curve("cf_return/GoToObject-6x6-N2")[1]
        assert list(gap_line.get_ydata()) == list(true - false) and len(true) > 0
    with pytest.raises(ValueError, match="ppo.epochs"):  # refused before any run starts
        train_live(always_trains(parameters(), "small"), "scratch", overrides=("ppo.epochs=many",))


def test_train_live_draws_committed_runs_with_their_health_and_refuses_ones_of_other_values(monkeypatch):
    """Reading, not training: the runs' logs drawn as they are, pi's spread on a log scale beside the return and the
    gap, the collapse line on it; a run trained with other values, or none, is refused rather than drawn."""
    monkeypatch.setenv("LAMBERT_QUICK", "1")
    live = always_trains(parameters(), "small")
    train_live(live, "scratch", models=("lambert", "lambert-noml"), overrides=("ppo.epochs=1",), jobs=2)
    committed = read_only(live.runs, preset="quick")
    stamps = {model: RunDir.of(live.runs, "scratch", model, 0).log_file.stat().st_mtime_ns
              for model in ("lambert", "lambert-noml")}
    fig = train_live(committed, "scratch", models=("lambert", "lambert-noml"), overrides=("ppo.epochs=1",),
                     gap=True, health=True)
    returns, gaps, spread = fig.axes
    assert spread.get_yscale() == "log" and returns.get_xlim() == spread.get_xlim()
    floor, *lines = spread.get_lines()
    assert list(floor.get_ydata()) == [COLLAPSE_TOLERANCE] * 2
    for model, line in zip(("lambert", "lambert-noml"), lines):
        run = RunDir.of(live.runs, "scratch", model, 0)
        assert list(line.get_ydata()) == list(run.curve("pi_spread")[1]) and len(line.get_ydata()) == 2
        assert run.log_file.stat().st_mtime_ns == stamps[model]  # nothing trained again
    assert "the committed runs" in returns.get_title()
    with pytest.raises(ValueError, match="other values: ppo.epochs"):
        train_live(committed, "scratch", models=("lambert",))
    with pytest.raises(FileNotFoundError, match="no run to draw"):
        train_live(committed, "scratch", models=("cnn-gru",), overrides=("ppo.epochs=1",))


def test_finished_run_names_only_a_run_trained_to_its_end(tmp_path):
    run = RunDir.of(tmp_path, "multitask", "lambert", 0)
    assert finished_run(tmp_path, "multitask", "lambert") is None  # nothing there
    save_checkpoint(run.checkpoint, {"agent": {}, "update": 3, "step": 192, "complete": False})
    assert finished_run(tmp_path, "multitask", "lambert") is None  # still training
    save_checkpoint(run.checkpoint, {"agent": {}, "update": 100, "step": 806_400, "complete": True})
    assert finished_run(tmp_path, "multitask", "lambert") == run


def test_reading_a_setting_needs_every_shipped_run_of_it_finished(monkeypatch, tmp_path):
    monkeypatch.setenv("LAMBERT_QUICK", "0")
    monkeypatch.setattr(notebook, "SHIPPED", tmp_path / "results" / "small")
    for model in ("lambert", "lambert-noml", "cnn-gru"):
        for seed in (0, 1, 2):
            run = tmp_path / "results" / "small" / "scratch" / model / f"seed{seed}"
            run.mkdir(parents=True)
            (run / "log.csv").write_text("update\n")
            save_checkpoint(run / "weights.pt", {"agent": {}, "update": 1, "step": 1, "complete": True})
    assert parameters(needs=("scratch",)).runs == notebook.SHIPPED
    with pytest.raises(FileNotFoundError, match=r"0 of 9 shipped multitask runs .* \(not yet: lambert/seed0, "):
        parameters(needs=("multitask",))
    save_checkpoint(tmp_path / "results/small/scratch/cnn-gru/seed2/weights.pt",
                    {"agent": {}, "update": 1, "step": 1, "complete": False})  # still training
    with pytest.raises(FileNotFoundError, match=r"8 of 9 shipped scratch runs .*\(not yet: cnn-gru/seed2\); set TRAIN"):
        parameters().require("scratch")
    parameters(train_yourself=True).require("scratch")  # training yourself needs nothing shipped
