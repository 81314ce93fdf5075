"""The paper's sweep: every setting x model x seed of a preset, as parallel jobs with the threads divided."""

from __future__ import annotations

import multiprocessing
import os
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from functools import partial
from pathlib import Path
from typing import NamedTuple

import torch
from tqdm.auto import tqdm

from lambert_tutorial.config import MODELS, ExperimentConfig, apply_override, preset_config
from lambert_tutorial.evaluate import evaluate
from lambert_tutorial.experiments import check_config, train
from lambert_tutorial.runlock import RunError
from lambert_tutorial.runlog import index_runs, keep_final_weights
from lambert_tutorial.tokenizer import Tokenizer

# Multitask first (transfer starts from it), the lamBERT models before the baseline; scratch last.
SWEEP_ORDER = ("multitask", "transfer", "scratch")
SEEDS = (0, 1, 2)  # the paper's three seeds per model


class Job(NamedTuple):
    setting: str
    model: str
    seed: int

    def __str__(self) -> str:
        return f"{self.setting}/{self.model}/seed{self.seed}"


def sweep_jobs(models=MODELS, seeds=SEEDS, settings=SWEEP_ORDER) -> list[Job]:
    """The runs of a sweep in the order they start."""
    return [Job(s, m, seed) for s in SWEEP_ORDER if s in settings for m in models for seed in seeds]


def sweep_plan(models=MODELS, seeds=SEEDS, settings=SWEEP_ORDER) -> dict[Job, Job | None]:
    """The runs of a sweep in the order they start, each with the run of this sweep it must wait for: a transfer
    run's multitask run (None when that is not in the sweep: trained before, or `train` reports it missing)."""
    order = sweep_jobs(models, seeds, settings)
    sources = {job: Job("multitask", job.model, job.seed) if job.setting == "transfer" else None for job in order}
    return {job: source if source in sources else None for job, source in sources.items()}


def default_jobs() -> int:
    """One job per core, one thread each: on 2 cores that trains ~2x the env steps/s of one 2-thread job (README)."""
    return max(1, os.cpu_count() or 1)


def job_config(preset: str, job: Job, overrides: tuple[str, ...] = (), device: str = "auto") -> ExperimentConfig:
    """The config of one run of the sweep: the preset's, with the sweep's overrides."""
    cfg = preset_config(preset, job.setting, job.model, job.seed)
    cfg.device = device
    for assignment in overrides:
        apply_override(cfg, assignment)
    return cfg


def run_job(job: Job, preset: str, out: Path, overrides: tuple[str, ...] = (), episodes: int = 0,
            device: str = "auto", command: str | None = None, weights_only: bool = False, threads: int | None = None,
            progress: bool = False, on_update: Callable[[dict], None] | None = None, tensorboard: bool = False) -> Path:
    """Train one run of the sweep to the end (resuming), evaluate it when `episodes` > 0, and with
    `weights_only` keep only its final weights (weights.pt, as results/ ships runs). `on_update`, `tensorboard`:
    as for train."""
    if threads is not None:
        torch.set_num_threads(threads)
    cfg = job_config(preset, job, overrides, device)
    run = train(cfg, out, progress=progress, on_update=on_update, command=command and f"{command}  (its run {job})",
                tensorboard=tensorboard)
    if episodes and not (run / "per_mission.json").exists():
        evaluate(run, episodes, device)
    if weights_only:
        keep_final_weights(run)
    return run


def check_jobs(preset: str, jobs, overrides: tuple[str, ...] = (), device: str = "auto") -> None:
    """Refuse a bad value of any run before the first one starts (ValueError naming it)."""
    tokenizer = Tokenizer()
    for job in jobs:
        check_config(job_config(preset, job, overrides, device), tokenizer)


class Outcomes:
    """What became of each run of a sweep: its directory, or why it failed. Each is announced above the progress
    bar and indexed in runs.json as it comes; the failures are raised together at the end, once the others ran."""

    def __init__(self, plan: dict[Job, Job | None], out: Path, bar: tqdm):
        self.plan, self.out, self.bar = plan, out, bar
        self.finished: dict[Job, Path] = {}
        self.failed: dict[Job, str] = {}

    def blocked(self, job: Job) -> bool:
        """Whether the run this one waits for failed."""
        return self.plan[job] in self.failed

    def record(self, job: Job, result: Callable[[], Path]) -> None:
        """`result()` gives the run's directory or raises its failure."""
        try:
            self.finished[job] = result()
        except Exception as e:  # the others go on
            self.failed[job] = f"{type(e).__name__}: {e}"
            if self.blocked(job):  # Ray fails a task whose dependency failed with the dependency's error
                self.skip(job)
        self.bar.write(f"{time.strftime('%H:%M:%S')} {'FAILED' if job in self.failed else 'finished'} {job}")
        index_runs(self.out)

    def skip(self, job: Job) -> None:
        """A run never started, as the run it waits for failed."""
        self.failed[job] = f"its multitask run {self.plan[job]} failed"

    def runs(self) -> list[Path]:
        """The run directories in the sweep's order; RunError naming every failed run and why."""
        if self.failed:
            raise RunError("; ".join(f"{job} ({why})" for job, why in self.failed.items()))
        return [self.finished[job] for job in self.plan]


def sweep(preset: str, out: Path, seeds=SEEDS, models=MODELS, settings=SWEEP_ORDER, jobs: int = 1,
          progress: bool = True, **job_options) -> list[Path]:
    """Train every run of a preset (finished runs are skipped). `jobs` > 1 runs that many at once in worker
    processes with 1/jobs of the threads each; a transfer run starts once its multitask run has finished.
    `job_options`: run_job's overrides, episodes, device, command, weights_only."""
    out = Path(out)
    plan = sweep_plan(models, seeds, settings)
    check_jobs(preset, plan, job_options.get("overrides", ()), job_options.get("device", "auto"))
    work = partial(run_job, preset=preset, out=out, **job_options)
    if jobs == 1:  # in this process, one after another, each with its own progress bar
        runs = [work(job, progress=progress) for job in plan]
        index_runs(out)
        return runs
    threads = max(1, torch.get_num_threads() // jobs)
    bar = tqdm(total=len(plan), unit="run", desc=f"sweep ({jobs} jobs x {threads} threads)", disable=not progress)
    outcomes = Outcomes(plan, out, bar)
    pending, running = list(plan), {}
    # A fresh worker per run: nothing of one run's process (allocator state, thread pools) carries into the next.
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                             max_tasks_per_child=1) as pool:
        while pending or running:
            for job in list(pending):
                if outcomes.blocked(job):
                    pending.remove(job)
                    outcomes.skip(job)
                elif len(running) < jobs and (plan[job] is None or plan[job] in outcomes.finished):
                    pending.remove(job)
                    running[pool.submit(work, job, threads=threads)] = job
            if not running:
                break
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                outcomes.record(running.pop(future), future.result)
                bar.update()
    bar.close()
    return outcomes.runs()
