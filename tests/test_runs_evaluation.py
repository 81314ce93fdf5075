"""`evaluate` never loses a better or a shipped evaluation by accident: it refuses, in one line naming the file and
the way out, before playing anything; `--force` replaces, `--out` writes elsewhere."""

import hashlib
import shutil
from pathlib import Path

from helpers import refused

from lambert_tutorial.cli.parser import main
from lambert_tutorial.runs.directory import RunDir

SHIPPED = Path(__file__).resolve().parents[1] / "results" / "small" / "scratch" / "cnn-gru" / "seed0"


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_fewer_episodes_than_the_evaluation_there_are_refused_unless_forced_or_written_elsewhere(tmp_path, capsys):
    copy = RunDir(shutil.copytree(SHIPPED, tmp_path / "seed0"))
    before = digest(copy.per_mission_file)
    err = refused(["evaluate", "--run", str(copy.path), "--episodes", "4"], capsys)
    assert "an evaluation of 1,024 episodes; this one would play 4" in err and "--force" in err and "--out" in err
    assert digest(copy.per_mission_file) == before
    other = tmp_path / "elsewhere" / "few.json"
    assert main(["evaluate", "--run", str(copy.path), "--episodes", "4", "--out", str(other)]) == 0
    out, err = capsys.readouterr()
    assert f"wrote {other} (4 episodes)" in out and digest(copy.per_mission_file) == before
    assert "evaluate, true mission" in err and "evaluate, counterfactual" in err  # its progress, as train shows
    assert main(["evaluate", "--run", str(copy.path), "--episodes", "4", "--force"]) == 0
    assert copy.per_mission()["episodes"] == 4


def test_a_shipped_evaluation_is_refused_even_with_more_episodes(capsys):
    before = digest(SHIPPED / "per_mission.json")
    err = refused(["evaluate", "--run", str(SHIPPED), "--episodes", "2000"], capsys)
    assert "holds a shipped result" in err and digest(SHIPPED / "per_mission.json") == before
