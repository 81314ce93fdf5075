"""A run directory's lock: one `train` at a time per run; the lock of a process that died is taken over."""

from __future__ import annotations

import json
import os
import socket
import sys
from pathlib import Path

from lambert_tutorial.runlog import TEMP_SUFFIX

LOCK_NAME = "lock"


class RunError(RuntimeError):
    """A run that cannot start as asked (directory in use, missing transfer source, config mismatch)."""


def pid_alive(pid: int) -> bool:
    """Whether a process with this id exists on this machine."""
    try:
        os.kill(pid, 0)  # signal 0: only checks that the process exists
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists but belongs to another user
        return True
    return True


def remove_orphan_temps(directory: Path) -> None:
    """Delete the temp files of atomic writes whose writer died (a SIGKILL mid-write leaves one behind)."""
    for tmp in Path(directory).glob(f".*{TEMP_SUFFIX}*"):
        pid = tmp.name.rsplit(TEMP_SUFFIX, 1)[1]
        if not pid.isdigit() or not pid_alive(int(pid)):  # a live writer (e.g. evaluate) keeps its file
            tmp.unlink(missing_ok=True)


class RunLock:
    """`with RunLock(run):` holds `run/lock` (pid and host) while a train writes there; removed on exit."""

    def __init__(self, run: Path):
        self.path = Path(run) / LOCK_NAME

    def __enter__(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not self._create():
            self._take_over()
        remove_orphan_temps(self.path.parent)
        return self

    def __exit__(self, *exc) -> None:
        self.path.unlink(missing_ok=True)

    def _create(self) -> bool:
        """Create the lock atomically (O_CREAT | O_EXCL) with our pid and host; False if one exists."""
        try:
            fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as f:
            json.dump({"pid": os.getpid(), "host": socket.gethostname()}, f)
        return True

    def _holder(self) -> tuple[int, str]:
        """The (pid, host) written in the existing lock; RunError when it cannot be read."""
        try:
            holder = json.loads(self.path.read_text(encoding="utf-8"))
            return int(holder["pid"]), str(holder["host"])
        except FileNotFoundError:  # released between our create and this read
            return 0, ""
        except (ValueError, KeyError, TypeError):
            raise RunError(f"{self.path.parent} has an unreadable lock file {self.path}; if no train is running "
                           f"there, delete it and try again") from None

    def _take_over(self) -> None:
        """Take over the lock of a process that is gone; RunError naming the holder of a live one."""
        pid, host = self._holder()
        if pid and (host != socket.gethostname() or pid_alive(pid)):
            where = "" if host == socket.gethostname() else f" on host {host}"
            raise RunError(f"{self.path.parent} is in use by process {pid}{where} (lock file {self.path}); wait "
                           f"for it to finish, or delete the lock file if that process is not a train")
        if pid:
            print(f"{self.path.parent}: taking over the stale lock of process {pid}, which is no longer running",
                  file=sys.stderr)
        self.path.unlink(missing_ok=True)
        if not self._create():  # another train took it over first
            raise RunError(f"{self.path.parent} is in use: another train took its lock {self.path} just now")
