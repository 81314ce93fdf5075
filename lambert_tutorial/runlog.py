"""Run directories: CSV training log, atomic checkpoints, the run index and config.json."""

from __future__ import annotations

import csv
import io
import json
import os
import pickle
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import torch

CONFIG_NAME = "config.json"
CHECKPOINT_NAME = "checkpoint.pt"  # while a run trains: everything a resume needs
WEIGHTS_NAME = "weights.pt"  # a finished run as results/ ships it: the agent's weights and where it stopped
TEMP_SUFFIX = ".tmp-"  # atomic_write's temp files are ".<name>.tmp-<pid>"; a SIGKILL can leave one behind
# Substrings of torch's weights_only refusals (as opposed to plain corruption).
_UNSAFE_MARKERS = ("GLOBAL", "Can only create new object", "reduce for unrecognized")
_DAMAGED = ("checkpoint {} is damaged (truncated or corrupt); delete it to restart the run "
            "from scratch, or restore a backup copy")


class CheckpointError(RuntimeError):
    """A checkpoint file that exists but cannot be loaded safely."""


def atomic_write(path: Path, write: Callable[[Any], None]) -> None:
    """Write via a same-directory temp file + fsync + os.replace; never leave a partial file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}{TEMP_SUFFIX}{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


class RunLog:
    """Append-only CSV log of training updates that survives kills and resumes."""

    def __init__(self, path: Path, columns: Sequence[str]) -> None:
        """Open (or create) the log at `path`. An existing file must have `columns` or fewer: a log written before
        a column was added gains it (empty in the old rows); one with a column this run does not log is refused."""
        self.path = Path(path)
        self.columns = list(columns)
        if "update" not in self.columns:
            raise ValueError(f"RunLog columns must include 'update'; got {self.columns}")
        if len(set(self.columns)) != len(self.columns):
            raise ValueError(f"RunLog columns contain duplicates: {self.columns}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        header = self._read_header()
        if header is None:
            self._write_rows([])
        elif not set(header) <= set(self.columns):
            raise ValueError(
                f"{self.path} has header {header} but this run logs {self.columns}; "
                "use a new run directory or the matching columns"
            )
        elif header != self.columns:  # an older log: rewrite it with the new columns, old rows kept
            self._write_rows(self.rows())

    def _read_header(self) -> list[str] | None:
        """Header of the existing file, or None when the file is missing or empty."""
        if not self.path.exists() or self.path.stat().st_size == 0:
            return None
        with open(self.path, newline="", encoding="utf-8") as f:
            return next(csv.reader(f), None)

    def _complete_text(self) -> str:
        """File contents without a torn last line (one with no trailing newline)."""
        text = self.path.read_text(encoding="utf-8") if self.path.exists() else ""
        return text if text.endswith("\n") else text[: text.rfind("\n") + 1]

    def append(self, row: Mapping[str, float | int | str]) -> None:
        """Write one row (missing columns empty) and flush it to the OS."""
        unknown = [k for k in row if k not in self.columns]
        if unknown:
            raise ValueError(f"unknown RunLog columns {unknown}; known columns are {self.columns}")
        if "update" not in row:
            raise ValueError("RunLog row needs an 'update' value (truncate() relies on it)")
        # Reopen per row: closing flushes, so a kill loses at most the row being written.
        with open(self.path, "a", newline="", encoding="utf-8") as f:
            csv.DictWriter(f, self.columns, restval="").writerow(row)

    def rows(self) -> list[dict[str, str]]:
        """All complete rows as dicts of strings (a torn last line is ignored)."""
        return list(csv.DictReader(io.StringIO(self._complete_text(), newline="")))

    def truncate(self, after_update: int) -> None:
        """Atomically keep only rows with update <= after_update (and drop a torn last line)."""
        kept = []
        for i, row in enumerate(self.rows(), start=2):
            try:
                update = float(row["update"])
            except (TypeError, ValueError):
                raise ValueError(
                    f"{self.path} line {i}: 'update' is {row['update']!r}, not a number; "
                    "fix or remove that line"
                ) from None
            if update <= after_update:
                kept.append(row)
        self._write_rows(kept)

    def _write_rows(self, rows: list[dict[str, str]]) -> None:
        """Atomically replace the file with the header plus `rows`."""
        buf = io.StringIO(newline="")
        writer = csv.DictWriter(buf, self.columns, restval="", extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
        atomic_write(self.path, lambda f: f.write(buf.getvalue().encode("utf-8")))


def save_checkpoint(path: Path, state: dict) -> None:
    """torch.save `state` atomically: a kill leaves the old or the new file, never a partial one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: torch.save(state, f))


