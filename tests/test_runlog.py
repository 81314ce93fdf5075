"""Tests for lambert_tutorial.runlog: CSV log, atomic checkpoints, config."""

import pytest
import torch

from lambert_tutorial.runlog import (
    CheckpointError,
    RunLog,
    config_differences,
    load_checkpoint,
    read_config,
    save_checkpoint,
    write_config,
)

COLUMNS = ["update", "reward", "note"]


class NotATensor:
    """A custom class that weights_only loading must refuse."""

    def __init__(self) -> None:
        self.x = 1


def test_append_rows_round_trip_with_header(tmp_path):
    log = RunLog(tmp_path / "log.csv", COLUMNS)
    log.append({"update": 1, "reward": 0.5, "note": "a"})
    log.append({"update": 2, "reward": 0.25})
    assert (tmp_path / "log.csv").read_text().splitlines()[0] == "update,reward,note"
    # Reopening the same file continues it instead of rewriting the header.
    again = RunLog(tmp_path / "log.csv", COLUMNS)
    assert again.rows() == [
        {"update": "1", "reward": "0.5", "note": "a"},
        {"update": "2", "reward": "0.25", "note": ""},
    ]


def test_unknown_column_rejected_by_name(tmp_path):
    log = RunLog(tmp_path / "log.csv", COLUMNS)
    with pytest.raises(ValueError, match="bogus"):
        log.append({"update": 1, "bogus": 3})
    assert log.rows() == []


def test_update_column_required(tmp_path):
    with pytest.raises(ValueError, match="update"):
        RunLog(tmp_path / "log.csv", ["reward"])


def test_truncate_keeps_rows_up_to_update_and_drops_torn_line(tmp_path):
    path = tmp_path / "log.csv"
    log = RunLog(path, COLUMNS)
    for u in range(1, 6):
        log.append({"update": u, "reward": u / 10})
    with open(path, "a") as f:
        f.write("6,0.")  # a row torn by a kill: no trailing newline
    assert [r["update"] for r in log.rows()] == ["1", "2", "3", "4", "5"]
    log.truncate(3)
    assert [r["update"] for r in log.rows()] == ["1", "2", "3"]
    assert path.read_text().endswith("\n")
    log.append({"update": 4, "reward": 9})
    assert [r["update"] for r in log.rows()] == ["1", "2", "3", "4"]
    assert not [p for p in tmp_path.iterdir() if p.name != "log.csv"]


def test_truncate_drops_torn_line_even_when_all_rows_kept(tmp_path):
    path = tmp_path / "log.csv"
    log = RunLog(path, COLUMNS)
    log.append({"update": 1})
    with open(path, "a") as f:
        f.write("2,0.3")
    log.truncate(100)
    assert path.read_text() == "update,reward,note\n1,,\n"


def test_mismatched_header_refused_naming_both(tmp_path):
    path = tmp_path / "log.csv"
    RunLog(path, COLUMNS)
    with pytest.raises(ValueError) as err:
        RunLog(path, ["update", "loss"])
    assert "note" in str(err.value) and "loss" in str(err.value)


def test_a_log_written_before_a_column_was_added_gains_it_keeping_its_rows(tmp_path):
    path = tmp_path / "log.csv"
    old = RunLog(path, ["update", "loss"])
    old.append({"update": 1, "loss": 0.5})
    new = RunLog(path, ["update", "loss", "grad_norm"])  # a newer version resumes the run
    new.append({"update": 2, "loss": 0.4, "grad_norm": 1.5})
    assert new.rows() == [{"update": "1", "loss": "0.5", "grad_norm": ""},
                          {"update": "2", "loss": "0.4", "grad_norm": "1.5"}]


def test_checkpoint_round_trip(tmp_path):
    state = {
        "model": {"w": torch.randn(3, 4), "b": torch.zeros(4)},
        "opt": {"step": 7, "groups": [{"lr": 1e-3, "names": ["w", "b"]}]},
        "update": 12,
    }
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, state)
    loaded = load_checkpoint(path)
    assert torch.equal(loaded["model"]["w"], state["model"]["w"])
    assert torch.equal(loaded["model"]["b"], state["model"]["b"])
    assert loaded["opt"] == state["opt"] and loaded["update"] == 12
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]


def test_interrupted_save_keeps_old_checkpoint_and_no_temp(tmp_path, monkeypatch):
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, {"update": 1, "w": torch.ones(5)})

    def failing_save(obj, f, *args, **kwargs):
        f.write(b"PK\x03\x04 partial")
        raise KeyboardInterrupt("killed mid-save")

    monkeypatch.setattr(torch, "save", failing_save)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, {"update": 2, "w": torch.zeros(5)})
    monkeypatch.undo()
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]
    loaded = load_checkpoint(path)
    assert loaded["update"] == 1 and torch.equal(loaded["w"], torch.ones(5))


def test_missing_checkpoint_names_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.pt"):
        load_checkpoint(tmp_path / "nope.pt")


def test_truncated_checkpoint_raises_checkpoint_error(tmp_path):
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, {"w": torch.randn(100, 100)})
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(path)
    assert str(path) in str(err.value) and "damaged" in str(err.value)
    assert "delete" in str(err.value)


def test_checkpoint_with_custom_object_refused(tmp_path):
    path = tmp_path / "checkpoint.pt"
    torch.save({"obj": NotATensor()}, path)
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(path)
    assert str(path) in str(err.value) and "safety" in str(err.value)
    assert "damaged" not in str(err.value)


def test_config_write_read_and_differences(tmp_path):
    config = {"seed": 1, "ppo": {"lr": 3e-4, "clip": 0.2}, "env": {"name": "MiniGrid", "size": [5, 5]}}
    write_config(tmp_path, config)
    assert read_config(tmp_path) == config
    text = (tmp_path / "config.json").read_text()
    assert text.index('"env"') < text.index('"ppo"') < text.index('"seed"')
    assert config_differences(read_config(tmp_path), config) == []
    wanted = {"seed": 1, "ppo": {"lr": 1e-4, "clip": 0.2, "epochs": 4}, "env": {"size": (5, 5)}}
    assert config_differences(config, wanted) == ["env.name", "ppo.epochs", "ppo.lr"]
    assert [p.name for p in tmp_path.iterdir()] == ["config.json"]


def test_read_config_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="config.json"):
        read_config(tmp_path)
    (tmp_path / "config.json").write_text("{not json")
    with pytest.raises(ValueError, match="config.json"):
        read_config(tmp_path)
