"""Tests for lambert_tutorial.runs.rng_state: the global random streams survive a trip through a checkpoint."""

import random

import numpy as np
import pytest
import torch

from lambert_tutorial.runs.files import load_checkpoint, save_checkpoint
from lambert_tutorial.runs.rng_state import capture_rng, restore_rng


def _draws():
    return (
        [random.random() for _ in range(3)] + [random.gauss(0, 1)],
        np.random.rand(3).tolist() + [np.random.standard_normal()],
        torch.rand(3).tolist() + torch.randn(1).tolist(),
    )


def test_rng_capture_restore_is_exact_through_checkpoint(tmp_path):
    random.seed(1)
    np.random.seed(2)
    torch.manual_seed(3)
    random.gauss(0, 1)  # leave a cached gaussian in both python and numpy state
    np.random.standard_normal()
    path = tmp_path / "rng.pt"
    save_checkpoint(path, {"rng": capture_rng()})
    first = _draws()
    _draws()  # move every stream on so restore has something to undo
    restore_rng(load_checkpoint(path)["rng"])
    assert _draws() == first


def test_restore_rng_rejects_incomplete_state():
    with pytest.raises(ValueError, match="numpy"):
        restore_rng({"python": {}, "torch": torch.get_rng_state()})
