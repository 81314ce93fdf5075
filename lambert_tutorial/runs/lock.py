"""A run directory's lock: one `train` per run at a time, an OS file lock (filelock) freed when its train dies."""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path

from filelock import FileLock, Timeout

from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runs.files import TEMP_SUFFIX, atomic_write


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


def read_holder(path: Path) -> tuple[int, str] | None:
    """The (pid, host) a holder file names, or None when it is missing or unreadable."""
    try:
        holder = json.loads(path.read_text(encoding="utf-8"))
        return int(holder["pid"]), str(holder["host"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def describe(holder: tuple[int, str] | None) -> str:
    """'process PID' (with its host if another), or an honest 'another process' when the holder is unknown."""
    if holder is None:
        return "another process"
    pid, host = holder
    return f"process {pid}" + ("" if host == socket.gethostname() else f" on host {host}")


class RunLock:
    """`with RunLock(run):` holds the OS lock `run/train.lock` while a train writes there, `run/train.pid` naming
    the holder; a second train is refused at once. The OS releases the lock of a killed train."""

    def __init__(self, run: RunDir | Path):
        self.run = RunDir(run)
        self.lock = FileLock(self.run.lock_file, timeout=0)  # never wait: refuse a run in use

    def __enter__(self) -> RunLock:
        self.run.path.mkdir(parents=True, exist_ok=True)
        try:
            self.lock.acquire()
        except Timeout:
            raise RunError(f"{self.run.path} is in use by {describe(read_holder(self.run.holder_file))} (lock file "
                           f"{self.run.lock_file}); wait for it to finish, or stop it") from None
        try:
            text = json.dumps({"pid": os.getpid(), "host": socket.gethostname()}).encode("utf-8")
            atomic_write(self.run.holder_file, lambda f: f.write(text))  # a killed train's is overwritten
            remove_orphan_temps(self.run.path)
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.run.holder_file.unlink(missing_ok=True)  # while still holding: never another train's file
        self.lock.release()
