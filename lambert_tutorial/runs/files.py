"""Files that survive a kill: atomic writes, JSON, and checkpoints that load with weights_only=True."""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path
from typing import Any, Callable

import torch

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


def write_json(path: Path, data: dict) -> None:
    """Write a JSON file atomically with sorted keys and indent 2."""
    path = Path(path)
    try:
        text = json.dumps(data, sort_keys=True, indent=2) + "\n"
    except (TypeError, ValueError) as e:
        raise TypeError(f"data for {path} is not JSON-serialisable: {e}") from e
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: f.write(text.encode("utf-8")))
