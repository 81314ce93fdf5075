"""scripts/gpu_check.py, which no CPU machine can run for real: its plan, its steps on CPU, and the refusal of cuda."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from lambert_tutorial.cli.parser import main

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "gpu_check.py"


def gpu_check(out: Path, *flags: str) -> dict:
    """Run the script as a user would; its JSON."""
    done = subprocess.run([sys.executable, str(SCRIPT), str(out), *flags], capture_output=True, text=True,
                          timeout=400)
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads((out / "gpu_check.json").read_text())


def test_the_plan_installs_a_cuda_torch_first_then_benches_and_trains_on_cuda_within_8_minutes(tmp_path):
    report = gpu_check(tmp_path, "--dry-run")
    steps = {s["name"]: s["command"] for s in report["steps"]}
    assert list(steps) == ["venv", "install_cuda_torch", "install_project", "environment", "bench", "train_fp32",
                           "train_bf16"]
    assert steps["install_cuda_torch"].endswith(" torch==2.13.0")  # the tested version, as constraints.txt pins it
    assert "--device cuda" in steps["bench"] and "--only matmul_gflops lambert" in steps["bench"]
    for precision in ("fp32", "bf16"):
        assert f"--preset paper --steps 24192 --device cuda --precision {precision}" in steps[f"train_{precision}"]
    assert sum(s["limit_s"] for s in report["steps"]) <= report["budget_s"] < 8 * 60  # each step time-limited
    assert all(s["status"] == "planned" for s in report["steps"])
    assert [p.name for p in tmp_path.iterdir()] == ["gpu_check.json"]


def test_it_installs_the_tested_torch_as_a_cuda_build_and_constrains_everything_else(tmp_path):
    spec = importlib.util.spec_from_file_location("gpu_check", SCRIPT)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    source = tmp_path / "constraints.txt"
    source.write_text("# tested\ntorch==2.13.0+cpu\ntorchvision==0.29.1\n torch >= 2\nnumpy==2.4.6\n")
    assert script.tested_torch(source) == "torch==2.13.0"  # the version, not its CPU build
    assert script.tested_torch(tmp_path / "missing.txt") == "torch"
    assert script.constraints_without_torch(tmp_path / "missing.txt", tmp_path) == []
    flag, path = script.constraints_without_torch(source, tmp_path)
    assert flag == "-c" and Path(path).read_text() == "# tested\ntorchvision==0.29.1\nnumpy==2.4.6\n"


def test_its_steps_run_on_cpu_and_their_figures_land_in_one_json(tmp_path):
    report = gpu_check(tmp_path, "--smoke")  # the same commands with cpu, the quick preset, 1 update each
    assert report["ok"] and [s["status"] for s in report["steps"]] == ["ok"] * 4
    assert report["environment"]["torch"] == torch.__version__
    kernels = report["bench"]["lambert"]
    assert kernels["update_samples_per_s"]["median"] > 0 and kernels["update_bf16_samples_per_s"]["median"] > 0
    for precision in ("fp32", "bf16"):
        train = report["train"][precision]
        assert train["steps"] == 64 and len(train["fps"]) == 1 and train["device"] == "cpu"


@pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present")
def test_bench_on_cuda_without_a_gpu_is_refused_in_one_line(tmp_path, capsys):
    assert main(["bench", "--device", "cuda", "--only", "matmul_gflops", "--out", str(tmp_path / "b.json")]) == 2
    err = capsys.readouterr().err
    assert err == "lambert-tutorial bench: error: device 'cuda' requested but torch sees no CUDA GPU\n"
    assert not (tmp_path / "b.json").exists()
