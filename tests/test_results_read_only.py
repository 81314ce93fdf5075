"""Nothing a user runs changes a shipped result: every subcommand docs/usage.md names that reads runs, pointed at a
copy of results/small, leaves each of its files as it was (outputs go elsewhere, a replacement is refused)."""

import hashlib
import shutil
from pathlib import Path

import pytest

from lambert_tutorial.cli.parser import main

SHIPPED = Path(__file__).resolve().parents[1] / "results" / "small"


def hashes(root: Path) -> dict[str, str]:
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_every_reading_subcommand_leaves_the_shipped_files_as_they_were(tmp_path, capsys):
    copy = Path(shutil.copytree(SHIPPED, tmp_path / "small"))
    before = hashes(copy)
    run = copy / "multitask" / "lambert" / "seed0"
    commands = [
        ["train", "--setting", "multitask", "--model", "lambert", "--seed", "0", "--preset", "small", "--out", str(copy)],
        ["summarize", "--run", str(run)],
        ["compare", "--runs", str(copy / "transfer")],
        ["tables", "--runs", str(copy)],
        ["claims", "--runs", str(copy), "--format", "json"],
        ["health", "--run", str(run)],
        ["figures", "--runs", str(copy), "--out", str(tmp_path / "figures")],
        ["visualize", "--run", str(run), "--gif", str(tmp_path / "play.gif"), "--episodes", "1", "--max-steps", "4"],
        ["demo", "--run", str(run)],
    ]
    for args in commands:
        assert main(args) == 0, args
    assert main(["evaluate", "--run", str(run), "--episodes", "8"]) == 2  # fewer episodes than it holds: refused
    assert "--force" in capsys.readouterr().err
    assert hashes(copy) == before
    assert (tmp_path / "figures" / "reward_curves.png").exists() and (tmp_path / "play.gif").exists()


@pytest.mark.parametrize("name", ["evaluate"])
def test_the_shipped_directory_itself_is_refused_for_a_new_evaluation(name, capsys):
    run = SHIPPED / "transfer" / "cnn-gru" / "seed0"
    assert main([name, "--run", str(run), "--episodes", "5000"]) == 2
    assert "holds a shipped result" in capsys.readouterr().err
