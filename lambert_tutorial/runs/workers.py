"""The worker processes that train runs side by side (the sweep, the tuning, notebook 05's live runs): spawned, and
ended with their parent, so that a sweep killed by a signal leaves no run training on and holding its lock."""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor

PARENT_POLL_S = 1.0


def _end_with(parent: int) -> None:
    """Pool initializer: a daemon thread ends this worker once `parent` is gone (a killed parent's children are
    re-parented, so getppid() changes). Ending a run anywhere is safe: its checkpoint is written atomically."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="end-with-parent", daemon=True).start()


def worker_pool(jobs: int, fresh_per_task: bool = True) -> ProcessPoolExecutor:
    """`jobs` spawned workers that end with this process; with `fresh_per_task` a new worker per task, so that
    nothing of one run's process (allocator state, thread pools) carries into the next."""
    return ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                               max_tasks_per_child=1 if fresh_per_task else None, initializer=_end_with,
                               initargs=(os.getpid(),))
