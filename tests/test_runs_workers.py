"""The workers that train runs side by side end with the process that started them."""

import os
import subprocess
import sys
import time
from pathlib import Path

PARENT = """
import os, signal, sys, time
from lambert_tutorial.runs.workers import worker_pool
pool = worker_pool(1, fresh_per_task=False)
worker = pool.submit(os.getpid).result()
pool.submit(time.sleep, 120)  # the same worker, busy, as a training run would be
print(worker, flush=True)
os.kill(os.getpid(), signal.SIGKILL)  # killed: no shutdown, no atexit
"""


def alive(pid: int) -> bool:
    """Running, not a zombie left for a reaper."""
    status = Path(f"/proc/{pid}/status")
    try:
        return "\nState:\tZ" not in status.read_text()
    except FileNotFoundError:
        return False


def test_a_worker_ends_within_seconds_of_its_parent_being_killed():
    parent = subprocess.Popen([sys.executable, "-c", PARENT], stdout=subprocess.PIPE, text=True)
    worker = int(parent.stdout.readline())  # the worker inherits the pipe: read its pid, not to the end
    assert parent.wait(timeout=60) == -9
    deadline = time.monotonic() + 10
    while alive(worker) and time.monotonic() < deadline:
        time.sleep(0.2)
    if alive(worker):
        os.kill(worker, 9)
        raise AssertionError(f"worker {worker} outlived its parent by 10 s")
