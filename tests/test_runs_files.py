"""runs/files.py: atomic writes and checkpoints that load with weights_only=True, with errors naming the file."""

import pytest
import torch

from lambert_tutorial.runs.files import CheckpointError, load_checkpoint, save_checkpoint


class NotATensor:
    """A custom class that weights_only loading must refuse."""

    def __init__(self) -> None:
        self.x = 1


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
