"""A run directory, DIR/<setting>/<model>/seed<S>: the one place that knows its files and how to read them back."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from lambert_tutorial.agents import make_agent
from lambert_tutorial.config import ExperimentConfig, from_dict
from lambert_tutorial.runs.files import load_checkpoint, save_checkpoint, write_json
from lambert_tutorial.runs.log import complete_rows
from lambert_tutorial.tokenizer import Tokenizer


class RunDir:
    """One run's directory and its files:

    - config.json: the run's ExperimentConfig (to_dict);
    - log.csv: one row per update (runs/log.py);
    - checkpoint.pt: while a run trains, everything a resume needs;
    - weights.pt: a finished run as results/ ships it, the agent's weights and where it stopped;
    - history.json: each stretch of its training (machine, torch, device, command, steps, wall time);
    - per_mission.json: what `evaluate` measured on its final agent;
    - train.lock and train.pid: while a train writes there, its OS lock and who holds it (runs/lock.py).
    """

    CONFIG = "config.json"
    LOG = "log.csv"
    CHECKPOINT = "checkpoint.pt"
    WEIGHTS = "weights.pt"
    HISTORY = "history.json"
    PER_MISSION = "per_mission.json"
    LOCK = "train.lock"  # stays on release: unlinking a lock file can let two trains lock two different files
    HOLDER = "train.pid"  # pid and host of the train holding the lock (the OS lock cannot name its holder)

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)

    @classmethod
    def of(cls, out: str | os.PathLike[str], setting: str, model: str, seed: int) -> RunDir:
        """DIR/<setting>/<model>/seed<S>, the contract's layout."""
        return cls(Path(out) / setting / model / f"seed{seed}")

    @classmethod
    def holding(cls, path: str | os.PathLike[str]) -> RunDir:
        """The run of a directory or of one of its .pt files."""
        path = Path(path)
        return cls(path.parent if path.suffix == ".pt" else path)

    @property
    def seed(self) -> int:
        """The seed its directory is named by (seed<S>)."""
        return int(self.path.name.removeprefix("seed"))

    def __fspath__(self) -> str:
        return os.fspath(self.path)

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, RunDir) and other.path == self.path

    def __hash__(self) -> int:
        return hash(self.path)

    # --- its files ---
    @property
    def config_file(self) -> Path:
        return self.path / self.CONFIG

    @property
    def log_file(self) -> Path:
        return self.path / self.LOG

    @property
    def checkpoint(self) -> Path:
        return self.path / self.CHECKPOINT

    @property
    def weights(self) -> Path:
        return self.path / self.WEIGHTS

    @property
    def history_file(self) -> Path:
        return self.path / self.HISTORY

    @property
    def per_mission_file(self) -> Path:
        return self.path / self.PER_MISSION

    @property
    def lock_file(self) -> Path:
        return self.path / self.LOCK

    @property
    def holder_file(self) -> Path:
        return self.path / self.HOLDER

    def is_run(self) -> bool:
        """It holds a run: a config.json and a log.csv."""
        return self.config_file.is_file() and self.log_file.is_file()

    # --- its config ---
    def read_config(self) -> dict:
        """config.json as a dict, with errors that name the file."""
        if not self.config_file.is_file():
            raise FileNotFoundError(f"no run config at {self.config_file}")
        try:
            config = json.loads(self.config_file.read_text(encoding="utf-8"))
        except json.JSONDecodeError as e:
            raise ValueError(f"{self.config_file} is not valid JSON ({e}); fix or delete it") from e
        if not isinstance(config, dict):
            raise ValueError(f"{self.config_file} holds a {type(config).__name__}, expected a JSON object")
        return config

    def config(self) -> ExperimentConfig:
        """The run's ExperimentConfig (a field newer than its config.json takes the value it was trained with)."""
        return from_dict(self.read_config())

    def write_config(self, config: dict) -> None:
        write_json(self.config_file, config)

    # --- its state ---
    def final_state(self) -> dict:
        """The latest state ('agent', 'update', 'step', 'complete'): checkpoint.pt, else the shipped weights.pt."""
        for path in (self.checkpoint, self.weights):
            if path.is_file():
                return load_checkpoint(path)
        raise FileNotFoundError(f"no {self.CHECKPOINT} or {self.WEIGHTS} in {self.path} (expected a run directory "
                                "such as runs/multitask/lambert/seed0)")

    def is_finished(self) -> bool:
        """The run has trained to its end, as its checkpoint or shipped weights record."""
        try:
            return bool(self.final_state()["complete"])
        except FileNotFoundError:
            return False

    def curve_is_complete(self) -> bool:
        """Its log.csv covers the whole budget: the checkpoint or weights say so where the run kept them, else (a
        run shipped without its network) the log's last row reached the config's total steps."""
        if self.checkpoint.is_file() or self.weights.is_file():
            return self.is_finished()
        rows = self.log_rows() if self.is_run() else []
        return bool(rows) and int(float(rows[-1]["step"])) >= self.config().total_steps

    def load_agent(self, device: str | torch.device = "cpu") -> tuple[ExperimentConfig, torch.nn.Module, Tokenizer]:
        """The run's config and its agent (in eval mode) with its latest weights, and the tokenizer."""
        weights = self.final_state()["agent"]
        cfg = self.config()
        tokenizer = Tokenizer()
        agent = make_agent(cfg.model, tokenizer).to(device)
        agent.load_state_dict(weights)
        return cfg, agent.eval(), tokenizer

    def keep_final_weights(self) -> Path:
        """Replace a finished run's checkpoint.pt by weights.pt, its final weights only (optimizer, RNG, envs
        dropped)."""
        if self.weights.is_file() and not self.checkpoint.exists():
            return self.weights
        state = load_checkpoint(self.checkpoint)
        if not state["complete"]:
            raise ValueError(f"{self.path} is not finished (step {state['step']:,}); only a finished run keeps "
                             "weights only")
        save_checkpoint(self.weights, {k: state[k] for k in ("agent", "update", "step", "complete", "wall_s")})
        self.checkpoint.unlink()
        return self.weights

    # --- what it wrote ---
    def log_rows(self) -> list[dict[str, str]]:
        """log.csv's complete rows as dicts of strings (not a row that a live run is still writing)."""
        return complete_rows(self.log_file)

    def log_numbers(self) -> list[dict[str, float]]:
        """log_rows as numbers, empty cells NaN."""
        return [{k: float(v) if v else math.nan for k, v in row.items()} for row in self.log_rows()]

    def curve(self, column: str = "return_mean") -> tuple[np.ndarray, np.ndarray]:
        """(env steps, `column`) of log.csv: by default the mean return; updates where the column is empty (no
        finished episode, or a measure the model does not have) left out."""
        rows = [r for r in self.log_rows() if r.get(column) not in ("", None)]
        return np.array([float(r["step"]) for r in rows]), np.array([float(r[column]) for r in rows])

    def per_mission(self) -> dict | None:
        """per_mission.json, or None before the run is evaluated."""
        if not self.per_mission_file.is_file():
            return None
        return json.loads(self.per_mission_file.read_text(encoding="utf-8"))

    def stretches(self) -> list[dict]:
        """history.json's stretches of training (none before the first update)."""
        if not self.history_file.is_file():
            return []
        return json.loads(self.history_file.read_text(encoding="utf-8"))["stretches"]


def run_dirs(root: str | os.PathLike[str]) -> list[RunDir]:
    """Every run directory (config.json and log.csv) under `root`, sorted."""
    return sorted((RunDir(p.parent) for p in Path(root).rglob(RunDir.LOG) if RunDir(p.parent).is_run()),
                  key=lambda r: r.path)


def _as_json(value: Any) -> Any:
    """Tuples become lists, as they do after a trip through config.json."""
    return [_as_json(v) for v in value] if isinstance(value, (tuple, list)) else value


def flatten_config(config: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts to {'a.b': leaf}; an empty dict is itself a leaf."""
    flat: dict[str, Any] = {}
    for key, value in config.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            flat.update(flatten_config(value, name + "."))
        else:
            flat[name] = _as_json(value)
    return flat


def config_differences(saved: dict, wanted: dict) -> list[str]:
    """Sorted dotted names of fields that differ or exist on one side only."""
    a, b = flatten_config(saved), flatten_config(wanted)
    missing = object()
    return sorted(k for k in a.keys() | b.keys() if a.get(k, missing) != b.get(k, missing))
