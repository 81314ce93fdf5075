import json

import pytest
import torch

from lambert_tutorial import runtime
from lambert_tutorial.config import preset_config
from lambert_tutorial.runs.train import train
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
    assert resolve_precision("auto", cuda, has_attention=True) == "bf16"
    assert resolve_precision("auto", cuda, has_attention=False) == "fp32"
    assert resolve_precision("auto", cpu, has_attention=True) == "fp32"
    assert resolve_precision("bf16", cpu, has_attention=False) == "bf16"
    with pytest.raises(ValueError, match="unknown precision 'fp16'; choose auto, fp32, bf16"):
        resolve_precision("fp16", cpu, has_attention=True)


def test_training_flushes_subnormals_while_it_runs_and_says_so_in_its_history(tmp_path):
    if not torch.set_flush_denormal(False):
        pytest.skip("this CPU cannot flush subnormals")
    subnormal = torch.tensor([1e-39])  # below float32's smallest normal, 1.18e-38
    seen = []
    run = train(preset_config("quick", "scratch", "cnn-gru", 0), tmp_path, progress=False,
                on_update=lambda row: seen.append(float(subnormal * 1.0)))
    assert seen and all(value == 0.0 for value in seen)  # flushed to zero inside training
    assert float(subnormal * 1.0) > 0.0  # and kept again after it
    stretches = json.loads((run / "history.json").read_text())["stretches"]
    assert [s["subnormals_flushed"] for s in stretches] == [True]
