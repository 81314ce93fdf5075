import subprocess
import sys

import pytest

from lambert_tutorial.cli import main


def test_demo_tokenizes_a_real_observation_and_runs_every_agent(capsys):
    assert main(["demo", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "mission: 'go to the" in out
    assert "107 tokens, vocabulary of 40" in out
    for name in ("lambert", "lambert-noml", "cnn-gru"):
        assert f"{name}: " in out


def test_module_entry_point_has_help():
    result = subprocess.run([sys.executable, "-m", "lambert_tutorial", "--help"], capture_output=True, text=True)
    assert result.returncode == 0 and "demo" in result.stdout


def test_bad_env_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["demo", "--env", "MiniGrid-Nope-v0"])
    assert exit_info.value.code == 2
    assert "invalid choice: 'MiniGrid-Nope-v0'" in capsys.readouterr().err
