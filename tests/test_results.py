import numpy as np

from lambert_tutorial.cli import main
from lambert_tutorial.results import first_step_reaching, load_curves, smoothed_curve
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


def test_summarize_prints_the_first_step_at_the_level(tmp_path, capsys):
    run = fake_run(tmp_path, [0.1, 0.5, 0.9, 0.9])
    assert main(["summarize", "--run", str(run), "--level", "0.5", "--window", "1"]) == 0
    out = capsys.readouterr().out
    assert "first reaches 0.5: step 200" in out and "step        400: 0.900" in out
