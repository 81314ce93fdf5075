import json

import numpy as np

from lambert_tutorial.cli import main
from lambert_tutorial.results import first_step_reaching, load_curves, read_curve, smoothed_curve
from lambert_tutorial.runlog import RunLog


def fake_run(root, returns, setting="scratch", model="cnn-gru", seed=0):
    run = root / setting / model / f"seed{seed}"
    log = RunLog(run / "log.csv", ["update", "step", "return_mean"])
    for i, r in enumerate(returns, start=1):
        log.append({"update": i, "step": 100 * i, **({} if r is None else {"return_mean": r})})
    return run


def test_curves_skip_updates_without_episodes_and_smooth_over_a_window(tmp_path):
    run = fake_run(tmp_path, [0.0, None, 0.3, 0.6, 0.9])
    steps, smooth = smoothed_curve(run, window=2)
    np.testing.assert_array_equal(steps, [100, 300, 400, 500])
    np.testing.assert_allclose(smooth, [0.0, 0.15, 0.45, 0.75])
    assert first_step_reaching(run, 0.4, window=2) == 400
    assert first_step_reaching(run, 0.8, window=2) is None
    curves = load_curves(tmp_path)
    assert list(curves["scratch"]) == ["cnn-gru"] and curves["multitask"] == {}



def test_any_column_reads_as_a_curve_and_models_that_never_log_it_are_left_out(tmp_path):
    lambert = tmp_path / "multitask" / "lambert" / "seed0"
    log = RunLog(lambert / "log.csv", ["update", "step", "return_mean", "loss_mask"])
    for i, loss in enumerate([0.9, None, 0.2], start=1):
        log.append({"update": i, "step": 100 * i, "return_mean": 0.1, **({} if loss is None else {"loss_mask": loss})})
    noml = tmp_path / "multitask" / "lambert-noml" / "seed0"
    log = RunLog(noml / "log.csv", ["update", "step", "return_mean", "loss_mask"])
    log.append({"update": 1, "step": 100, "return_mean": 0.1})
    steps, loss = read_curve(lambert, "loss_mask")
    np.testing.assert_array_equal(steps, [100, 300])
    np.testing.assert_allclose(loss, [0.9, 0.2])
    assert len(read_curve(noml, "loss_mask")[0]) == 0
    assert list(load_curves(tmp_path, ("multitask",), column="loss_mask")["multitask"]) == ["lambert"]
    assert list(load_curves(tmp_path, ("multitask",))["multitask"]) == ["lambert", "lambert-noml"]

def test_summarize_prints_the_first_step_at_the_level(tmp_path, capsys):
    run = fake_run(tmp_path, [0.1, 0.5, 0.9, 0.9])
    assert main(["summarize", "--run", str(run), "--level", "0.5", "--window", "1"]) == 0
    out = capsys.readouterr().out
    assert "first reaches 0.5: step 200" in out and "step        400: 0.900" in out


def test_compare_tabulates_each_runs_changes_and_its_true_and_counterfactual_returns(tmp_path, capsys):
    base = ["train", "--setting", "scratch", "--model", "lambert", "--preset", "quick"]
    assert main(base + ["--out", str(tmp_path / "a")]) == 0
    assert main(base + ["--out", str(tmp_path / "b"), "--set", "ppo.lr=3e-4", "--set", "model.bert.pre_ln=true"]) == 0
    assert main(["evaluate", "--run", str(tmp_path / "b" / "scratch" / "lambert" / "seed0"), "--episodes", "4"]) == 0
    capsys.readouterr()
    assert main(["compare", "--runs", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("| run | changes | env steps |") and len(lines) == 4
    first, second = lines[2].split(" | "), lines[3].split(" | ")
    assert first[1] == "(baseline)" and second[1] == "model.bert.pre_ln=True, ppo.lr=0.0003"
    assert first[2] == second[2] == "128"
    assert "/" in first[4] and first[5] == "-" and "(" in second[5]  # probe in both, evaluate in the second only
    assert "AMD" in second[7] or "Intel" in second[7] or "thr" in second[7]  # from history.json


def test_history_records_each_stretch_of_training_with_its_machine_and_command(tmp_path):
    args = ["train", "--setting", "scratch", "--model", "cnn-gru", "--preset", "quick", "--out", str(tmp_path)]
    assert main(args) == 0 and main(args + ["--steps", "256"]) == 0
    stretches = json.loads((tmp_path / "scratch" / "cnn-gru" / "seed0" / "history.json").read_text())["stretches"]
    assert [(s["from_step"], s["to_step"]) for s in stretches] == [(0, 128), (128, 256)]
    assert all(s["processor"] and s["torch"] and s["device"] == "cpu" and s["wall_s"] > 0 for s in stretches)
    assert stretches[1]["command"].endswith("--steps 256")


def test_figures_of_a_directory_without_runs_is_an_error_and_draws_nothing(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["figures", "--runs", str(tmp_path / "empty"), "--out", str(tmp_path / "figs")]) == 2
    assert "no runs under" in capsys.readouterr().err and not (tmp_path / "figs").exists()
