"""The sweep on a Ray cluster: each run a Ray task, transfer after its multitask run, a dead worker's run retried.

Ray is an optional extra (`pip install 'lambert-tutorial[cluster]'`), imported only inside these functions.
"""

from __future__ import annotations

import math
import socket
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from tqdm.auto import tqdm

from lambert_tutorial.agents import MODEL_NAMES
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runs.sweep import (SEEDS, SWEEP_ORDER, Job, JobOptions, Outcomes, check_jobs, job_config, run_job,
                                         sweep_plan)

INSTALL_HINT = "--ray needs Ray, which is not installed: pip install 'lambert-tutorial[cluster]'"
MAX_RETRIES = 3  # a run whose worker dies (node lost, out of memory, killed) starts again from its checkpoint
POLL_S = 1.0  # how often the driver's progress bar asks for the runs' steps
CONNECT_TIMEOUT_S = 10  # to reach a head at HOST:PORT
TOKEN_HINT = ("the Ray head at {address} wants an authentication token that this machine lacks or does not match: "
              "copy the output of `ray get-auth-token` on the head into ~/.ray/auth_token here, or point "
              "RAY_AUTH_TOKEN_PATH at a file holding it (docs/cluster.md, Tokens)")


def import_ray():
    """The ray module; RuntimeError saying how to install it where it is missing."""
    try:
        import ray
    except ImportError:
        raise RuntimeError(INSTALL_HINT) from None
    return ray


def check_head_answers(address: str) -> None:
    """ConnectionError, in one line, where nothing listens at HOST:PORT (Ray itself would wait for it for minutes)."""
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"--ray {address!r}: expected HOST:PORT, auto, or nothing (a Ray on this machine)")
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as e:
        raise ConnectionError(f"no Ray head answers at {address} ({e}); start one with `ray start --head`, or "
                              "check the address") from None


def connect(address: str) -> None:
    """Join the Ray cluster at `address` ('auto': the one started on this machine with `ray start`; 'local': a
    new Ray on this machine; 'ray://...': through Ray Client), unless this process is connected already."""
    ray = import_ray()
    if address not in ("auto", "local") and "://" not in address:
        check_head_answers(address)
    if not ray.is_initialized():
        extra = {"include_dashboard": False} if address == "local" else {}
        try:
            ray.init(address=address, **extra)
        except ray.exceptions.AuthenticationError:
            raise PermissionError(TOKEN_HINT.format(address=address)) from None


class StepCounter:
    """A Ray actor: the latest env step each run reported, so that the driver can show the whole sweep's progress."""

    def __init__(self, steps: dict[str, int]):
        self.steps = steps

    def report(self, run: str, step: int) -> None:
        self.steps[run] = step  # absolute, so a retried run's redone updates are not counted twice

    def total(self) -> int:
        return sum(self.steps.values())


def train_task(job: Job, preset: str, out: Path, threads: int, counter, on_update: Callable[[dict], None] | None,
               options: JobOptions, after: Path | None = None) -> Path:
    """One run on a Ray worker: `threads` torch threads (the task's CPUs), its steps reported to `counter`.
    `after`: the result of the run it waits for (Ray starts this task only once that exists)."""

    def report(row: dict) -> None:
        counter.report.remote(str(job), row["step"])
        if on_update is not None:
            on_update(row)

    return run_job(job, preset, out, options, threads=threads, on_update=report)


def steps_done(run: RunDir) -> int:
    """The env steps a run has already trained (0 for one not started)."""
    try:
        return run.final_state()["step"]
    except FileNotFoundError:
        return 0


def planned_steps(preset: str, job: Job, options: JobOptions) -> int:
    """The env steps a run trains in all: whole updates up to its total_steps."""
    cfg = job_config(preset, job, options.overrides, options.device)
    return math.ceil(cfg.total_steps / cfg.steps_per_update) * cfg.steps_per_update


def task_device(device: str, gpus: float) -> str:
    """A run uses a GPU only when its task asked Ray for one (Ray leaves every GPU visible to the others)."""
    if gpus > 0:
        return device
    if device == "cuda":
        raise ValueError("--device cuda on Ray needs --ray-gpus above 0 (each run's share of a GPU), got 0")
    return "cpu"


def ray_sweep(preset: str, out: Path, address: str = "local", seeds=SEEDS, models=MODEL_NAMES, settings=SWEEP_ORDER,
              cpus: int = 1, gpus: float = 0.0, max_retries: int = MAX_RETRIES, progress: bool = True,
              on_update: Callable[[dict], None] | None = None, options: JobOptions = JobOptions()) -> list[Path]:
    """`sweep` with each run a Ray task of `cpus` CPUs (and torch threads) and `gpus` GPUs (a fraction shares one).

    A transfer task takes its multitask task's result as an argument, so Ray starts it once that run finished.
    `out` must be a path every node sees at the same place (a shared filesystem): a retried run resumes from the
    checkpoint there. `on_update(row)` is called on the worker after each update's checkpoint."""
    ray = import_ray()  # before anything else: without Ray, --ray fails at once
    options = replace(options, device=task_device(options.device, gpus))
    out = Path(out).resolve()  # a worker's working directory is not the driver's
    plan = sweep_plan(models, seeds, settings)
    check_jobs(preset, plan, options.overrides, options.device)
    connect(address)
    done_before = {str(job): steps_done(RunDir.of(out, *job)) for job in plan}
    counter = ray.remote(num_cpus=0)(StepCounter).remote(dict(done_before))
    task = ray.remote(train_task).options(num_cpus=cpus, num_gpus=gpus, max_retries=max_retries)
    refs: dict[Job, object] = {}
    for job, after in plan.items():  # submitted in the sweep's order; Ray starts them as CPUs free up
        refs[job] = task.remote(job, preset, out, cpus, counter, on_update, options, refs.get(after))
    bar = tqdm(total=sum(planned_steps(preset, job, options) for job in plan),
               initial=sum(done_before.values()), unit="step", dynamic_ncols=True, disable=not progress,
               desc=f"sweep on Ray ({cpus} CPU{'s' * (cpus > 1)}{f', {gpus:g} GPU' if gpus else ''} per run)")
    outcomes = Outcomes(plan, out, bar)
    follow(ray, refs, outcomes, counter)
    bar.close()
    ray.kill(counter)
    return outcomes.runs()


def follow(ray, refs: dict, outcomes: Outcomes, counter) -> None:
    """Record each task's outcome as it comes, and move the progress bar to the steps the runs reported."""
    waiting = {ref: job for job, ref in refs.items()}
    while waiting:
        ready, _ = ray.wait(list(waiting), num_returns=1, timeout=POLL_S)
        for ref in ready:
            outcomes.record(waiting.pop(ref), lambda ref=ref: task_result(ray, ref))
        done = len(outcomes.finished) + len(outcomes.failed)
        outcomes.bar.set_postfix_str(f"runs {done}/{len(refs)} done", refresh=False)
        outcomes.bar.update(ray.get(counter.total.remote()) - outcomes.bar.n)


def task_result(ray, ref) -> Path:
    """A task's run directory; a run's own error as raised on the worker (not Ray's wrapper with its traceback)."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as e:
        raise (e.cause or e) from None
