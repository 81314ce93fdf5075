"""The optional TensorBoard copy of log.csv: the same scalars in RUN/tensorboard/, by env step."""

from __future__ import annotations

import importlib.util
from pathlib import Path

TENSORBOARD_DIR = "tensorboard"


def require_tensorboard() -> None:
    """RuntimeError in one line saying how to install it, where the tensorboard package is missing."""
    if importlib.util.find_spec("tensorboard") is None:
        raise RuntimeError("--tensorboard needs the tensorboard package: pip install -e '.[tensorboard]' "
                           "(or pip install tensorboard)")


class TensorBoardLog:
    """Every column of a log.csv row but `step` as a scalar at that env step (rl-starter-files' x axis)."""

    def __init__(self, run: Path, resumed_at: int = 0):
        """`resumed_at`: the step of the checkpoint a run resumes from; events logged after it are hidden, as the
        rows of log.csv after the last checkpoint are redone."""
        require_tensorboard()
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(str(Path(run) / TENSORBOARD_DIR), purge_step=resumed_at + 1 if resumed_at else None)

    def write(self, row: dict[str, float]) -> None:
        for name, value in row.items():
            if name != "step":
                self.writer.add_scalar(name, value, global_step=row["step"])
        self.writer.flush()  # a killed run keeps what it logged, as log.csv does

    def close(self) -> None:
        self.writer.close()
