"""Helpers the test files share (fixtures live in conftest.py)."""

import csv
import shutil
import socket
from pathlib import Path

import torch
from minigrid.core.constants import DIR_TO_VEC

from lambert_tutorial.cli.parser import main
from lambert_tutorial.envs import scene_things

RUN_FILES = {"config.json", "log.csv", "checkpoint.pt", "history.json", "train.lock"}  # the OS lock's file stays

# Debian's chromium, driven by Playwright with no browser download; the flags keep it off this machine's network
CHROMIUM = shutil.which("chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


TRAIN = ["train", "--setting", "scratch", "--model", "cnn-gru", "--preset", "quick", "--out", "{out}"]


def read_log(run: Path) -> list[dict]:
    with open(run / "log.csv", newline="") as f:
        return list(csv.DictReader(f))


def assert_same(a, b, where: str = "checkpoint") -> None:
    """Nested dicts/lists of tensors and plain values are exactly equal (torch.equal for tensors)."""
    assert type(a) is type(b), where
    if isinstance(a, torch.Tensor):
        assert a.dtype == b.dtype and torch.equal(a, b), where
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    else:
        assert a == b, where


def copy_of(finished: Path, tmp_path: Path) -> tuple[Path, Path]:
    """A copy of the finished --out and its run directory."""
    out = shutil.copytree(finished, tmp_path / "out")
    return out, out / "scratch" / "cnn-gru" / "seed0"


def files_of(directory: Path) -> dict[str, bytes]:
    """Every file under a directory with its bytes: to show that nothing was written."""
    return {str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}


def train_args(out: Path, *extra: str) -> list[str]:
    return ["train", "--setting", "scratch", "--model", "cnn-gru", "--preset", "quick", "--out", str(out),
            "--steps", "192", *extra]  # one more update than `finished` has: a resume would write


def refused(args: list[str], capsys) -> str:
    """Run the CLI, expect exit code 2 and one line on stderr; returns that line."""
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("lambert-tutorial"), err
    return err


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


MISSION = "go to the blue door"


SCENE = 94  # GoToDoor-5x5, reset seed 94: target blue, a red door besides and no purple one


def door_position(env, color):
    (pos,) = [p for c, t, p in scene_things(env) if (c, t) == (color, "door")]
    return pos


def stand_facing(env, pos):
    """Put the agent on a free cell beside `pos`, facing it (a forced state: no policy needed)."""
    base = env.unwrapped
    for direction, (dx, dy) in enumerate(DIR_TO_VEC):
        x, y = pos[0] - dx, pos[1] - dy
        if 0 < x < base.width - 1 and 0 < y < base.height - 1 and base.grid.get(x, y) is None:
            base.agent_pos, base.agent_dir = (x, y), direction
            return
    raise AssertionError(f"no free cell beside {pos}")
