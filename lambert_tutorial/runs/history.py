"""history.json: each stretch of a run's training (a run may resume on another machine), and the index of them
that results/<preset>/runs.json ships."""

from __future__ import annotations

import time
from pathlib import Path

from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runs.files import write_json
from lambert_tutorial.runtime import machine


class History:
    """RUN/history.json, kept current: one entry per stretch of training, this one appended at its first update."""

    def __init__(self, run: RunDir, step: int, device: str, command: str, subnormals_flushed: bool):
        self.path = run.history_file
        self.stretches = run.stretches()
        self.entry = {**machine(), "device": device, "command": command, "subnormals_flushed": subnormals_flushed,
                      "started": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "from_step": step, "to_step": step,
                      "wall_s": 0.0}

    def update(self, step: int, seconds: float) -> None:
        if not self.stretches or self.stretches[-1] is not self.entry:
            self.stretches.append(self.entry)
        self.entry["to_step"], self.entry["wall_s"] = step, self.entry["wall_s"] + seconds
        write_json(self.path, {"stretches": self.stretches})


def index_runs(root: Path) -> Path:
    """Write ROOT/runs.json: every run under `root` with the machines, torch, device, command and wall time of
    each of its stretches of training (from their history.json), and its total wall time."""
    root = Path(root)
    runs = {}
    for history in sorted(root.rglob(RunDir.HISTORY)):
        stretches = RunDir(history.parent).stretches()
        runs[history.parent.relative_to(root).as_posix()] = {
            "wall_h": round(sum(s["wall_s"] for s in stretches) / 3600, 3),
            "steps": stretches[-1]["to_step"] if stretches else 0,
            "stretches": [{k: s[k] for k in ("processor", "cpu_count", "threads", "torch", "device", "gpu", "command",
                                             "started", "from_step", "to_step", "wall_s")} for s in stretches],
        }
    write_json(root / "runs.json", {"runs": runs})
    return root / "runs.json"
