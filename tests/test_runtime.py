import pytest
import torch

from lambert_tutorial import runtime
from lambert_tutorial.runtime import resolve_device, use_env_processes


def test_env_processes_on_off_and_auto_by_core_count(monkeypatch):
    assert use_env_processes("on") and not use_env_processes("off")
    monkeypatch.setattr(runtime.os, "cpu_count", lambda: 2)
    assert not use_env_processes("auto")
    monkeypatch.setattr(runtime.os, "cpu_count", lambda: 16)
    assert use_env_processes("auto")


def test_bad_env_processes_and_device_are_named():
    with pytest.raises(ValueError, match="unknown env_processes 'yes'; choose auto, on, off"):
        use_env_processes("yes")
    with pytest.raises(ValueError, match="unknown device 'gpu'"):
        resolve_device("gpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="torch sees no CUDA GPU"):
            resolve_device("cuda")
