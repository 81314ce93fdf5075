"""figures/paper.py: the paper's figures from a directory of runs."""

from lambert_tutorial.cli.parser import main


def test_figures_of_a_directory_without_runs_is_an_error_and_draws_nothing(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["figures", "--runs", str(tmp_path / "empty"), "--out", str(tmp_path / "figs")]) == 2
    assert "no runs under" in capsys.readouterr().err and not (tmp_path / "figs").exists()
