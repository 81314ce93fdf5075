"""`lambert-tutorial explore`: the app is one notebook cell that builds the explorer of a sweep's runs, and the
command says how to install Voila where it is missing (tests/test_browser.py serves it in a browser)."""

import importlib.util

import pytest

from lambert_tutorial.cli.parser import main
from lambert_tutorial.envs import FETCH
from lambert_tutorial.figures.explorer import Explorer
from lambert_tutorial.figures.explorer_app import app_notebook


def test_the_app_is_one_cell_that_builds_the_explorer_of_the_runs_it_names(tmp_path):
    notebook = app_notebook(tmp_path, seed=3, env_id=FETCH)
    (cell,) = notebook.cells
    assert cell.cell_type == "code" and str(tmp_path.resolve()) in cell.source
    scope: dict = {}
    *setup, last = cell.source.strip().splitlines()
    exec("\n".join(setup), scope)  # noqa: S102 - the app's own code, as its kernel runs it
    explorer = eval(last, scope)  # noqa: S307 - the cell's last line: what Voila shows
    assert isinstance(explorer, Explorer)
    assert [a.label for a in explorer.agents] == ["lamBERT (prop.)", "lamBERT (w/o ML)"]
    assert not any(a.trained for a in explorer.agents)  # no runs there: untrained, and saying so
    assert all(r.seed >= 3 and r.env_id == FETCH for r in explorer.recordings)


def test_explore_without_voila_says_how_to_install_it(monkeypatch, capsys):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "voila" else real(name, *a))
    assert main(["explore", "--port", "8899"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install -c constraints.txt -e '.[notebooks]'" in err


@pytest.mark.parametrize("port", ["0", "-1", "x"])
def test_explore_refuses_a_bad_port_in_one_line(port, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["explore", "--port", port])
    assert stop.value.code == 2 and "--port" in capsys.readouterr().err
