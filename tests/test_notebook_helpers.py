"""The notebooks' shared helpers: their modes never let quick mode touch results/ or runs/."""

import pytest

import lambert_tutorial.notebook as notebook
from lambert_tutorial.notebook import parameters, runs_are_complete
from lambert_tutorial.sweep import sweep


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
