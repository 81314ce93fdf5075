"""runs/history.py: history.json, each stretch of training with its machine and command."""

import json

from lambert_tutorial.cli.parser import main


def test_history_records_each_stretch_of_training_with_its_machine_and_command(tmp_path):
    args = ["train", "--setting", "scratch", "--model", "cnn-gru", "--preset", "quick", "--out", str(tmp_path)]
    assert main(args) == 0 and main(args + ["--steps", "256"]) == 0
    stretches = json.loads((tmp_path / "scratch" / "cnn-gru" / "seed0" / "history.json").read_text())["stretches"]
    assert [(s["from_step"], s["to_step"]) for s in stretches] == [(0, 128), (128, 256)]
    assert all(s["processor"] and s["torch"] and s["device"] == "cpu" and s["wall_s"] > 0 for s in stretches)
    assert stretches[1]["command"].endswith("--steps 256")
