import pytest
import torch

from lambert_tutorial import runtime
from lambert_tutorial.runtime import resolve_device, resolve_precision, use_env_processes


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


def test_precision_auto_is_bf16_only_for_bert_on_cuda():
    cuda, cpu = torch.device("cuda"), torch.device("cpu")
    assert resolve_precision("auto", cuda, "lambert") == "bf16"
    assert resolve_precision("auto", cuda, "cnn-gru") == "fp32"
    assert resolve_precision("auto", cpu, "lambert") == "fp32"
    assert resolve_precision("bf16", cpu, "cnn-gru") == "bf16"
    with pytest.raises(ValueError, match="unknown precision 'fp16'; choose auto, fp32, bf16"):
        resolve_precision("fp16", cpu, "lambert")
