"""analysis/curves.py: runs read back as curves, by setting and model."""

import numpy as np

import pytest

from lambert_tutorial.analysis.curves import first_step_reaching, gap_curve, load_curves, smoothed_curve
from lambert_tutorial.cli.parser import main
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runs.log import RunLog


def fake_run(root, returns, setting="scratch", model="cnn-gru", seed=0):
    """A run directory as train leaves it: its config (the quick preset's) and a log of `returns`."""
    from lambert_tutorial.config import quick, to_dict

    run = root / setting / model / f"seed{seed}"
    log = RunLog(run / "log.csv", ["update", "step", "return_mean"])
    RunDir(run).write_config(to_dict(quick(setting, model, seed)))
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
    steps, loss = RunDir(lambert).curve("loss_mask")
    np.testing.assert_array_equal(steps, [100, 300])
    np.testing.assert_allclose(loss, [0.9, 0.2])
    assert len(RunDir(noml).curve("loss_mask")[0]) == 0
    assert list(load_curves(tmp_path, ("multitask",), column="loss_mask")["multitask"]) == ["lambert"]
    assert list(load_curves(tmp_path, ("multitask",))["multitask"]) == ["lambert", "lambert-noml"]


def test_summarize_prints_the_first_step_at_the_level(tmp_path, capsys):
    run = fake_run(tmp_path, [0.1, 0.5, 0.9, 0.9])
    assert main(["summarize", "--run", str(run), "--level", "0.5", "--window", "1"]) == 0
    out = capsys.readouterr().out
    assert "first reaches 0.5: step 200" in out and "step        400: 0.900" in out


def test_the_gap_curve_is_the_true_missions_probe_minus_the_counterfactual_ones_where_both_probed(tmp_path):
    run = tmp_path / "run"
    columns = ["update", "step", "eval_return/GoToDoor-5x5", "cf_return/GoToDoor-5x5"]
    log = RunLog(run / "log.csv", columns)
    for i, probe in enumerate([None, (0.3, 0.2), None, (0.9, 0.1)], start=1):
        log.append({"update": i, "step": 10 * i, **({} if probe is None else dict(zip(columns[2:], probe)))})
    steps, gap = gap_curve(run, "GoToDoor-5x5")
    np.testing.assert_array_equal(steps, [20, 40])
    np.testing.assert_allclose(gap, [0.1, 0.8])
    log.append({"update": 5, "step": 50, "eval_return/GoToDoor-5x5": 0.5})  # a probe without its counterpart
    with pytest.raises(ValueError, match="different steps"):
        gap_curve(run, "GoToDoor-5x5")
