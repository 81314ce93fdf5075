"""analysis/compare.py: the compare table of a directory of runs."""

from lambert_tutorial.cli.parser import main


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


def test_compare_marks_the_baseline_once_and_another_seed_of_it_as_such(tmp_path, capsys):
    base = ["train", "--setting", "scratch", "--model", "cnn-gru", "--preset", "quick", "--out", str(tmp_path)]
    assert main(base) == 0 and main(base + ["--seed", "1"]) == 0
    capsys.readouterr()
    assert main(["compare", "--runs", str(tmp_path)]) == 0
    changes = [line.split(" | ")[1] for line in capsys.readouterr().out.splitlines()[2:]]
    assert changes == ["(baseline)", "none (seed 1)"]
