"""runs/lock.py: one train per run directory at a time, its holder named, a killed train's lock free."""

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import RUN_FILES, copy_of, files_of, read_log, refused, train_args

from lambert_tutorial.config import quick
from lambert_tutorial.runs.lock import RunLock
from lambert_tutorial.runs.train import train


def write_holder(run: Path, pid: int, host: str = socket.gethostname(), name: str = "train.pid") -> None:
    (run / name).write_text(f'{{"pid": {pid}, "host": "{host}"}}')


@pytest.mark.parametrize("host, message", [(socket.gethostname(), "in use by process {pid} (lock file"),
                                           ("elsewhere", "in use by process {pid} on host elsewhere")])
def test_a_second_train_on_a_run_in_use_is_refused_naming_the_directory_and_the_pid(host, message, finished,
                                                                                     tmp_path, capsys):
    out, run = copy_of(finished, tmp_path)
    with RunLock(run):  # held by this test's process, as a train holds it
        write_holder(run, os.getpid(), host)
        before = files_of(out)
        err = refused(train_args(out), capsys)
        assert files_of(out) == before  # the holder's files are left alone
    assert str(run) in err and message.format(pid=os.getpid()) in err and str(run / "train.lock") in err


def test_a_run_in_use_whose_holder_file_is_unreadable_is_refused_without_a_pid(finished, tmp_path, capsys):
    out, run = copy_of(finished, tmp_path)
    with RunLock(run):
        (run / "train.pid").write_text("")  # e.g. the holder has not written it yet
        err = refused(train_args(out), capsys)
    assert f"{run} is in use by another process (lock file" in err


def test_the_lock_of_a_killed_train_is_free_and_old_lock_files_of_dead_trains_are_ignored(finished, tmp_path):
    out, run = copy_of(finished, tmp_path)
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()  # reaped: its pid is free
    write_holder(run, gone.pid)  # what a SIGKILLed train leaves
    write_holder(run, gone.pid, name="lock")  # the lock file of a version before filelock
    cfg = quick("scratch", "cnn-gru")
    cfg.total_steps = 192
    held = []
    train(cfg, out, progress=False, on_update=lambda row: held.append((run / "train.pid").read_text()))
    assert f'"pid": {os.getpid()}' in held[0]  # named by this process while it trains
    assert {p.name for p in run.iterdir()} == RUN_FILES | {"lock"} and len(read_log(run)) == 3
    assert (run / "lock").read_text() == f'{{"pid": {gone.pid}, "host": "{socket.gethostname()}"}}'  # left as is