def load_checkpoint(path: Path) -> dict:
    """Load a checkpoint with weights_only=True onto the CPU, with clear errors."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except PermissionError:
        raise
    except pickle.UnpicklingError as e:
        if any(m in str(e) for m in _UNSAFE_MARKERS):
            raise CheckpointError(
                f"checkpoint {path} holds objects other than tensors and plain containers; "
                "it is refused for safety (re-save it with only tensors, numbers, strings, "
                "lists and dicts)"
            ) from e
        raise CheckpointError(_DAMAGED.format(path)) from e
    except Exception as e:  # truncation/corruption surfaces as many exception types
        raise CheckpointError(_DAMAGED.format(path)) from e
    if not isinstance(state, dict):
        raise CheckpointError(f"checkpoint {path} holds a {type(state).__name__}, expected a dict")
    return state


def load_final(run: Path) -> dict:
    """A run's latest state ('agent', 'update', 'step', 'complete'): checkpoint.pt, else the shipped weights.pt."""
    run = Path(run)
    for name in (CHECKPOINT_NAME, WEIGHTS_NAME):
        if (run / name).is_file():
            return load_checkpoint(run / name)
    raise FileNotFoundError(f"no {CHECKPOINT_NAME} or {WEIGHTS_NAME} in {run} (expected a run directory such as "
                            "runs/multitask/lambert/seed0)")


def is_finished(run: Path) -> bool:
    """The run has trained to its end, as its checkpoint or shipped weights record."""
    try:
        return bool(load_final(run)["complete"])
    except FileNotFoundError:
        return False


def keep_final_weights(run: Path) -> Path:
    """Replace a finished run's checkpoint.pt by weights.pt, its final weights only (optimizer, RNG, envs dropped)."""
    run = Path(run)
    if (run / WEIGHTS_NAME).is_file() and not (run / CHECKPOINT_NAME).exists():
        return run / WEIGHTS_NAME
    state = load_checkpoint(run / CHECKPOINT_NAME)
    if not state["complete"]:
        raise ValueError(f"{run} is not finished (step {state['step']:,}); only a finished run keeps weights only")
    save_checkpoint(run / WEIGHTS_NAME, {k: state[k] for k in ("agent", "update", "step", "complete", "wall_s")})
    (run / CHECKPOINT_NAME).unlink()
    return run / WEIGHTS_NAME


HISTORY_NAME = "history.json"  # each stretch of a run's training: machine, torch, device, command, steps, wall time


def index_runs(root: Path) -> Path:
    """Write ROOT/runs.json: every run under `root` with the machines, torch, device, command and wall time of
    each of its stretches of training (from their history.json), and its total wall time."""
    root = Path(root)
    runs = {}
    for history in sorted(root.rglob(HISTORY_NAME)):
        stretches = json.loads(history.read_text(encoding="utf-8"))["stretches"]
        runs[history.parent.relative_to(root).as_posix()] = {
            "wall_h": round(sum(s["wall_s"] for s in stretches) / 3600, 3),
            "steps": stretches[-1]["to_step"] if stretches else 0,
            "stretches": [{k: s[k] for k in ("processor", "cpu_count", "threads", "torch", "device", "gpu", "command",
                                             "started", "from_step", "to_step", "wall_s")} for s in stretches],
        }
    write_json(root / "runs.json", {"runs": runs})
    return root / "runs.json"


def write_json(path: Path, data: dict) -> None:
    """Write a JSON file atomically with sorted keys and indent 2."""
    path = Path(path)
    try:
        text = json.dumps(data, sort_keys=True, indent=2) + "\n"
    except (TypeError, ValueError) as e:
        raise TypeError(f"data for {path} is not JSON-serialisable: {e}") from e
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: f.write(text.encode("utf-8")))


def write_config(run_dir: Path, config: dict) -> None:
    """Write run_dir/config.json."""
    write_json(Path(run_dir) / CONFIG_NAME, config)


def read_config(run_dir: Path) -> dict:
    """Read run_dir/config.json."""
    path = Path(run_dir) / CONFIG_NAME
    if not path.is_file():
        raise FileNotFoundError(f"no run config at {path}")
    try:
        config = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise ValueError(f"{path} is not valid JSON ({e}); fix or delete it") from e
    if not isinstance(config, dict):
        raise ValueError(f"{path} holds a {type(config).__name__}, expected a JSON object")
    return config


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
